"""Fuzz: point / labelled-mesh PLYs (3RScan ``labels.instances.annotated.v2.ply``, ScanNet
``_vh_clean_2.labels.ply``) through ``read_points_ply`` and the 3DSSG / ScanNet GT readers."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from _fuzz_harness import byte_mutation, check, fuzz_settings
from _ply_seeds import ascii_body_mutation, binary_value_mutation, header_mutation, point_seeds, split_header
from relags.datasets.base import SceneInputs, SceneRef
from relags.datasets.scannet import ScanNetGT, load_scannet_gt
from relags.errors import DatasetError, PlyError
from relags.io import PointCloud, read_points_ply

SEEDS = point_seeds()
FMT = "points_ply"


@pytest.fixture(scope="module")
def ply(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz_points") / "scene0000_00_vh_clean_2.labels.ply"


def validate(pc: PointCloud) -> None:
    assert isinstance(pc, PointCloud)
    assert pc.xyz.dtype == np.float64 and pc.xyz.shape == (len(pc), 3) and np.isfinite(pc.xyz).all()
    assert pc.colors is None or (pc.colors.dtype == np.uint8 and pc.colors.shape == (len(pc), 3))
    for k, v in pc.props.items():
        assert np.shape(v) == (len(pc),), k


def run(ply, data: bytes):
    ply.write_bytes(data)
    out = check(FMT, lambda: read_points_ply(ply), [ply])
    if not isinstance(out, Exception):
        validate(out)
    return out


def test_every_seed_loads(ply):
    for name, data in SEEDS.items():
        assert isinstance(run(ply, data), PointCloud), name


@fuzz_settings()
@given(st.sampled_from(sorted(SEEDS)), st.data())
def test_header_mutations(ply, name, data):
    run(ply, data.draw(header_mutation(SEEDS[name])))


@fuzz_settings()
@given(st.sampled_from(sorted(SEEDS)), st.data())
def test_byte_mutations(ply, name, data):
    seed = SEEDS[name]
    head = len(seed) - len(split_header(seed)[1])
    region = data.draw(st.sampled_from([(0, head), (0, len(seed)), (head, len(seed))]))
    run(ply, data.draw(byte_mutation(seed, *region)))


@fuzz_settings()
@given(st.sampled_from([n for n in sorted(SEEDS) if "ascii" not in n]), st.data())
def test_binary_values(ply, name, data):
    mutated, _ = data.draw(binary_value_mutation(SEEDS[name]))
    out = run(ply, mutated)
    if isinstance(out, PlyError):
        assert "NaN/inf" in str(out), str(out)


@fuzz_settings()
@given(st.sampled_from([n for n in sorted(SEEDS) if "ascii" in n]), st.data())
def test_ascii_body_mutations(ply, name, data):
    run(ply, data.draw(ascii_body_mutation(SEEDS[name])))


@fuzz_settings(max_examples=max(10, fuzz_settings().max_examples // 3))
@given(st.sampled_from([n for n in sorted(SEEDS) if "scannet" in n]), st.data())
def test_scannet_gt_reader(ply, name, data):
    """The ScanNet GT reader: a DatasetError naming the mesh, or labels matching the points."""
    ply.write_bytes(data.draw(header_mutation(SEEDS[name]) | byte_mutation(SEEDS[name])))
    inputs = SceneInputs(SceneRef("scannet", "scene0000_00", ply.parent), ply, ply, ply, ply, {"labels_ply": ply})
    out = check(FMT + "/scannet_gt", lambda: load_scannet_gt(inputs), [ply])
    if isinstance(out, Exception):
        assert isinstance(out, DatasetError)
    else:
        assert isinstance(out, ScanNetGT) and out.labels.dtype == np.int64 and out.labels.shape == (len(out.points),)
