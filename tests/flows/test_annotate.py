"""The annotate flow: exports in the 3DSSG layout and a PLY with per-Gaussian level labels."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from flows.annotate import ANNOTATE_STAGES, annotate_plan
from flows.benchmark import run_benchmark_flow
from flows.runner import task_runner
from relags import artifacts as A
from relags.io import read_gaussians
from tiny_synth import OVERRIDES


def test_annotate_on_dask_writes_3dssg_relationships_and_a_level_labelled_ply(reference, cluster, tiny_root, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(Path(reference.run_dir).parents[1] / "synthetic", out / "synthetic")  # stages are current: only exports run
    plan = annotate_plan(out, dataset="synthetic", root=tiny_root, overrides=OVERRIDES, run_id="ann")
    assert plan.specs[0].stages == ANNOTATE_STAGES and "evaluate" not in ANNOTATE_STAGES
    s = run_benchmark_flow(plan, task_runner(cluster), export=True)
    assert s.n_failed == 0 and {r.action for r in s.records} == {"cached"}
    scene_dir = out / "synthetic" / "scene_000"
    js = json.loads((scene_dir / "annotations" / "relationships.json").read_text())
    scan = js["scans"][0]
    clusters = A.read_artifact(scene_dir, "clusters")
    edges = A.read_artifact(scene_dir, "edges")
    top = clusters["level"].max()
    assert scan["scan"] == "scene_000" and len(scan["objects"]) == (clusters["level"] == top).sum()
    assert len(scan["parts"]) == (clusters["level"] < top).sum()
    assert len(scan["relationships"]) == len(scan["relationship_scores"]) == sum(len(p) > 0 for p in edges["predicates"])
    for s_id, o_id, pid, name in scan["relationships"]:
        assert str(s_id) in scan["objects"] or str(s_id) in scan["parts"]
        assert scan["predicates"][pid] == name
    for obj, classes in scan["object_scores"].items():
        assert classes == sorted(classes, key=lambda c: -c[1]) and scan["objects"][obj] == (classes[0][0] if classes else "unknown")
    g = A.read_artifact(scene_dir, "gaussians")
    ply = read_gaussians(scene_dir / "annotations" / "levels.ply")
    for lvl in ("level_1", "level_2", "level_3"):
        np.testing.assert_array_equal(np.asarray(ply.extra[lvl]), g[lvl].to_numpy())
