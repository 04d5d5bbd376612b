"""Fuzz: INRIA Gaussian PLYs (3DGS/2DGS; binary LE/BE and ASCII; headers and bodies)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from _fuzz_harness import byte_mutation, check, fuzz_settings
from _ply_seeds import ascii_body_mutation, binary_value_mutation, gaussian_seeds, header_mutation, split_header
from relags.errors import PlyError
from relags.io import read_gaussians
from relags.scene import GaussianScene

SEEDS = gaussian_seeds()
FMT = "gaussian_ply"


@pytest.fixture(scope="module")
def ply(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz_ply") / "point_cloud.ply"


def validate(s: GaussianScene) -> None:
    """What a loaded scene must satisfy whatever the bytes were."""
    assert isinstance(s, GaussianScene)
    for name in ("means", "scales", "quats", "opacities", "sh"):
        a = getattr(s, name)
        assert a.dtype == np.float32 and np.isfinite(a).all(), name
    assert s.normals is None or np.isfinite(s.normals).all()
    assert (s.scales >= 0).all() and ((s.opacities >= 0) & (s.opacities <= 1)).all()
    if s.n:
        assert np.allclose(np.linalg.norm(s.quats.astype(np.float64), axis=1), 1.0, atol=1e-5)
    for k, v in s.extra.items():
        assert np.shape(v) == (s.n,), k


def run(ply, data: bytes):
    ply.write_bytes(data)
    out = check(FMT, lambda: read_gaussians(ply), [ply])
    if not isinstance(out, Exception):
        validate(out)
    return out


def test_every_seed_loads(ply):
    for name, data in SEEDS.items():
        out = run(ply, data)
        assert isinstance(out, GaussianScene), (name, out)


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
    """Special values in the body of an intact header: the file loads with the seed's layout, or
    the error is one of the value checks (NaN/inf, zero-norm quaternion, scale overflow)."""
    mutated, _ = data.draw(binary_value_mutation(SEEDS[name]))
    out = run(ply, mutated)
    if isinstance(out, PlyError):
        assert any(w in str(out) for w in ("NaN/inf", "zero-norm", "overflows")), str(out)
    else:
        ref = read_gaussians_seed(name)
        assert (out.n, out.kind, out.sh_degree, sorted(out.extra)) == (ref.n, ref.kind, ref.sh_degree, sorted(ref.extra))


@fuzz_settings()
@given(st.sampled_from([n for n in sorted(SEEDS) if "ascii" in n]), st.data())
def test_ascii_body_mutations(ply, name, data):
    run(ply, data.draw(ascii_body_mutation(SEEDS[name])))


_REF: dict[str, GaussianScene] = {}


def read_gaussians_seed(name: str) -> GaussianScene:
    if name not in _REF:
        import tempfile
        from pathlib import Path

        with tempfile.TemporaryDirectory() as d:
            p = Path(d) / "s.ply"
            p.write_bytes(SEEDS[name])
            _REF[name] = read_gaussians(p)
    return _REF[name]
