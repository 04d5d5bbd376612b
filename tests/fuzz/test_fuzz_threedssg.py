"""Fuzz: 3DSSG ``objects.json`` and ``relationships.json`` (the instance mesh is a point PLY:
``test_fuzz_ply_points.py``)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from _fuzz_harness import byte_mutation, check, dump_json, fuzz_settings, json_mutation
from _ply_seeds import point_seeds
from relags.datasets.base import SceneInputs, SceneRef
from relags.datasets.threedssg import ThreeDSSGGT, load_3dssg_gt
from relags.datasets.vocab import predicates
from relags.errors import DatasetError

FMT = "3dssg_json"
SCAN = "4acaebcc-6c10-2a2a-858b-29c7e4fb410d"
SEEDS = {
    "objects.json": {"scans": [{"scan": SCAN, "objects": [
        {"id": "1", "label": "floor", "global_id": "188", "attributes": {"color": ["gray"]}},
        {"id": "2", "label": "chair", "global_id": "5"}, {"id": 3, "label": "Table"}]}]},
    "relationships.json": {"scans": [{"scan": SCAN, "split": 0, "objects": {"1": "floor", "2": "chair"},
                                      "relationships": [[2, 1, 15, "standing on"], [3, 1, 15, "standing on"],
                                                        [2, 3, 6, "close by"]]},
                                     {"scan": SCAN, "split": 1, "objects": {"3": "table", "2": "chair"},
                                      "relationships": [[3, 2, 6, "close by"], [2, 3, 6, "close by"]]}]},
}  # fmt: skip


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzz_3dssg")
    (root / SCAN).mkdir()
    inst = root / SCAN / "labels.instances.annotated.v2.ply"
    inst.write_bytes(point_seeds()["3rscan_le"])
    gt = {"objects": root / "objects.json", "relationships": root / "relationships.json", "instances": inst}
    (root / "relationships.txt").write_text("\n".join(predicates()), encoding="utf-8")  # as shipped: no trailing newline
    return SceneInputs(SceneRef("3dssg", SCAN, root), inst, inst, None, None, gt)


def run(inputs, name: str, data: bytes):
    for n, v in SEEDS.items():
        inputs.gt[n.split(".")[0]].write_bytes(data if n == name else dump_json(v))
    files = [inputs.gt["objects"], inputs.gt["relationships"], inputs.gt["instances"]]
    out = check(FMT, lambda: load_3dssg_gt(inputs), files, named=[inputs.gt[name.split(".")[0]]])
    if isinstance(out, Exception):
        assert isinstance(out, DatasetError), repr(out)
    else:
        assert isinstance(out, ThreeDSSGGT)
        assert out.objects["id"].dtype == np.int64 and out.objects["class_index"].dtype == np.int64
        assert all(isinstance(v, str) for v in out.objects["label"])
        r = out.relationships
        assert all(r[c].dtype == np.int64 for c in ("src", "dst", "predicate"))
        assert ((r["predicate"] >= 0) & (r["predicate"] < 27)).all()
        assert out.object_ids.shape == (len(out.points),)
    return out


def test_seeds_load(inputs):
    out = run(inputs, "objects.json", dump_json(SEEDS["objects.json"]))
    # the relationship file's objects win; its two split entries are merged (a repeated triple once)
    assert out.objects["id"].tolist() == [1, 2, 3] and len(out.relationships) == 4


@fuzz_settings()
@given(st.sampled_from(sorted(SEEDS)), st.data())
def test_structural_mutations(inputs, name, data):
    run(inputs, name, dump_json(data.draw(json_mutation(SEEDS[name]))))


@fuzz_settings()
@given(st.sampled_from(sorted(SEEDS)), st.data())
def test_byte_mutations(inputs, name, data):
    run(inputs, name, data.draw(byte_mutation(dump_json(SEEDS[name]), max_ops=4)))
