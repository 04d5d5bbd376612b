"""Hierarchy + ROFA benchmark: wall time and peak RSS per step on a synthetic scene.

    NUMBA_NUM_THREADS=2 .venv/bin/python benchmarks/hierarchy.py --size medium             # generate, then run
    NUMBA_NUM_THREADS=2 .venv/bin/python benchmarks/hierarchy.py --root /tmp/syn_medium    # an existing dataset
    NUMBA_NUM_THREADS=2 .venv/bin/python benchmarks/hierarchy.py --root DIR --views 20     # reduced: first 20 views
    NUMBA_NUM_THREADS=2 .venv/bin/python benchmarks/hierarchy.py --cpu-parts 200000 --views 50   # no rasteriser

Steps: load, prune (MWP, one max-weight pass per view), point features + 6-D KNN, the single traced
pass per view (all three SAM levels + visibility + edge votes), cut-pursuit superpoints, level
merging, ROFA lifting from the cached labels. Peak RSS is the kernel's high-water mark reset per
step (``relags.pipeline.PeakMemory``). As a reference measured in the same run, one bare max-weight
rasterisation of a view is timed: the traced pass is compared with it, and with the reference
implementation's scheme of one rasterisation per use (pruning, reweighting, three merge levels and
ROFA's visibility: six passes per view). Numba kernels are warmed up on a tiny scene first.
"""

from __future__ import annotations

import argparse
import json
import logging
import tempfile
import time
from pathlib import Path

import numpy as np


def _warm_up() -> None:
    """Compile / load every numba kernel on a tiny planted scene, outside the timings."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "hierarchy"))
    from _scenes import boxes_scene, planted_views, ring_cameras, unit

    from relags.hierarchy import build_hierarchy
    from relags.lift import aggregate_features

    scene, box, face = boxes_scene([(-1.2, 0, 0), (1.2, 0, 0)], [(1, 1, 1)] * 2, [(0.9, 0.1, 0.1), (0.1, 0.8, 0.2)])
    cams = ring_cameras(2)
    rng = np.random.default_rng(0)
    views = planted_views(scene, cams, box, face, unit(rng.normal(size=(2, 4))), unit(rng.normal(size=(12, 4))))
    aggregate_features(scene, cams, views, build_hierarchy(scene, cams, views))


class _Steps:
    def __init__(self) -> None:
        self.rows: list[dict] = []

    def run(self, name: str, fn, **info):
        from relags.pipeline import PeakMemory

        with PeakMemory() as mem:
            t = time.perf_counter()
            out = fn()
            dt = time.perf_counter() - t
        self.rows.append({"step": name, "seconds": round(dt, 3), "peak_rss_mb": round(mem.peak_mb, 1), **info})
        logging.getLogger("bench").info("%-16s %8.2f s  %8.1f MiB", name, dt, mem.peak_mb)
        return out


class _Subset:
    def __init__(self, seq, n):
        self.seq, self.n = seq, n

    def __len__(self):
        return self.n

    def __getitem__(self, i):
        return self.seq[i]


def bench_scene(scene_dir: Path, n_views: int | None) -> dict:
    from relags.config import HierarchyConfig, LiftConfig, PruneConfig
    from relags.hierarchy import _knn_inputs, compute_superpoints
    from relags.hierarchy._features import splat_normals
    from relags.hierarchy._views import trace_views
    from relags.hierarchy.knn import knn_points
    from relags.hierarchy.merge import merge_levels
    from relags.hierarchy.reweight import EdgeVotes, reweight_distances
    from relags.io import read_cameras, read_gaussians, read_language_features
    from relags.lift import aggregate_features
    from relags.prune import prune_gaussians
    from relags.render import rasterize

    cfg, lcfg = HierarchyConfig(), LiftConfig()
    st = _Steps()
    scene = st.run("load", lambda: read_gaussians(scene_dir / "model/point_cloud/iteration_30000/point_cloud.ply"))
    cams = read_cameras(scene_dir / "model" / "cameras.json")
    n_views = min(n_views or len(cams), len(cams))
    cams = cams[:n_views]
    views = _Subset(read_language_features(scene_dir / "source" / "language_features", [c.name for c in cams]), n_views)
    pr = st.run("prune", lambda: prune_gaussians(scene, cams, PruneConfig()))
    sub = scene.subset(pr.kept)
    rgb, graph = st.run("knn", lambda: _knn_inputs(sub, cfg))
    normals = splat_normals(sub)
    votes = EdgeVotes(graph)
    cache = st.run("trace_pass", lambda: trace_views(sub, cams, views, cfg, None, votes, lcfg.visible_weight))
    d2 = reweight_distances(graph.sqdist, votes.neg, votes.pos, cfg.reweight_neg, cfg.reweight_pos, cfg.reweight_clamp)
    sp = st.run("superpoints", lambda: compute_superpoints(sub, rgb, normals, graph, d2, cfg))
    nbr = knn_points(sub.means, cfg.adj_knn).index
    levels, _ = st.run("merge", lambda: merge_levels(sp, nbr, cache, cfg.thres_connect))
    from relags.hierarchy import Hierarchy

    h = Hierarchy.from_levels(levels, scene.n, pr.kept, view_labels=cache)
    st.run("lift_rofa", lambda: aggregate_features(scene, cams, views, h, lcfg))

    # Reference in the same run: one bare max-weight rasterisation of the kept scene per view.
    k = min(5, n_views)
    t = time.perf_counter()
    for v in range(k):
        rasterize(sub, cams[v], color=False, max_weight=True)
    bare = (time.perf_counter() - t) / k
    traced = next(r["seconds"] for r in st.rows if r["step"] == "trace_pass") / n_views
    total = sum(r["seconds"] for r in st.rows if r["step"] != "load")
    quality = {}
    if (scene_dir / "gt" / "instances.npy").exists():
        from relags.hierarchy._quality import best_match_iou

        for name in ("instances", "parts"):
            gt = np.load(scene_dir / "gt" / f"{name}.npy")
            quality[name] = [round(float(best_match_iou(gt, h.labels[li]).mean()), 3) for li in range(h.n_levels)]
    return {
        "scene": str(scene_dir),
        "n_gaussians": scene.n,
        "n_kept": int(pr.kept.size),
        "n_views": n_views,
        "image": f"{cams[0].width}x{cams[0].height}",
        "clusters_per_level": [int(s.size) for s in h.sizes],
        "n_superpoints": int(sp.max()) + 1,
        "steps": st.rows,
        "total_seconds_without_load": round(total, 2),
        "max_peak_rss_mb": max(r["peak_rss_mb"] for r in st.rows),
        "bare_maxweight_pass_s_per_view": round(bare, 4),
        "traced_pass_s_per_view": round(traced, 4),
        "traced_over_bare": round(traced / bare, 2),
        "six_bare_passes_over_one_traced": round(6 * bare / traced, 2),
        "mean_best_match_iou_per_level": quality,
    }


def bench_cpu_parts(n: int, n_views: int, cells=(12, 8, 4), seed: int = 0) -> dict:
    """The hierarchy's non-rasterising steps at scale, on a random room-like cloud with planted
    per-view traces (no rasteriser involved): labels from traces, edge votes, superpoints, merging
    and ROFA. The traces mix each Gaussian's planted mask code with noise; 40 % of the Gaussians are
    reached per view."""
    from relags.config import HierarchyConfig, LiftConfig
    from relags.hierarchy import Hierarchy, compute_superpoints
    from relags.hierarchy._labels import assign_labels, random_codes
    from relags.hierarchy._views import ViewLabels, _compact
    from relags.hierarchy.knn import knn_graph_6d, knn_points
    from relags.hierarchy.merge import merge_levels
    from relags.hierarchy.reweight import EdgeVotes, reweight_distances
    from relags.lift import rofa, view_record
    from relags.scene import GaussianScene

    cfg, lcfg = HierarchyConfig(), LiftConfig()
    rng = np.random.default_rng(seed)
    st = _Steps()
    means = rng.uniform(0, 10, (n, 3)).astype(np.float32)
    means[:, 2] *= 0.3
    # c² masks per level: the cells of a c × c grid over the floor.
    cell = [np.floor(means[:, :2] / (10 / c)).astype(np.int64) @ np.array([c, 1]) for c in cells]
    rgb = ((cell[2][:, None] * np.array([37, 91, 53])) % 100 / 100.0).astype(np.float32)
    normals = np.tile(np.array([0, 0, 1.0], np.float32), (n, 1))
    scene = GaussianScene(means, np.full((n, 3), 0.02, np.float32), np.tile(np.float32([1, 0, 0, 0]), (n, 1)),
                          np.full(n, 0.9, np.float32), ((rgb - 0.5) / 0.28209479)[:, None, :])  # fmt: skip
    graph = st.run("knn", lambda: knn_graph_6d(means, rgb, cfg.knn_k, cfg.knn_color_weight, cfg.knn_radius))
    votes = EdgeVotes(graph)
    idx = [[] for _ in range(3)]
    lab = [[] for _ in range(3)]
    nm = [[] for _ in range(3)]
    vis = []
    feats = []

    lib_time = [0.0]

    def trace_all():
        for v in range(n_views):
            c = rng.uniform(0, 10, 2)
            reached = np.linalg.norm(means[:, :2] - c, axis=1) < 4.5
            depth = rng.uniform(1, 8, n).astype(np.float32)
            vf = []
            for li in range(3):
                k = int(cell[li].max()) + 1
                codes = random_codes(k, cfg.code_dim, 0, v, li)
                noisy = np.where(rng.random(n) < 0.1, rng.integers(0, k + 1, n), cell[li])
                noise = rng.normal(size=(n, cfg.code_dim)).astype(np.float32) / np.sqrt(cfg.code_dim)
                trace = codes[noisy] + 0.3 * noise
                t = time.perf_counter()
                lv = assign_labels(trace, codes, reached, cfg.merge_tau)
                if li == 0:
                    votes.add_view(lv, reached, depth)
                lib_time[0] += time.perf_counter() - t
                sel = np.flatnonzero(lv >= 0).astype(np.int32)
                idx[li].append(sel)
                lab[li].append(_compact(lv[sel]))
                nm[li].append(k)
                vf.append(rng.normal(size=(k, 16)).astype(np.float32))
            vis.append(np.packbits(reached))
            feats.append(vf)

    st.run("labels_votes", trace_all)
    st.rows[-1]["seconds"] = round(lib_time[0], 3)  # the library calls only, not the planted traces
    cache = ViewLabels(n, tuple(str(v) for v in range(n_views)), idx, lab, nm, vis, 1e-4, 0.85)
    d2 = reweight_distances(graph.sqdist, votes.neg, votes.pos)
    sp = st.run("superpoints", lambda: compute_superpoints(scene, rgb, normals, graph, d2, cfg))
    nbr = knn_points(means, cfg.adj_knn).index
    levels, _ = st.run("merge", lambda: merge_levels(sp, nbr, cache, cfg.thres_connect))
    h = Hierarchy.from_levels(levels, n)

    def lift():
        out = []
        for li in range(3):
            cl = h.labels[li].astype(np.int64)
            members = h.sizes[li].astype(np.float64)
            recs = []
            for v in range(n_views):
                vc = np.bincount(cl[cache.visible_mask(v)], minlength=members.size).astype(np.float64)
                r = view_record(*cache.labelled(li, v), cl, members, vc, feats[v][li], lcfg.ratio_min)
                if r is not None:
                    recs.append(r)
            out.append(rofa(recs, members.size, 16, lcfg.tau_lang))
        return out

    st.run("lift_rofa", lift)
    cache_mb = sum(a.nbytes for lv in idx for a in lv) + sum(a.nbytes for lv in lab for a in lv)
    return {
        "mode": "cpu-parts (planted traces, no rasteriser)",
        "n_gaussians": n,
        "n_views": n_views,
        "clusters_per_level": [int(s.size) for s in h.sizes],
        "n_superpoints": int(sp.max()) + 1,
        "label_cache_mb": round(cache_mb / 2**20, 1),
        "steps": st.rows,
        "total_seconds": round(sum(r["seconds"] for r in st.rows), 2),
        "max_peak_rss_mb": max(r["peak_rss_mb"] for r in st.rows),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", type=Path, help="existing synthetic dataset root")
    ap.add_argument("--size", default="medium", help="generate this size when --root is not given")
    ap.add_argument("--scene", default="scene_000")
    ap.add_argument("--views", type=int, default=None, help="use only the first N views (a reduced run)")
    ap.add_argument("--json", type=Path, default=None, help="also write the result here")
    ap.add_argument("--cpu-parts", type=int, default=0, metavar="N",
                    help="instead: time the non-rasterising steps on N random Gaussians with planted traces")
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    if args.cpu_parts:
        _warm_up()
        res = bench_cpu_parts(args.cpu_parts, args.views or 200)
        print(json.dumps(res, indent=2))
        if args.json:
            args.json.write_text(json.dumps(res, indent=2))
        return
    root = args.root
    if root is None:
        from relags.datasets.synthetic import generate_dataset

        root = Path(tempfile.mkdtemp(prefix=f"relags_bench_{args.size}_"))
        t = time.perf_counter()
        generate_dataset(root, 1, args.size, 0)
        logging.getLogger("bench").info("generated %s in %.1f s at %s", args.size, time.perf_counter() - t, root)
    _warm_up()
    res = bench_scene(root / args.scene, args.views)
    text = json.dumps(res, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text)


if __name__ == "__main__":
    main()
