"""Fuzz: 3DGS ``cameras.json`` and nerfstudio ``transforms.json`` (structural JSON mutations
and byte-level edits of the text), through ``read_cameras`` (format detection included)."""

from __future__ import annotations

import json

import pytest
from hypothesis import given
from hypothesis import strategies as st

from _camera_seeds import cameras, validate_cameras
from _fuzz_harness import byte_mutation, check, dump_json, fuzz_settings, json_mutation
from relags.errors import CameraError
from relags.io import read_cameras, write_cameras_json, write_transforms_json

FMT = "camera_json"


@pytest.fixture(scope="module")
def seeds(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz_camjson")
    write_cameras_json(cameras(), d / "cameras.json")
    write_transforms_json(cameras(), d / "transforms.json")
    return {n: json.loads((d / n).read_text()) for n in ("cameras.json", "transforms.json")}, d


def run(folder, name: str, data: bytes):
    p = folder / name
    p.write_bytes(data)
    out = check(FMT, lambda: read_cameras(p), [p])
    if isinstance(out, Exception):
        assert isinstance(out, CameraError), repr(out)
    else:
        validate_cameras(out)
    return out


def test_seeds_load(seeds):
    values, d = seeds
    for name, v in values.items():
        assert len(run(d, name, dump_json(v))) == 3


@fuzz_settings()
@given(st.sampled_from(["cameras.json", "transforms.json"]), st.data())
def test_structural_mutations(seeds, name, data):
    values, d = seeds
    run(d, name, dump_json(data.draw(json_mutation(values[name]))))


@fuzz_settings()
@given(st.sampled_from(["cameras.json", "transforms.json"]), st.data())
def test_byte_mutations(seeds, name, data):
    values, d = seeds
    run(d, name, data.draw(byte_mutation(dump_json(values[name]), max_ops=4)))
