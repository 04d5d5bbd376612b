"""Fuzz: LERF-OVS labelme frames (``label/<scene>/frame_*.json``)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from _fuzz_harness import byte_mutation, check, dump_json, fuzz_settings, json_mutation
from relags.datasets.base import SceneInputs, SceneRef
from relags.datasets.lerf import LerfFrame, load_lerf_frames
from relags.errors import DatasetError

FMT = "lerf_labelme"
SEED = {
    "info": {"name": "frame_00001.jpg", "width": 986, "height": 728},
    "objects": [
        {"category": "waldo", "segmentation": [[10.5, 20.0], [40.0, 22.0], [30.0, 60.25]], "bbox": [10.5, 20, 40, 60.25]},
        {"category": "rubber duck", "segmentation": [[100, 100], [120, 100], [120, 130], [100, 130]]},
    ],
}


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzz_lerf")
    (root / "label" / "teatime").mkdir(parents=True)
    return SceneInputs(SceneRef("lerf", "teatime", root), root, root, None, None, {"lerf_labels": root / "label"})


def run(inputs, data: bytes):
    p = inputs.ref.root / "label" / "teatime" / "frame_00001.json"
    p.write_bytes(data)
    out = check(FMT, lambda: load_lerf_frames(inputs), [p])
    if isinstance(out, Exception):
        assert isinstance(out, DatasetError), repr(out)
    else:
        (fr,) = out
        assert isinstance(fr, LerfFrame) and isinstance(fr.name, str)
        assert isinstance(fr.width, int) and isinstance(fr.height, int) and fr.width > 0 and fr.height > 0
        for o in fr.objects:
            assert isinstance(o["category"], str)
            assert all(isinstance(v, float) and math.isfinite(v) for pt in o["segmentation"] for v in pt)
        assert all(isinstance(c, str) for c in fr.categories)
    return out


def test_seed_loads(inputs):
    (fr,) = run(inputs, dump_json(SEED))
    assert fr.name == "frame_00001" and fr.categories == ("rubber duck", "waldo")


@fuzz_settings()
@given(st.data())
def test_structural_mutations(inputs, data):
    run(inputs, dump_json(data.draw(json_mutation(SEED))))


@fuzz_settings()
@given(st.data())
def test_byte_mutations(inputs, data):
    run(inputs, data.draw(byte_mutation(dump_json(SEED), max_ops=4)))
