"""Query quality on synthetic rooms (issue 7's two claims), with the shipped models.

    .venv/bin/python benchmarks/queries.py [--scenes 3] [--size small] [--seed 606] [--workdir /tmp/relags-bench-queries]

Generates the scenes (once), runs load → graph in-process with the default config, then prints:

1. part-level queries (every part name of an object with ≥ 2 parts): the share where the selection
   overlaps the part more than the whole object (IoU), and the mean part IoU — multi-hierarchy tree
   search vs the top level alone (the reference measured in the same run);
2. relation queries (the synthetic ScanNet++-style ⟨subject, predicate, object⟩ list): mean 3D IoU of
   the returned subject with the GT subject — triplet search on the scene graph vs the concatenated
   text "subject predicate object" and vs the plain subject text, by tree search — over all queries
   and over those whose subject class occurs twice in the scene (``disambiguates``), and the share
   where the triplet beats the plain subject text;
3. text queries: every class present once in the scene, its name by tree search, IoU with the
   instance; mean per class, and over the instances under 100 Gaussians. An object no view sees
   (the generator can hide one behind furniture: every Gaussian pruned) is named and left out, as
   is a relation query whose subject no view sees;
4. 3DSSG triplet Recall@1%/5% under the paper's protocol (``triplet_recall``) and our all-edges
   variant beside it, predicate R@3;
5. the wall time per scene and the peak RSS.

``--set query.size_reference=0`` etc. override the config; the query-side stages only re-run the
queries on cached scene outputs (the processing stages do not depend on ``query``).
"""

from __future__ import annotations

import argparse
import csv
import json
import resource
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np


def _iou(sel: np.ndarray, mask: np.ndarray, kept: np.ndarray) -> float:
    a = np.zeros(kept.size, bool)
    a[sel] = True
    a &= kept
    m = mask & kept
    u = (a | m).sum()
    return float((a & m).sum() / u) if u else float("nan")


def _part_rows(sd: Path, art, enc, cfg, tree_search) -> list[tuple]:
    parts, inst = np.load(sd / "gt" / "parts.npy"), np.load(sd / "gt" / "instances.npy")
    names: dict[str, list] = {}
    for o in json.loads((sd / "gt" / "scene.json").read_text())["objects"]:
        if len(o["parts"]) >= 2:
            for p in o["parts"]:
                names.setdefault(p["name"], []).append((p["id"], o["id"]))
    top = SimpleNamespace(labels=art.labels[-1:], parents=[], sizes=art.sizes[-1:])
    kept = art.labels[0] >= 0
    rows = []
    for name, ids in sorted(names.items()):
        gp, go = np.isin(parts, [i for i, _ in ids]), np.isin(inst, [o for _, o in ids])
        t = enc.encode([name])[0]
        rh, rt = tree_search(t, art.features, art, cfg), tree_search(t, art.features[-1:], top, cfg)
        rows.append((_iou(rh.gaussians, gp, kept), _iou(rh.gaussians, go, kept), _iou(rt.gaussians, gp, kept), _iou(rt.gaussians, go, kept)))
    return rows


def _triplet_rows(sd: Path, art, enc, cfg, tree_search, triplet_search) -> list[tuple]:
    qs = list(csv.DictReader(open(sd / "gt" / "scannetpp" / "queries.csv")))
    lab = np.load(sd / "gt" / "scannetpp" / "query_labels.npy")
    kept = art.labels[0] >= 0
    from relags.query import predicate_vocabulary

    vocab = predicate_vocabulary(enc)
    rows = []
    for i, q in enumerate(qs):
        s, p, o = enc.encode([q["subject"], q["predicate"], q["object"]])
        rt = triplet_search(s, p, o, art.features, art, art.edges, cfg, vocabulary=vocab)
        rc = tree_search(enc.encode([f"{q['subject']} {q['predicate']} {q['object']}"])[0], art.features, art, cfg)
        rs = tree_search(s, art.features, art, cfg)
        gt = lab[i] == 1
        if not (gt & kept).any():  # a subject no view sees (every Gaussian pruned): nothing can find it
            continue
        rows.append((int(q["disambiguates"]), _iou(rt.gaussians, gt, kept), _iou(rc.gaussians, gt, kept), _iou(rs.gaussians, gt, kept)))
    return rows


def _text_rows(sd: Path, art, enc, cfg, tree_search) -> list[tuple]:
    """(class, n Gaussians kept, IoU) for every class present exactly once in the scene."""
    inst = np.load(sd / "gt" / "instances.npy")
    objs = json.loads((sd / "gt" / "scene.json").read_text())["objects"]
    cls = [o["class"] for o in objs]
    kept = art.labels[0] >= 0
    rows = []
    for o in objs:
        if cls.count(o["class"]) == 1:
            m = inst == o["id"]
            if not (m & kept).any():  # no view sees it (every Gaussian pruned): counted, not queried
                rows.append((o["class"], 0, float("nan")))
                continue
            r = tree_search(enc.encode([o["class"]])[0], art.features, art, cfg)
            rows.append((o["class"], int((m & kept).sum()), _iou(r.gaussians, m, kept)))
    return rows


def _ssg_rows(ref, out: Path, cfg) -> dict:
    from relags.synth import synthetic as S
    from relags.eval.benchmarks import eval_3dssg, normalise_gt
    from relags.pipeline import make_context

    inputs = S.load_inputs(ref)
    ctx = make_context(inputs, cfg, out)
    for getter in (ctx.scene, ctx.cameras, ctx.prune, ctx.hierarchy, ctx.lift, ctx.graph):
        getter()  # the stored stage outputs, as the evaluate stage reads them
    rows = eval_3dssg(normalise_gt(inputs), ctx.outputs(), cfg)
    return {(r["metric"], r["k"]): r["value"] for r in rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=3)
    ap.add_argument("--size", default="small")
    ap.add_argument("--seed", type=int, default=606, help="synthetic seed; the shipped graph model was trained on 0, 2 and 3, the query rule tuned on 101, 202, 303, 404 and 505")
    ap.add_argument("--workdir", type=Path, default=Path("/tmp/relags-bench-queries"))
    ap.add_argument("--set", action="append", default=[], help="config override, e.g. query.size_reference=0")
    args = ap.parse_args()

    from relags.scene_output import load_scene_output as load_scene_artifacts
    from relags.config import load_config
    from relags.synth import synthetic as S
    from relags.encoders import get_encoder
    from relags.pipeline import process_scene
    from relags.query import tree_search, triplet_search

    root = args.workdir / f"{args.size}_{args.seed}_{args.scenes}"
    if not (root / "manifest.yaml").is_file():
        S.generate_dataset(root, n_scenes=args.scenes, size=args.size, seed=args.seed)
    enc, cfg = get_encoder("minilm"), load_config(None, args.set)
    parts, trips, texts, ssg, secs = [], [], [], [], []
    for ref in S.list_scenes(root):
        out = args.workdir / "out" / root.name / ref.name
        t0 = time.perf_counter()
        process_scene(S.load_inputs(ref), cfg, out, evaluate=False)
        secs.append(time.perf_counter() - t0)
        art = load_scene_artifacts(out)
        parts += _part_rows(root / ref.name, art, enc, cfg.query, tree_search)
        trips += _triplet_rows(root / ref.name, art, enc, cfg.query, tree_search, triplet_search)
        texts += _text_rows(root / ref.name, art, enc, cfg.query, tree_search)
        ssg.append(_ssg_rows(ref, out, cfg))
    a, b = np.array(parts, float), np.array(trips, float)
    two = b[:, 0] == 1
    print(f"{args.scenes} {args.size} scenes (seed {args.seed}), pipeline {np.mean(secs):.1f} s per scene (cached runs are fast)")
    print(f"part queries: {len(a)}")
    print(f"  hierarchy (tree search): part selected {np.mean(a[:, 0] > a[:, 1]):.2f}, mean part IoU {np.nanmean(a[:, 0]):.3f}")
    print(f"  top level only         : part selected {np.mean(a[:, 2] > a[:, 3]):.2f}, mean part IoU {np.nanmean(a[:, 2]):.3f}")
    print(f"relation queries: {len(b)} ({int(two.sum())} with two instances of the subject class)")
    print(f"  all        : triplet {np.nanmean(b[:, 1]):.3f} vs concatenated {np.nanmean(b[:, 2]):.3f} mean subject IoU")
    if two.any():
        print(f"  two-instance: triplet {np.nanmean(b[two, 1]):.3f} vs concatenated {np.nanmean(b[two, 2]):.3f};"
              f" triplet better in {np.mean(b[two, 1] > b[two, 2]):.2f}, worse in {np.mean(b[two, 1] < b[two, 2]):.2f}")
    if two.any():
        print(f"  two-instance: triplet vs plain subject text {np.nanmean(b[two, 1]):.3f} vs {np.nanmean(b[two, 3]):.3f};"
              f" triplet better in {np.mean(b[two, 1] > b[two, 3]):.2f}, worse in {np.mean(b[two, 1] < b[two, 3]):.2f}")
    unseen = [c for c, n, _ in texts if n == 0]
    texts = [t for t in texts if t[1] > 0]
    per: dict[str, list] = {}
    for c, n, v in texts:
        per.setdefault(c, []).append(v)
    small = [v for _, n, v in texts if n < 100]
    print(f"text queries (classes present once): {len(texts)} over {len(per)} classes, mean IoU {np.nanmean([v for *_, v in texts]):.3f},"
          f" worst class {min(per, key=lambda c: np.nanmean(per[c]))} {min(np.nanmean(v) for v in per.values()):.3f};"
          f" objects < 100 Gaussians: {len(small)}, mean IoU {np.nanmean(small) if small else float('nan'):.3f}")
    print("  per class: " + ", ".join(f"{c} {np.nanmean(v):.2f}" for c, v in sorted(per.items())))
    if unseen:
        print(f"  left out, no view sees them (every Gaussian pruned): {', '.join(unseen)}")
    mean = lambda key: np.nanmean([d.get(key, np.nan) for d in ssg])  # noqa: E731
    print(f"3DSSG: triplet R@1% {mean(('triplet_recall', 1.0)):.3f} R@5% {mean(('triplet_recall', 5.0)):.3f} (paper protocol);"
          f" all-edges variant R@1% {mean(('triplet_recall_all_edges', 1.0)):.3f} R@5% {mean(('triplet_recall_all_edges', 5.0)):.3f};"
          f" predicate R@3 {mean(('predicate_recall', 3.0)):.3f}")
    print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")


if __name__ == "__main__":
    main()
