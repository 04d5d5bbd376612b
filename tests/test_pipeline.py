"""The in-process pipeline: artifacts, caching per stage, reuse across variants, failures, memory."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from relags import artifacts as A
from relags import manifest as M
from relags import frames as FR
from relags import peak_memory as PM
from relags import pipeline as P
from relags.config import RunConfig, load_config
from relags.errors import InputError

sys.path.insert(0, str(Path(__file__).parent / "flows"))
from tiny_synth import tiny_dataset, with_bad_scene  # noqa: E402

PARQUETS = ("gaussians", "clusters", "edges", "metrics", "timings")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    from relags.synth import synthetic

    root = tiny_dataset(tmp_path_factory.getbasetemp())
    return synthetic.load_inputs(synthetic.list_scenes(root)[0])


@pytest.fixture(scope="module")
def run(tiny, tmp_path_factory):
    out = tmp_path_factory.mktemp("pipeline") / "synthetic" / tiny.ref.name
    return P.process_scene(tiny, RunConfig(), out), out


def test_process_scene_writes_every_artifact_with_its_documented_schema(run, tiny):
    res, out = run
    assert [r.stage for r in res.records] == list(P.STAGE_NAMES) and {r.action for r in res.records} == {"ran"}
    for name in PARQUETS:
        import pyarrow.parquet as pq

        A.check_schema(name, pq.read_schema(A.artifact_path(out, name)), name)
    g = A.read_artifact(out, "gaussians")
    scene = res.outputs.scene
    assert g["gaussian_id"].tolist() == list(range(scene.n))
    np.testing.assert_array_equal(g["kept"], g["max_weight"] > RunConfig().prune.tau_contrib)  # strict, ALGORITHMS §2
    for lvl in ("level_1", "level_2", "level_3"):
        np.testing.assert_array_equal(g[lvl] >= 0, g["kept"])
    c = A.read_artifact(out, "clusters")
    for lvl, rows in c.groupby("level"):
        lab = g[f"level_{lvl}"].to_numpy()
        np.testing.assert_array_equal(rows.sort_values("cluster_id")["n_gaussians"], np.bincount(lab[lab >= 0]))
    m = A.read_artifact(out, "metrics")
    assert set(m["scene"]) == {tiny.ref.name} and set(m["variant"]) == {"default"} and len(m) > 0
    assert set(m["config_hash"]) == {res.manifest["config_hash"]}
    t = A.read_artifact(out, "timings")
    assert t["stage"].tolist() == list(P.STAGE_NAMES) and (t["peak_rss_mb"] > 0).all()
    man = M.read_manifest(out)
    assert man["status"] == "complete" and man["versions"]["numpy"] == np.__version__
    assert set(man["input_hashes"]) >= {"ply", "cameras", "language", "gt"}
    meta = A.read_meta(A.artifact_path(out, "gaussians"))
    assert set(meta["stages"]) == {"prune", "hierarchy"} and meta["config_hash"] == man["config_hash"]
    assert (out / "config.yaml").is_file()


def test_a_second_run_does_no_work_and_leaves_every_file_untouched(run, tiny):
    res, out = run
    before = {n: (A.artifact_path(out, n).read_bytes(), A.artifact_path(out, n).stat().st_mtime_ns) for n in PARQUETS}
    again = P.process_scene(tiny, RunConfig(), out)
    assert {r.action for r in again.records} == {"cached"}
    assert {n: (A.artifact_path(out, n).read_bytes(), A.artifact_path(out, n).stat().st_mtime_ns) for n in PARQUETS} == before
    assert {s["action"] for s in M.read_manifest(out)["stages"].values()} == {"cached"}


def test_objects_rebuilt_from_the_artifacts_equal_the_in_memory_ones(run):
    res, out = run
    g, c = A.read_artifact(out, "gaussians"), A.read_artifact(out, "clusters")
    h, h2 = res.outputs.hierarchy, FR.hierarchy_from_frame(g)
    np.testing.assert_array_equal(h2.labels, h.labels)
    for a, b in zip(h2.parents, h.parents):
        np.testing.assert_array_equal(a, b)
    lift, lift2 = res.outputs.lift, FR.lift_from_frame(c)
    for a, b in zip(lift2.features, lift.features):
        np.testing.assert_allclose(a, b, rtol=0, atol=0)
    pr = FR.prune_from_frame(g)
    np.testing.assert_array_equal(pr.kept, res.outputs.prune.kept)


def test_changing_a_lift_setting_reruns_lift_and_the_stages_after_it_only(run, tiny, tmp_path):
    _, out = run
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    res = P.process_scene(tiny, load_config(None, ["lift.tau_lang=1"]), copy)
    actions = {r.stage: r.action for r in res.records}
    assert actions == {"load": "cached", "prune": "cached", "hierarchy": "cached", "lift": "ran", "graph": "ran", "evaluate": "ran"}


def test_a_variant_reuses_the_stages_it_shares_with_a_donor(run, tiny, tmp_path):
    _, out = run
    cfg = load_config(None, ["lift.method=mean"])
    ctx = P.make_context(tiny, cfg, tmp_path / "mean", variant="rofa_off", donors=[out])
    recs = {n: P.run_stage(ctx, n).action for n in P.STAGE_NAMES}
    assert recs == {"load": "reused", "prune": "reused", "hierarchy": "reused", "lift": "ran", "graph": "ran", "evaluate": "ran"}
    g_donor, g_own = A.read_artifact(out, "gaussians"), A.read_artifact(tmp_path / "mean", "gaussians")
    assert g_own.equals(g_donor)
    from relags.config import config_hash

    # the hash of the config as run: encoder 'auto' resolved (no features record here: minilm)
    assert ctx.cfg.encoder.text == ctx.cfg.encoder.predicate == "minilm"
    assert A.read_meta(A.artifact_path(tmp_path / "mean", "gaussians"))["config_hash"] == config_hash(ctx.cfg)
    assert set(A.read_artifact(tmp_path / "mean", "metrics")["variant"]) == {"rofa_off"}


def test_a_truncated_ply_fails_the_load_stage_with_one_line_naming_the_file(tmp_path, tiny):
    from relags.synth import synthetic

    bad_root = with_bad_scene(Path(tiny.ref.root), tmp_path / "bad")
    inputs = synthetic.load_inputs(synthetic.list_scenes(bad_root, ["scene_bad"])[0])
    with pytest.raises(InputError) as err:
        P.process_scene(inputs, RunConfig(), tmp_path / "out")
    man = M.read_manifest(tmp_path / "out")
    assert man["status"] == "failed" and man["stages"]["load"]["status"] == "failed"
    reason = man["stages"]["load"]["reason"]
    assert "\n" not in reason and "point_cloud.ply" in reason and reason == str(err.value)


def test_peak_memory_covers_an_allocation_made_inside_the_block():
    with PM.PeakMemory() as outer:
        base = (PM.status_kb("VmRSS") or 0) / 1024
        block = np.ones(160 * 2**20 // 8)  # 160 MiB, touched
        block.sum()
        del block
    assert outer.peak_mb >= base + 150
    with PM.PeakMemory() as small:
        pass
    assert small.peak_mb < outer.peak_mb - 100  # the high-water mark was reset on entry


def test_the_prune_stage_rasterises_with_the_runs_render_near(tiny):
    """``render`` is in the prune stage's key, so ``render.near`` must reach the rasteriser: with
    ``near`` past a share of the Gaussians' farthest view depth, those get no weight in any view."""
    from dataclasses import replace

    from relags.render import max_contribution

    ctx0 = P.make_context(tiny, RunConfig(), None, stages=("load", "prune"))
    P.run_stage(ctx0, "load")
    scene, cams = ctx0.scene(), ctx0.cameras()
    depth = np.max([scene.means @ c.R[2] + c.t[2] for c in cams], axis=0)  # farthest view depth per centre
    near = max(0.3, float(np.quantile(depth, 0.3)))
    cfg = RunConfig()
    cfg = replace(cfg, render=replace(cfg.render, near=near))
    ctx = P.make_context(tiny, cfg, None, stages=("load", "prune"))
    for name in ("load", "prune"):
        P.run_stage(ctx, name)
    got = ctx.frames["gaussians"]["max_weight"].to_numpy()
    np.testing.assert_array_equal(got, max_contribution(scene, cams, near=near))
    assert (got[depth <= near] == 0).all() and (got[depth > near] > 0).any()
    default = max_contribution(scene, cams, near=RunConfig().render.near)
    assert (default[depth <= near] > 0).sum() > 0.25 * (depth <= near).sum()  # the default near keeps them


def test_the_graph_stage_key_follows_the_models_weights(tiny, tmp_path):
    import shutil

    from relags.graph.predict import SHIPPED_MODEL

    for f in SHIPPED_MODEL.parent.glob("model*"):
        shutil.copy(f, tmp_path / f.name)
    cfg = load_config(None, [f"graph.model={tmp_path / 'model.onnx'}"])
    before = P.stage_keys(P.make_context(tiny, cfg, None))
    meta = json.loads((tmp_path / "model.json").read_text())
    meta["sha256"] = "0" * 64  # a retrained model written over the same path
    (tmp_path / "model.json").write_text(json.dumps(meta))
    after = P.stage_keys(P.make_context(tiny, cfg, None))
    assert after["graph"] != before["graph"] and after["evaluate"] != before["evaluate"]
    assert all(after[s] == before[s] for s in ("load", "prune", "hierarchy", "lift"))


def test_training_graphs_from_a_processed_scene_are_the_graph_stages_boxes_and_features(run, tiny):
    from relags.graph.build import cluster_boxes
    from relags.graph.frame import reference_yaw, rotate_obbs
    from relags.graph.processed import processed_scan
    from relags.graph.vocab import PREDICATES_3DSSG

    _, out = run
    gt = Path(tiny.ref.root) / tiny.ref.name / "gt"
    ctx = P.make_context(tiny, RunConfig(), out)
    sg = processed_scan("s", gt, ctx, "reference_view", min_purity=0.6)
    hier, lift = ctx.hierarchy(), ctx.lift()
    top = np.asarray(hier.labels)[-1]
    m = len(hier.sizes[-1])
    assert len(sg.obbs) == m and sg.features.shape == lift.features[-1].shape
    # the lifted features as they are: unit rows, and zero rows for the clusters no view labels
    # (hierarchy.trace=dominant: a fragment never seen in front, docs/hierarchy.md)
    np.testing.assert_allclose(sg.features, lift.features[-1], atol=1e-6)
    seen = np.asarray(lift.n_views[-1]) > 0
    assert seen.any()
    np.testing.assert_allclose(np.linalg.norm(sg.features[seen], axis=1), 1.0, atol=1e-5)
    assert not sg.features[~seen].any()
    scene, gcfg = ctx.scene(), RunConfig().graph
    boxes = cluster_boxes(np.asarray(scene.means, np.float64), top, m, gcfg.sor_neighbors, gcfg.sor_std, scene.opacities, gcfg.box_opacity)
    boxes = rotate_obbs(boxes, reference_yaw(ctx.cameras()))
    for a, b in zip(sg.obbs, boxes):
        np.testing.assert_allclose(a.center, b.center, atol=1e-9)
    # every training relation joins two clusters that stand for an annotated pair, by a plain loop
    inst = np.load(gt / "instances.npy")
    rels = json.loads((gt / "3dssg" / "relationships.json").read_text())["scans"][0]["relationships"]
    names = {r[3] for r in rels}
    for a, b, p in sg.relations:
        ia, ib = sg.object_ids[a], sg.object_ids[b]
        for c, i in ((a, ia), (b, ib)):
            ids, n = np.unique(inst[top == c], return_counts=True)
            assert ids[np.argmax(n)] == i and n.max() >= 0.6 * n.sum()
        assert [int(ia), int(ib), PREDICATES_3DSSG[p]] in [[r[0], r[1], r[3]] for r in rels] and PREDICATES_3DSSG[p] in names
    assert len(sg.relations) > 0
