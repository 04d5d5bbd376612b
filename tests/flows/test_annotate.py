"""The annotate flow: 3DSSG / 3RScan exports that a 3DSSG-style reader accepts, a PLY with per-Gaussian
level labels, and a status line naming the folders written."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from flows.annotate import ANNOTATE_STAGES, annotate_plan
from flows.benchmark import run_benchmark_flow
from flows.runner import task_runner
from reference.annotations import read_3dssg_subset, select_predicates_ref
from relags import artifacts as A
from relags.datasets.threedssg import read_relationships
from relags.graph.vocab import PREDICATES_3DSSG
from relags.io import read_gaussians, read_points_ply
from tiny_synth import OVERRIDES


def _check_exports(scene_dir: Path) -> None:
    """The scene's annotations against its clusters / edges / gaussians artifacts."""
    ann = scene_dir / "annotations"
    clusters, edges = A.read_artifact(scene_dir, "clusters"), A.read_artifact(scene_dir, "edges")
    top = int(clusters["level"].max())
    (scan,) = json.loads((ann / "relationships.json").read_text())["scans"]
    assert scan["scan"] == scene_dir.name and len(scan["objects"]) == (clusters["level"] == top).sum()
    want = [(int(s) + 1, int(d) + 1, pid, name) for lv, s, d, p, sc in zip(edges["level"], edges["src"], edges["dst"], edges["predicates"], edges["scores"])
            if lv == top for pid, name, _ in select_predicates_ref(list(p), list(sc), 0.05, 3, PREDICATES_3DSSG)]  # fmt: skip
    assert want and list(read_relationships(ann / "relationships.json").itertuples(index=False, name=None)) == want
    names = read_3dssg_subset(ann)[scene_dir.name]  # every id decodes through relationships.txt, no `none`
    assert names == [(scan["objects"][str(s)], n, scan["objects"][str(o)]) for s, o, _, n in want]
    (objs,) = json.loads((ann / "objects.json").read_text())["scans"]
    by_id = {o["id"]: o for o in objs["objects"]}
    assert set(by_id) == set(scan["objects"]) and all(by_id[i]["label"] == scan["objects"][i] for i in by_id)
    g = A.read_artifact(scene_dir, "gaussians")
    pc = read_points_ply(ann / "labels.instances.annotated.v2.ply")
    oid = np.asarray(pc.props["objectId"]).astype(np.int64)
    lab = np.full(len(oid), -1, np.int64)
    lab[g["gaussian_id"].to_numpy()] = g[f"level_{top}"].to_numpy()
    np.testing.assert_array_equal(oid, np.where(lab >= 0, lab + 1, 0))  # 0 for pruned Gaussians
    assert (oid[~g.set_index("gaussian_id").sort_index()["kept"].to_numpy()] == 0).all()
    assert {str(i) for i in np.unique(oid) if i} <= set(by_id)  # objects.json and the PLY join on objectId
    ply = read_gaussians(ann / "levels.ply")
    for lvl in (c for c in g.columns if c.startswith("level_")):
        np.testing.assert_array_equal(np.asarray(ply.extra[lvl]), g[lvl].to_numpy())


def test_annotate_on_dask_writes_3dssg_files_that_a_3dssg_reader_accepts(reference, cluster, tiny_root, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(Path(reference.run_dir).parents[1] / "synthetic", out / "synthetic")  # stages are current: only exports run
    plan = annotate_plan(out, dataset="synthetic", root=tiny_root, overrides=OVERRIDES, run_id="ann")
    assert plan.specs[0].stages == ANNOTATE_STAGES and "evaluate" not in ANNOTATE_STAGES
    s = run_benchmark_flow(plan, task_runner(cluster), export=True)
    assert s.n_failed == 0 and {r.action for r in s.records} == {"cached"}
    _check_exports(out / "synthetic" / "scene_000")


def test_annotate_cli_prints_the_folder_it_wrote(reference, tiny_root, tmp_path, capsys):
    from flows.cli import main

    out = tmp_path / "out"
    shutil.copytree(Path(reference.run_dir).parents[1] / "synthetic" / "scene_000", out / "custom" / "scene_000")
    argv = ["annotate", str(tiny_root / "scene_000"), "--out", str(out), "--in-process", "--no-progress"]
    capsys.readouterr()
    assert main(argv + [x for o in OVERRIDES for x in ("--set", o)]) == 0
    lines = capsys.readouterr().out.splitlines()
    folder = out / "custom" / "scene_000" / "annotations"
    assert f"annotations: {folder}" in lines and not any("<" in ln for ln in lines), lines
    _check_exports(folder.parent)
