"""Fuzz: COLMAP sparse models, text and binary (``cameras``, ``images``, ``points3D``)."""

from __future__ import annotations

import shutil
import struct

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from _camera_seeds import cameras, validate_cameras
from _fuzz_harness import SPECIAL_F64, SPECIAL_U64, byte_mutation, check, fuzz_settings, token_mutation
from relags.errors import CameraError
from relags.io import PointCloud, read_colmap, read_colmap_points, write_colmap_binary, write_colmap_text

FMT = "colmap"
FILES = ("cameras", "images", "points3D")


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz_colmap")
    pts = PointCloud(np.random.default_rng(0).normal(size=(5, 3)), np.arange(15, dtype=np.uint8).reshape(5, 3))
    write_colmap_text(cameras(), d / "seed_txt", pts)
    write_colmap_binary(cameras(), d / "seed_bin", pts)
    seeds = {f"{f}.{e}": (d / f"seed_{e}" / f"{f}.{e}").read_bytes() for f in FILES for e in ("txt", "bin")}
    return _Model(d, seeds)


class _Model(tuple):
    """(folder, seeds) with a short repr (hypothesis prints the fixture on failure)."""

    def __new__(cls, d, seeds):
        return super().__new__(cls, (d, seeds))

    def __repr__(self) -> str:
        return f"<COLMAP seed model in {self[0]}>"


def run(model, name: str, data: bytes):
    """Write the seed model with ``name`` replaced by ``data``; read cameras and points."""
    d, seeds = model
    ext = name.rsplit(".", 1)[1]
    folder = d / "case"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir()
    for f in FILES:
        (folder / f"{f}.{ext}").write_bytes(seeds[f"{f}.{ext}"])
    (folder / name).write_bytes(data)
    files = [folder / f"{f}.{ext}" for f in FILES]
    if name.startswith("points3D"):
        out = check(FMT, lambda: read_colmap_points(folder), files, named=[folder / name])
        if not isinstance(out, Exception):
            assert isinstance(out, PointCloud) and np.isfinite(out.xyz).all() and out.xyz.shape == (len(out), 3)
            assert out.colors.dtype == np.uint8
            assert all(v.shape == (len(out),) for v in out.props.values())
    else:
        out = check(FMT, lambda: read_colmap(folder), files[:2], named=[folder / name])
        if not isinstance(out, Exception):
            validate_cameras(out)
    if isinstance(out, Exception):
        assert isinstance(out, CameraError), repr(out)
    return out


def test_seeds_load(model):
    for name in model[1]:
        assert not isinstance(run(model, name, model[1][name]), Exception), name


def _fields(name: str, data: bytes) -> list[tuple[int, str]]:
    """(offset, struct code) of the seed binary's numeric fields (counts, ids, sizes, values)."""
    out = [(0, "Q")]
    pos = 8
    if name == "cameras.bin":
        while pos < len(data):
            out += [(pos, "i"), (pos + 4, "i"), (pos + 8, "Q"), (pos + 16, "Q")]
            out += [(pos + 24 + 8 * k, "d") for k in range(4)]
            pos += 56
    elif name == "images.bin":
        while pos < len(data):
            out += [(pos, "i")] + [(pos + 4 + 8 * k, "d") for k in range(7)] + [(pos + 60, "i")]
            end = data.index(b"\x00", pos + 64)
            out.append((end + 1, "Q"))
            pos = end + 9
    else:
        while pos < len(data):
            out += [(pos, "Q")] + [(pos + 8 + 8 * k, "d") for k in range(3)] + [(pos + 35, "d"), (pos + 43, "Q")]
            pos += 51
    return out


@fuzz_settings()
@given(st.sampled_from([f"{f}.bin" for f in FILES]), st.data())
def test_binary_field_values(model, name, data):
    """Special values written into the numeric fields of a binary model."""
    seed = bytearray(model[1][name])
    for _ in range(data.draw(st.integers(1, 3))):
        off, code = data.draw(st.sampled_from(_fields(name, bytes(seed))))
        if code == "d":
            v = data.draw(st.sampled_from(SPECIAL_F64))
        elif code == "Q":
            v = data.draw(st.sampled_from(SPECIAL_U64))
        else:
            v = data.draw(st.sampled_from([-1, 0, 1, 2, 3, 4, 5, 12, 99, 2**31 - 1, -(2**31)]))
        seed[off : off + struct.calcsize(code)] = struct.pack("<" + code, v)
    run(model, name, bytes(seed))


@fuzz_settings()
@given(st.sampled_from(sorted(f"{f}.{e}" for f in FILES for e in ("txt", "bin"))), st.data())
def test_byte_mutations(model, name, data):
    run(model, name, data.draw(byte_mutation(model[1][name], max_ops=4)))


@fuzz_settings()
@given(st.sampled_from([f"{f}.txt" for f in FILES]), st.data())
def test_text_token_mutations(model, name, data):
    text = model[1][name].decode()
    run(model, name, data.draw(token_mutation(text)).encode("utf-8", "surrogatepass"))
