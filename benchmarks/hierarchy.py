"""Hierarchy + ROFA benchmark: wall time and peak RSS per step on a synthetic scene.

    NUMBA_NUM_THREADS=2 .venv/bin/python benchmarks/hierarchy.py --size medium             # generate, then run
    NUMBA_NUM_THREADS=2 .venv/bin/python benchmarks/hierarchy.py --root /tmp/syn_medium    # an existing dataset
    NUMBA_NUM_THREADS=2 .venv/bin/python benchmarks/hierarchy.py --root DIR --views 20     # reduced: first 20 views
    NUMBA_NUM_THREADS=2 .venv/bin/python benchmarks/hierarchy.py --cpu-parts 200000 --views 50   # no rasteriser
    NUMBA_NUM_THREADS=2 .venv/bin/python benchmarks/hierarchy.py --cpu-parts 1000000 --views 200 \
        --compare-old /tmp/old_hierarchy --scaling     # the target size; previous code in the same run

Steps: load, prune (MWP, one max-weight pass per view), point features + 6-D KNN, the single traced
pass per view (all three SAM levels + visibility + edge votes), cut-pursuit superpoints, their split
where the masks separate them (``hierarchy.mask_split``; synthetic scenes only), level merging, ROFA lifting from the cached labels. Peak RSS is the kernel's high-water mark reset per
step (``relags.peak_memory.PeakMemory``). As a reference measured in the same run, one bare max-weight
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
    from relags.hierarchy import build_hierarchy
    from relags.lift import aggregate_features
    from relags.references.scenes import boxes_scene, planted_views, ring_cameras, unit

    scene, box, face = boxes_scene([(-1.2, 0, 0), (1.2, 0, 0)], [(1, 1, 1)] * 2, [(0.9, 0.1, 0.1), (0.1, 0.8, 0.2)])
    cams = ring_cameras(2)
    rng = np.random.default_rng(0)
    views = planted_views(scene, cams, box, face, unit(rng.normal(size=(2, 4))), unit(rng.normal(size=(12, 4))))
    aggregate_features(scene, cams, views, build_hierarchy(scene, cams, views))


class _Steps:
    def __init__(self) -> None:
        self.rows: list[dict] = []

    def run(self, name: str, fn, **info):
        from relags.peak_memory import PeakMemory

        with PeakMemory() as mem:
            t, c = time.perf_counter(), time.process_time()
            out = fn()
            dt, dc = time.perf_counter() - t, time.process_time() - c
        # CPU seconds (all threads) help read wall times taken on a loaded machine.
        self.rows.append({"step": name, "seconds": round(dt, 3), "cpu_seconds": round(dc, 3),
                          "peak_rss_mb": round(mem.peak_mb, 1), **info})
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
    from relags.hierarchy.features import splat_normals
    from relags.hierarchy.build import knn_inputs, compute_superpoints
    from relags.hierarchy.knn import knn_points
    from relags.hierarchy.merge import merge_levels
    from relags.hierarchy.reweight import EdgeVotes, reweight_distances
    from relags.hierarchy.views import trace_views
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
    rgb, graph = st.run("knn", lambda: knn_inputs(sub, cfg))
    normals = splat_normals(sub)
    votes = EdgeVotes(graph)
    cache = st.run("trace_pass", lambda: trace_views(sub, cams, views, cfg, None, votes, lcfg.visible_weight))
    d2 = reweight_distances(graph.sqdist, votes.neg, votes.pos, cfg.reweight_neg, cfg.reweight_pos, cfg.reweight_clamp)
    sp = st.run("superpoints", lambda: compute_superpoints(sub, rgb, normals, graph, d2, cfg))
    from relags.hierarchy.mask_split import split_by_masks

    sp = st.run("mask_split", lambda: split_by_masks(sp, cache, graph, cfg.mask_split))
    nbr = knn_points(sub.means, cfg.adj_knn).index
    levels, _ = st.run("merge", lambda: merge_levels(sp, nbr, cache, cfg.thres_connect))
    from relags.hierarchy import Hierarchy
    from relags.hierarchy.blind import join_blind_top

    levels[-1], _ = st.run("blind_join", lambda: join_blind_top(levels[-1], sub.means, rgb, graph, cache.idx[-1], cfg))

    h = Hierarchy.from_levels(levels, scene.n, pr.kept, view_labels=cache)
    st.run("lift_rofa", lambda: aggregate_features(scene, cams, views, h, lcfg))

    # Reference in the same run: one bare max-weight rasterisation of the kept scene per view.
    k = min(5, n_views)
    t = time.perf_counter()
    for v in range(k):
        rasterize(sub, cams[v], color=False, max_weight=True)
    bare = (time.perf_counter() - t) / k
    traced = next(r["seconds"] for r in st.rows if r["step"] == "trace_pass") / n_views
    # hierarchy.trace: the default ('dominant', ours) against the paper's summed trace, same k views
    per_trace = {}
    for mode in ("sum", cfg.trace):
        c = HierarchyConfig(trace=mode)
        t = time.perf_counter()
        trace_views(sub, cams[:k], _Subset(views, k), c, None, EdgeVotes(graph), lcfg.visible_weight)
        per_trace[mode] = (time.perf_counter() - t) / k
    total = sum(r["seconds"] for r in st.rows if r["step"] != "load")
    quality = {}
    if (scene_dir / "gt" / "instances.npy").exists():
        from relags.hierarchy.quality import best_match_iou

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
        "traced_pass_s_per_view_by_trace": {m: round(v, 4) for m, v in per_trace.items()},
        f"trace_{cfg.trace}_over_sum": round(per_trace[cfg.trace] / per_trace["sum"], 2),
        "mean_best_match_iou_per_level": quality,
    }


def _load_old(snapshot: Path) -> dict:
    """The previous implementation's modules from a scratch copy of relags/hierarchy (outside the
    repository), for same-run comparisons: {'labels', 'reweight', 'knn', 'superpoints'}."""
    import importlib.util

    mods = {}
    for name, fname in (("labels", "mask_labels.py"), ("reweight", "reweight.py"), ("knn", "knn.py"),
                        ("superpoints", "superpoints.py")):
        if name == "labels" and not (snapshot / fname).exists():
            fname = "_labels.py"  # its name before issue 20
        spec = importlib.util.spec_from_file_location(f"_old_hierarchy_{name}", snapshot / fname)
        m = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(m)
        mods[name] = m
    return mods


def bench_cpu_parts(n: int, n_views: int, cells=(12, 8, 4), seed: int = 0, old_dir: Path | None = None,
                    old_views: int = 6) -> dict:
    """The hierarchy's non-rasterising steps at scale, on a random room-like cloud with planted
    per-view traces (no rasteriser involved): KNN graphs, labels from traces, edge votes,
    superpoints, merging and ROFA. The traces mix each Gaussian's planted mask code with noise
    (10 % wrong codes, 30 % mixed with a second code); two such trace templates per level are
    made once and alternate over the views (the benchmark's own arrays, 2 × 3 × N × 80 bytes,
    count in its peak RSS); a disc of radius 4.5 (64 % of the floor) is reached per view.

    With ``old_dir`` (a scratch copy of the previous relags/hierarchy), the previous code is
    timed in the same run on the same inputs: KNN, edge weights, and labels + votes on the first
    ``old_views`` views; results are compared for identity.
    """
    from relags.config import HierarchyConfig, LiftConfig
    from relags.hierarchy import Hierarchy
    from relags.hierarchy.mask_labels import random_codes
    from relags.hierarchy.views import ViewLabels, compact_labels, labelled_gaussians
    from relags.hierarchy.knn import knn_graph_6d, knn_points
    from relags.hierarchy.merge import merge_levels
    from relags.hierarchy.reweight import EdgeVotes, reweight_distances
    from relags.hierarchy.superpoints import cut_pursuit_features, edge_weights, join_isolated, superpoints
    from relags.lift import rofa, view_record
    from relags.scene import GaussianScene

    cfg, lcfg = HierarchyConfig(), LiftConfig()
    old = _load_old(old_dir) if old_dir else None
    compare: dict = {}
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
    T = time.perf_counter

    def timed(fn):
        t = T()
        out = fn()
        return out, T() - t

    graph = st.run("knn_6d", lambda: knn_graph_6d(means, rgb, cfg.knn_k, cfg.knn_color_weight, cfg.knn_radius))
    nbr = st.run("knn_3d_adjacency", lambda: knn_points(means, cfg.adj_knn).index)
    if old:
        g_old, t_old = timed(lambda: old["knn"].knn_graph_6d(means, rgb, cfg.knn_k, cfg.knn_color_weight,
                                                              cfg.knn_radius))
        nbr_old, t_old3 = timed(lambda: old["knn"].knn_points(means, cfg.adj_knn).index)
        compare["knn_6d"] = {"old_s": round(t_old, 2), "new_s": st.rows[-2]["seconds"],
                             "identical": bool(np.array_equal(g_old.index, graph.index)
                                               and np.array_equal(g_old.sqdist, graph.sqdist))}
        compare["knn_3d_adjacency"] = {"old_s": round(t_old3, 2), "new_s": st.rows[-1]["seconds"],
                                       "identical": bool(np.array_equal(nbr_old, nbr))}
        del g_old, nbr_old
    votes = EdgeVotes(graph)
    votes_old = old["reweight"].EdgeVotes(graph) if old else None

    def planted_trace(t, li):
        k = int(cell[li].max()) + 1
        codes = random_codes(k, cfg.code_dim, 0, t, li)
        noisy = np.where(rng.random(n) < 0.1, rng.integers(0, k + 1, n), cell[li])
        trace = codes[noisy] + (rng.normal(size=(n, cfg.code_dim)) * (0.3 / np.sqrt(cfg.code_dim))).astype(np.float32)
        mix = np.flatnonzero(rng.random(n) < 0.3)
        trace[mix] += codes[rng.integers(0, k + 1, mix.size)] * rng.uniform(0.5, 1.0, (mix.size, 1)).astype(np.float32)
        return codes, trace

    idx = [[] for _ in range(3)]
    lab = [[] for _ in range(3)]
    nm = [[] for _ in range(3)]
    vis = []
    feats = []
    # Two planted trace templates per level (their codes are those of views 0 and 1), reused by
    # alternate views: the planted traces cost nothing per view, the library still scores every
    # reached Gaussian of every view against all codes.
    templates = [[planted_trace(t, li) for li in range(3)] for t in range(2)]
    lib_time = [0.0, 0.0]  # wall, CPU
    old_time = [0.0, 0.0]  # old, new on the compared views
    mism = [0, 0]

    def trace_all():
        for v in range(n_views):
            c = rng.uniform(0, 10, 2)
            reached_b = np.linalg.norm(means[:, :2] - c, axis=1) < 4.5
            reached = np.flatnonzero(reached_b).astype(np.int32)
            depth = rng.uniform(1, 8, n).astype(np.float32)
            vf = []
            for li in range(3):
                k = int(cell[li].max()) + 1
                codes, trace = templates[v % 2][li]
                t, tc = T(), time.process_time()
                sel, lv = labelled_gaussians(trace, codes, reached, cfg.merge_tau)
                if li == 0:
                    votes.add_labelled(sel, lv, depth)
                dt = T() - t
                lib_time[0] += dt
                lib_time[1] += time.process_time() - tc
                if old and v < old_views:
                    t = T()
                    lv_old = old["labels"].assign_labels(trace, codes, reached_b, cfg.merge_tau)
                    if li == 0:
                        votes_old.add_view(lv_old, reached_b, depth)
                    old_time[0] += T() - t
                    old_time[1] += dt
                    dense = np.full(n, -1, np.int32)
                    dense[sel] = lv
                    mism[0] += int((dense != lv_old).sum())
                    mism[1] += int(reached.size)
                idx[li].append(sel)
                lab[li].append(compact_labels(lv))
                nm[li].append(k)
                vf.append(rng.normal(size=(k, 16)).astype(np.float32))
            vis.append(np.packbits(reached_b))
            feats.append(vf)
            if old and v == old_views - 1:
                compare["votes_identical_after_compared_views"] = bool(
                    np.array_equal(votes.neg, votes_old.neg) and np.array_equal(votes.pos, votes_old.pos))

    st.run("labels_votes", trace_all)
    st.rows[-1]["seconds"] = round(lib_time[0], 3)  # the library calls only, not the planted traces
    st.rows[-1]["cpu_seconds"] = round(lib_time[1], 3)
    st.rows[-1]["s_per_view"] = round(lib_time[0] / n_views, 4)
    if old:
        compare["labels_votes"] = {"views": min(old_views, n_views), "old_s": round(old_time[0], 3),
                                   "new_s": round(old_time[1], 3), "label_mismatches": mism[0],
                                   "decisions": mism[1]}
    cache = ViewLabels(n, tuple(str(v) for v in range(n_views)), idx, lab, nm, vis, 1e-4, 0.85)
    d2 = reweight_distances(graph.sqdist, votes.neg, votes.pos)

    def sp_step():
        sub = {}
        (edges, w, de), sub["edge_weights"] = timed(lambda: edge_weights(graph, d2, cfg.cp_edge_scale))
        pts = np.concatenate([means, cfg.knn_color_weight * rgb], axis=1).astype(np.float64)
        (edges, w), sub["join_isolated"] = timed(lambda: join_isolated(edges, w, pts, n, de))
        Y = cut_pursuit_features(means, rgb, normals)
        sp, sub["cut_pursuit"] = timed(lambda: superpoints(
            Y, edges, w, cfg.cp_coord_weight, cfg.cp_min_comp, cfg.cp_iterations, cfg.cp_dif_tol,
            cfg.cp_split_damp, cfg.cp_threads))
        st.sub = {k: round(v, 2) for k, v in sub.items()}
        return sp

    sp = st.run("superpoints", sp_step)
    st.rows[-1]["parts"] = st.sub
    if old:
        (e_o, w_o, d_o), t_o = timed(lambda: old["superpoints"].edge_weights(graph, d2, cfg.cp_edge_scale))
        e_n, w_n, d_n = edge_weights(graph, d2, cfg.cp_edge_scale)
        compare["edge_weights"] = {"old_s": round(t_o, 2), "new_s": st.sub["edge_weights"],
                                   "identical": bool(np.array_equal(e_o, e_n) and np.array_equal(w_o, w_n)
                                                     and np.array_equal(d_o, d_n))}
        del e_o, w_o, d_o, e_n, w_n, d_n
    del d2
    levels, _ = st.run("merge", lambda: merge_levels(sp, nbr, cache, cfg.thres_connect))
    h = Hierarchy.from_levels(levels, n)

    def lift_records():
        out = []
        for li in range(3):
            cl = h.labels[li].astype(np.int64)
            members = h.sizes[li].astype(np.float64)
            recs = []
            for v in range(n_views):
                vc = np.bincount(cl[cache.visible_mask(v)], minlength=members.size).astype(np.float64)
                r = view_record(*cache.labelled(li, v), cl, members, vc, feats[v][li], lcfg.ratio_min, lcfg.view_weight, True)
                if r is not None:
                    recs.append(r)
            out.append((recs, members.size))
        return out

    per_level = st.run("lift_records", lift_records)
    # ROFA on the same records: the default (median and MAD, mask scope), per-view verdicts, and the
    # paper's mean and σ per view, same run
    st.run("lift_rofa", lambda: [rofa(recs, m, 16, lcfg.tau_lang, "rofa", lcfg.rofa_center, lcfg.rofa_scope) for recs, m in per_level])
    st.run("lift_rofa_view", lambda: [rofa(recs, m, 16, lcfg.tau_lang, "rofa", lcfg.rofa_center, "view") for recs, m in per_level])
    st.run("lift_rofa_paper", lambda: [rofa(recs, m, 16, lcfg.tau_lang, "rofa", "mean", "view") for recs, m in per_level])
    cache_mb = sum(a.nbytes for lv in idx for a in lv) + sum(a.nbytes for lv in lab for a in lv)
    res = {
        "mode": "cpu-parts (planted traces, no rasteriser)",
        "n_gaussians": n,
        "n_views": n_views,
        "clusters_per_level": [int(s.size) for s in h.sizes],
        "n_superpoints": int(sp.max()) + 1,
        "label_cache_mb": round(cache_mb / 2**20, 1),
        "steps": st.rows,
        "total_seconds": round(sum(r["seconds"] for r in st.rows), 2),
        "max_peak_rss_mb": max(r["peak_rss_mb"] for r in st.rows),
        "load_average": [round(x, 2) for x in __import__("os").getloadavg()],
    }
    if old:
        res["old_vs_new_same_run"] = compare
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", type=Path, help="existing synthetic dataset root")
    ap.add_argument("--size", default="medium", help="generate this size when --root is not given")
    ap.add_argument("--scene", default="scene_000")
    ap.add_argument("--views", type=int, default=None, help="use only the first N views (a reduced run)")
    ap.add_argument("--json", type=Path, default=None, help="also write the result here")
    ap.add_argument("--cpu-parts", type=int, default=0, metavar="N",
                    help="instead: time the non-rasterising steps on N random Gaussians with planted traces")
    ap.add_argument("--compare-old", type=Path, default=None, metavar="DIR",
                    help="with --cpu-parts: also time the previous code, a scratch copy of relags/hierarchy in DIR")
    ap.add_argument("--old-views", type=int, default=6, help="views on which the previous labelling is timed")
    ap.add_argument("--scaling", action="store_true",
                    help="with --cpu-parts N: also run N/4 and N/2 at --views, and N at --views/4")
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    if args.cpu_parts:
        _warm_up()
        nv = args.views or 200
        res = bench_cpu_parts(args.cpu_parts, nv, old_dir=args.compare_old, old_views=args.old_views)
        if args.scaling:
            grid = [(args.cpu_parts // 4, nv), (args.cpu_parts // 2, nv), (args.cpu_parts, nv // 4)]
            runs = [{"n": args.cpu_parts, "views": nv, "total_s": res["total_seconds"],
                     "steps_s": {r["step"]: r["seconds"] for r in res["steps"]}, "peak_mb": res["max_peak_rss_mb"]}]
            for n_g, n_v in grid:
                r = bench_cpu_parts(n_g, n_v)
                runs.append({"n": n_g, "views": n_v, "total_s": r["total_seconds"],
                             "steps_s": {x["step"]: x["seconds"] for x in r["steps"]}, "peak_mb": r["max_peak_rss_mb"]})
            res["scaling"] = runs
        print(json.dumps(res, indent=2))
        if args.json:
            args.json.write_text(json.dumps(res, indent=2))
        return
    root = args.root
    if root is None:
        from relags.synth.synthetic import generate_dataset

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
