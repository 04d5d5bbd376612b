"""Fuzz: LangSplat ``<name>_s.npy`` / ``<name>_f.npy`` pairs (npy headers, dtypes, shapes,
object arrays and pickles, truncation, huge declared shapes, mismatched pairs, bad values)."""

from __future__ import annotations

import io
import pickle

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from _fuzz_harness import byte_mutation, check, fuzz_settings, npy_header_edit
from relags.errors import FeatureError
from relags.io import load_view, read_language_features, write_language_features
from relags.io.language import LanguageFeatures
from relags.scene import ViewLanguage

FMT = "language_npy"
H, W = 6, 8


def _view() -> ViewLanguage:
    seg = np.full((4, H, W), -1, np.int32)
    seg[0] = 0
    seg[1, :, :4], seg[1, :, 4:] = 1, 2
    seg[2, :3], seg[3, 1:-1, 1:-1] = 3, 4
    f = np.random.default_rng(0).normal(size=(5, 4))  # 4-d: 3-d rows are refused as the autoencoder's.astype(np.float32)
    return ViewLanguage(seg, f / np.linalg.norm(f, axis=1, keepdims=True), "v0")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz_lang")
    write_language_features(d, _view())
    seeds = {k: (d / f"v0_{k}.npy").read_bytes() for k in "sf"}
    return _Folder(d, seeds)


class _Folder(tuple):
    def __new__(cls, d, seeds):
        return super().__new__(cls, (d, seeds))

    def __repr__(self) -> str:
        return f"<language_features seed in {self[0]}>"


def run(folder, s: bytes, f: bytes):
    d, _ = folder
    sp, fp = d / "v0_s.npy", d / "v0_f.npy"
    sp.write_bytes(s)
    fp.write_bytes(f)
    out = check(FMT, lambda: load_view(d, "v0", (H, W)), [sp, fp])
    if isinstance(out, Exception):
        assert isinstance(out, FeatureError), repr(out)
    else:
        assert isinstance(out, ViewLanguage) and out.seg.dtype == np.int32 and out.seg.shape == (4, H, W)
        assert out.features.dtype == np.float32 and out.features.ndim == 2 and np.isfinite(out.features).all()
        assert out.seg.min() >= -1 and out.seg.max() < out.features.shape[0]
    lf = LanguageFeatures(d, ["v0"], None)
    shapes = check(FMT + "/shapes", lambda: lf.shapes(0), [sp, fp])
    if not isinstance(shapes, Exception):
        assert all(isinstance(x, int) and x >= 0 for sh in shapes for x in sh)
    return out


def test_seed_loads(folder):
    assert isinstance(run(folder, folder[1]["s"], folder[1]["f"]), ViewLanguage)
    assert len(read_language_features(folder[0])) == 1


SHAPES = ["(4, 6, 8)", "(7, 5)", "(5, 4)", "(4, 0, 8)", "(4, 100000, 100000)", "(-1, 6, 8)", "(4, 6, 8, 1)"]


def _save(a, allow_pickle=False) -> bytes:
    b = io.BytesIO()
    np.save(b, a, allow_pickle=allow_pickle)
    return b.getvalue()


def replacement() -> st.SearchStrategy:
    """Whole files that are valid .npy (or pickle) but of the wrong kind."""
    return st.sampled_from([
        _save(np.array([{"a": 1}, None], dtype=object), allow_pickle=True),
        pickle.dumps(np.zeros((4, H, W))),
        _save(np.zeros((4, H, W), np.float16)), _save(np.zeros((4, H, W), np.int64)), _save(np.zeros((4, H, W), bool)),
        _save(np.zeros((4, H, W), np.complex64)), _save(np.full((4, H, W), "a")), _save(np.zeros((3, H, W), np.float32)),
        _save(np.zeros((4, H + 1, W), np.float32)), _save(np.zeros((4, H, W), np.float32).T),
        _save(np.zeros((5, 4), np.float32)),
        _save(np.zeros((0, 4), np.float32)), _save(np.zeros((5,), np.float32)), _save(np.full((5, 4), np.nan, np.float32)),
        _save(np.full((4, H, W), 0.5, np.float32)), _save(np.full((4, H, W), -2.0, np.float32)),
        _save(np.full((4, H, W), 1e30, np.float32)), _save(np.full((4, H, W), np.inf, np.float32)),
        _save(np.full((4, H, W), 2**40, np.int64)), _save(np.zeros((4, H, W), [("a", "<f4")])),
        _save(np.asfortranarray(np.zeros((4, H, W), np.float32))), _save(np.full((5, 4), 1e300, np.float64)),
        b"", b"\x93NUMPY", b"not npy at all",
    ])  # fmt: skip


@fuzz_settings()
@given(st.sampled_from("sf"), st.data())
def test_header_edits(folder, which, data):
    seeds = dict(folder[1])
    seeds[which] = data.draw(npy_header_edit(seeds[which], SHAPES))
    run(folder, seeds["s"], seeds["f"])


@fuzz_settings()
@given(st.sampled_from("sf"), st.data())
def test_byte_mutations(folder, which, data):
    seeds = dict(folder[1])
    seeds[which] = data.draw(byte_mutation(seeds[which], max_ops=4))
    run(folder, seeds["s"], seeds["f"])


@fuzz_settings()
@given(st.sampled_from(["s", "f", "both", "swap"]), replacement(), replacement())
def test_wrong_arrays_and_mismatched_pairs(folder, which, a, b):
    s, f = folder[1]["s"], folder[1]["f"]
    if which == "swap":
        s, f = f, s
    elif which == "s":
        s = a
    elif which == "f":
        f = a
    else:
        s, f = a, b
    run(folder, s, f)
