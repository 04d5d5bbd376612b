"""The synthetic dataset end to end: determinism, read-back by the project's readers, invariants.

One tiny dataset (2 scenes, seed 0) is written once through the real CLI and shared by the tests.
"""

from __future__ import annotations

import csv
import filecmp
import json
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from reference.synthetic import object_points, prim_boundary_points, rasterize_polygon_loop

from relags.datasets import vocab
from relags.synth import synthetic
from relags.synth.synthetic import SIZES, SynthConfig, generate_dataset, list_scenes, load_inputs
from relags.errors import DatasetError, InputError

SHELL = ("floor", "ceiling", "wall")


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    from flows.cli import main

    out = tmp_path_factory.mktemp("synth") / "data"
    assert main(["synth", str(out), "--scenes", "2", "--size", "tiny", "--seed", "0"]) == 0
    return out


@pytest.fixture(scope="module")
def other(tmp_path_factory) -> Path:
    """Seed 1, 2DGS, SH degree 1."""
    return generate_dataset(tmp_path_factory.mktemp("synth1"), 1, "tiny", 1, kind="2dgs", sh_degree=1)


def _scene(root: Path, i: int = 0) -> Path:
    return root / f"scene_{i:03d}"


def _files(d: Path) -> list[str]:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*") if p.is_file())


def _json(p: Path):
    return json.loads(p.read_text())


def test_same_seed_writes_identical_bytes(root, tmp_path):
    again = generate_dataset(tmp_path / "again", 1, "tiny", 0)
    a, b = _scene(root), _scene(again)
    assert _files(a) == _files(b)
    diff = [f for f in _files(a) if not filecmp.cmp(a / f, b / f, shallow=False)]
    assert diff == []


def test_another_seed_gives_another_room(root, other):
    a, b = _json(_scene(root) / "gt/scene.json"), _json(_scene(other) / "gt/scene.json")
    assert a["room"]["size"] != b["room"]["size"]
    assert (_scene(root) / "gt/3dssg/relationships.json").read_bytes() != (_scene(other) / "gt/3dssg/relationships.json").read_bytes()


def test_the_two_scenes_of_one_seed_differ(root):
    a, b = _json(_scene(root, 0) / "gt/scene.json"), _json(_scene(root, 1) / "gt/scene.json")
    assert a["room"] != b["room"]


def test_manifest_lists_the_scenes_and_settings(root):
    m = yaml.safe_load((root / "manifest.yaml").read_text())
    assert m["dataset"] == "synthetic" and m["size"] == "tiny" and m["seed"] == 0 and m["encoder"] == "minilm"
    assert m["scenes"] == ["scene_000", "scene_001"]
    refs = list_scenes(root)
    assert [r.name for r in refs] == m["scenes"] and all(r.dataset == "synthetic" for r in refs)
    assert [r.name for r in list_scenes(root, ["scene_001"])] == ["scene_001"]


def test_every_written_file_reads_back_with_the_project_readers(root, other):
    from relags.io import read_gaussians, read_points_ply
    from relags.io.cameras import read_cameras
    from relags.io.language import read_language_features

    for r, kind, deg in ((root, "3dgs", 3), (other, "2dgs", 1)):
        inp = load_inputs(list_scenes(r)[0])
        g = read_gaussians(inp.ply)
        assert g.kind == kind and g.sh_degree == deg
        n = g.n
        for key in ("instances", "parts", "subparts", "floaters"):
            assert np.load(inp.gt[key]).shape == (n,)
        cams = read_cameras(inp.cameras)
        colmap = read_cameras(inp.gt["colmap"])
        assert len(cams) == SIZES["tiny"].views == len(colmap)
        for a, b in zip(cams, colmap):
            assert a.name == b.name
            np.testing.assert_allclose(a.viewmat, b.viewmat, rtol=0, atol=1e-9)
            np.testing.assert_allclose(a.K, b.K, rtol=0, atol=1e-9)
        feats = read_language_features(inp.language, [c.name for c in cams])
        for i, cam in enumerate(cams):
            v = feats[i]
            assert v.seg.shape == (4, cam.height, cam.width)
            np.testing.assert_allclose(np.linalg.norm(v.features, axis=1), 1.0, rtol=0, atol=1e-5)
            assert (inp.images / f"{cam.name}.png").is_file()
            assert np.load(inp.gt["id_maps"] / f"{cam.name}.npy").shape == (3, cam.height, cam.width)
        for key in ("3dssg_instances", "scannet_labels"):
            pc = read_points_ply(inp.gt[key])
            assert len(pc) == n
            np.testing.assert_allclose(pc.xyz, g.means, rtol=0, atol=1e-6)


def test_each_part_lies_within_its_objects_box(root):
    d = _scene(root)
    scene = _json(d / "gt/scene.json")
    inst, part, sub = (np.load(d / f"gt/{k}.npy") for k in ("instances", "parts", "subparts"))
    from relags.io import read_gaussians

    means = np.asarray(read_gaussians(d / "model/point_cloud/iteration_30000/point_cloud.ply").means)
    part_obj = {p["id"]: o["id"] for o in scene["objects"] for p in o["parts"]}
    sub_part = {s["id"]: p["id"] for o in scene["objects"] for p in o["parts"] for s in p["subparts"]}
    surf = inst >= 0
    assert np.array_equal(np.vectorize(part_obj.get)(part[surf]), inst[surf])
    assert np.array_equal(np.vectorize(sub_part.get)(sub[surf]), part[surf])
    n_checked = 0
    for o in scene["objects"]:
        if "box" not in o:
            continue
        c, R, h = (np.asarray(o["box"][k]) for k in ("center", "R", "half_extents"))
        R = R.reshape(3, 3)
        loc = (means[inst == o["id"]] - c) @ R
        assert np.all(np.abs(loc) <= h + 0.005), o["class"]
        for p in o["parts"]:  # every primitive of every part lies in the object's box too
            for s in p["subparts"]:
                for q in s["primitives"]:
                    loc = (prim_boundary_points(q) - c) @ R
                    assert np.all(np.abs(loc) <= h + 0.005), (o["class"], p["name"])
        n_checked += 1
    assert n_checked >= 5


def _rels(d: Path):
    r = _json(d / "gt/3dssg/relationships.json")["scans"][0]
    return r["objects"], [tuple(x) for x in r["relationships"]]


@pytest.mark.parametrize("i", [0, 1])
def test_standing_and_lying_subjects_touch_the_top_of_their_support(root, i):
    d = _scene(root, i)
    objs = {o["id"]: o for o in _json(d / "gt/scene.json")["objects"]}
    names, rels = _rels(d)
    sup = [(s, o) for s, o, _, p in rels if p in ("standing on", "lying on")]
    assert sup, "every room has something standing on the floor"
    for s, o in sup:
        ps = object_points(objs[s])
        bottom = ps[:, 2].min()
        if names[str(o)] == "floor":
            assert abs(bottom) <= 0.01
            continue
        po = object_points(objs[o])
        lo, hi = ps[:, :2].min(0), ps[:, :2].max(0)
        under = po[(po[:, 2] <= bottom + 0.01) & np.all((po[:, :2] > lo - 0.3) & (po[:, :2] < hi + 0.3), axis=1)]
        assert len(under) and abs(under[:, 2].max() - bottom) <= 0.01, (names[str(s)], names[str(o)])


def test_hanging_objects_touch_a_wall_and_stand_on_nothing(root):
    for i in (0, 1):
        d = _scene(root, i)
        sc = _json(d / "gt/scene.json")
        objs = {o["id"]: o for o in sc["objects"]}
        walls = [o["id"] for o in sc["objects"] if o["class"] == "wall"]
        names, rels = _rels(d)
        for s, o, _, p in rels:
            if p != "hanging on":
                continue
            w = sc["room"]["walls"][walls.index(o)]
            pts = object_points(objs[s])
            dist = (pts[:, :2] - np.asarray(w["start"])) @ np.asarray(w["n"])
            assert dist.min() <= 0.03 and pts[:, 2].min() > 0.05
            assert not any(a == s and q in ("standing on", "lying on", "supported by") for a, _, _, q in rels)


def test_relationship_predicates_follow_the_3dssg_vocabulary(root):
    preds = vocab.predicates()
    classes = set(vocab.classes160())
    names, rels = _rels(_scene(root))
    assert set(names.values()) <= classes
    for s, o, pid, p in rels:
        assert preds[pid] == p and pid > 0 and s != o and str(s) in names and str(o) in names
    objects = _json(_scene(root) / "gt/3dssg/objects.json")["scans"][0]["objects"]
    assert {o["id"]: o["label"] for o in objects} == names


def test_some_class_occurs_twice_in_every_scene(root, other):
    for d in (_scene(root, 0), _scene(root, 1), _scene(other)):
        names, _ = _rels(d)
        cls = [c for c in names.values() if c not in SHELL + ("door", "window")]
        assert len(cls) > len(set(cls))


def test_floaters_make_up_the_configured_share(root, other):
    from relags.io import read_gaussians

    for r, frac in ((root, 0.08), (other, 0.08)):
        d = _scene(r)
        fl = np.load(d / "gt/floaters.npy")
        n = len(fl)
        assert abs((fl > 0).sum() / n - frac) <= 1.0 / n
        assert abs((fl == 2).sum() - (fl == 1).sum()) <= 1
        g = read_gaussians(d / "model/point_cloud/iteration_30000/point_cloud.ply")
        assert g.opacities[fl == 1].max() <= 0.05 + 1e-6 and g.opacities[fl == 0].min() >= 0.9 - 1e-6
        inst = np.load(d / "gt/instances.npy")
        assert np.all(inst[fl > 0] == -1) and np.all(inst[fl == 0] >= 1)


def test_hidden_floaters_get_no_weight_in_any_view(root, other):
    from relags.io import read_gaussians
    from relags.io.cameras import read_cameras
    from relags.render import rasterize

    for r in (root, other):
        d = _scene(r)
        g = read_gaussians(d / "model/point_cloud/iteration_30000/point_cloud.ply")
        fl = np.load(d / "gt/floaters.npy")
        mw = np.zeros(g.n, np.float32)
        for cam in read_cameras(d / "model/cameras.json"):
            mw = np.maximum(mw, rasterize(g, cam, color=False, max_weight=True).max_weight)
        assert mw[fl == 2].max() <= 5e-4  # pruned by MWP at the paper's tau_contrib
        assert (mw[fl == 0] > 5e-4).mean() > 0.8  # most surface splats are seen


def test_outlier_share_is_as_configured_and_the_features_say_so(root):
    from relags.synth.objects import CLASSES
    from relags.encoders import get_encoder
    from relags.io.language import read_language_features

    d = _scene(root)
    rec = _json(d / "gt/outliers.json")
    assert rec["share"] == SynthConfig().outlier_share
    assert len(rec["outliers"]) == round(rec["share"] * rec["object_masks"]) and rec["object_masks"] > 10
    names, _ = _rels(d)
    emb = get_encoder("minilm").encode(CLASSES)
    views = sorted(p.name[: -len("_s.npy")] for p in (d / "source/language_features").glob("*_s.npy"))
    feats = read_language_features(d / "source/language_features", views)
    wrong, n_obj = set(), 0
    for i, v in enumerate(views):
        ids = np.load(d / "gt/id_maps" / f"{v}.npy")[0]
        local, rows = feats[i].level("l")
        for k in range(rows.shape[0]):
            gt = np.bincount(ids[(local == k) & (ids >= 0)] if ((local == k) & (ids >= 0)).any() else [0]).argmax()
            cls = names.get(str(gt), "floor")
            if cls in SHELL:
                continue
            n_obj += 1
            if CLASSES[int(np.argmax(emb @ rows[k]))] != cls:
                wrong.add((v, k))
    assert n_obj == rec["object_masks"]
    assert wrong == {(o["view"], o["mask"]) for o in rec["outliers"]}


def test_masks_nest_subpart_in_part_in_object_in_every_view(root):
    from relags.io.language import read_language_features

    d = _scene(root)
    views = sorted(p.name[: -len("_s.npy")] for p in (d / "source/language_features").glob("*_s.npy"))
    feats = read_language_features(d / "source/language_features", views)
    for i in range(len(views)):
        v = feats[i]
        for child, parent in (("s", "m"), ("m", "l"), ("default", "l")):
            c, _ = v.level(child)
            p, _ = v.level(parent)
            for k in np.unique(c[c >= 0]):
                under = np.unique(p[c == k])
                assert len(under) == 1 and under[0] >= 0, (views[i], child, k)


def test_lerf_frames_carry_object_and_part_queries_whose_polygons_cover_the_masks(root):
    d = _scene(root)
    levels = _json(d / "gt/lerf/query_levels.json")
    assert set(levels.values()) == {"object", "part"}
    frames = sorted((d / "gt/lerf/label/scene_000").glob("*.json"))
    assert len(frames) >= 2
    names = {o["id"]: o for o in _json(d / "gt/scene.json")["objects"]}
    for f in frames:
        js = _json(f)
        assert (f.with_suffix(".png")).is_file()
        assert {o["category"] for o in js["objects"]} <= set(levels)
        ids = np.load(d / "gt/id_maps" / f"{f.stem}.npy")
        h, w = ids.shape[1:]
        for o in js["objects"][:3]:
            if levels[o["category"]] != "object":
                continue
            mask = np.isin(ids[0], [k for k, v in names.items() if v["class"] == o["category"]])
            poly = rasterize_polygon_loop(o["segmentation"], h, w)
            assert (poly & ~mask).sum() <= 0.05 * poly.sum() + 2


def test_scannetpp_queries_label_their_subject_and_object(root):
    d = _scene(root)
    rows = list(csv.DictReader(open(d / "gt/scannetpp/queries.csv")))
    lab = np.load(d / "gt/scannetpp/query_labels.npy")
    inst = np.load(d / "gt/instances.npy")
    _, rels = _rels(d)
    assert len(rows) >= 1 and lab.shape == (len(rows), len(inst))
    for r, row in zip(rows, lab):
        s, o = int(r["subject_id"]), int(r["object_id"])
        assert (s, o, r["predicate"]) in {(a, b, p) for a, b, _, p in rels}
        assert np.array_equal(row == 1, inst == s) and np.array_equal(row == 2, inst == o)


def test_scannet_labels_are_the_nyu40_ids_of_each_gaussian(root):
    from relags.io import read_points_ply

    d = _scene(root)
    pc = read_points_ply(d / "gt/scannet/scene_000_vh_clean_2.labels.ply")
    inst = np.load(d / "gt/instances.npy")
    label = pc.props["label"]
    assert np.all(label[inst < 0] == 0) and np.all((label[inst >= 0] >= 1) & (label[inst >= 0] <= 40))
    nyu = vocab.nyu40()
    objs = {o["id"]: o["class"] for o in _json(d / "gt/scene.json")["objects"]}
    floor = [k for k, v in objs.items() if v == "floor"][0]
    assert np.all(label[inst == floor] == nyu.id_of("floor"))


def test_synthetic_yaml_mirrors_the_code_defaults():
    y = yaml.safe_load((Path(synthetic.__file__).resolve().parents[2] / "datasets/synthetic.yaml").read_text())
    assert y["sizes"] == {k: vars(v) for k, v in SIZES.items()}
    import dataclasses

    conf = dataclasses.asdict(SynthConfig())
    conf["n_objects"] = list(conf["n_objects"])
    assert y["defaults"] == conf
    assert set(y["gt"]) == set(synthetic.GT_FILES) - {"colmap"} | {"scannet_labels"}


def test_bad_inputs_raise_one_line_errors(tmp_path):
    with pytest.raises(DatasetError, match="manifest"):
        list_scenes(tmp_path)
    (tmp_path / "manifest.yaml").write_text("dataset: scannet\nscenes: [a]\n")
    with pytest.raises(DatasetError, match="not a synthetic manifest"):
        list_scenes(tmp_path)
    (tmp_path / "manifest.yaml").write_text("dataset: synthetic\nscenes: [a]\n")
    with pytest.raises(DatasetError, match="unknown scenes b"):
        list_scenes(tmp_path, ["b"])
    with pytest.raises(DatasetError, match="incomplete"):
        load_inputs(list_scenes(tmp_path)[0])
    for bad in ({"size": "huge"}, {"kind": "nerf"}, {"sh_degree": 4}, {"floater_fraction": 0.9}):
        with pytest.raises(InputError) as e:
            SynthConfig(**bad)
        assert "\n" not in str(e.value)


@pytest.mark.slow
@pytest.mark.skipif(not os.environ.get("RELAGS_SLOW"), reason="slow (two worker processes load the encoder): set RELAGS_SLOW=1")
def test_parallel_workers_write_the_same_bytes_as_one_process(tmp_path):
    a = generate_dataset(tmp_path / "one", 2, "tiny", 4)
    b = generate_dataset(tmp_path / "two", 2, "tiny", 4, workers=2)
    files = _files(a)
    assert files == _files(b)
    assert [f for f in files if not filecmp.cmp(a / f, b / f, shallow=False)] == []
