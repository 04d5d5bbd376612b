"""LangSplat language features: lazy reading, global indexing, writing."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _io_helpers import planted_view  # noqa: E402


from relags.io import read_language_features, write_language_features
from relags.io.language import list_feature_names


def test_views_round_trip_and_load_lazily(tmp_path):
    views = [planted_view(f"v{i}", seed=i) for i in range(3)]
    for v in views:
        write_language_features(tmp_path, v)
    assert np.load(tmp_path / "v0_s.npy").dtype == np.float32  # LangSplat's dtype
    lf = read_language_features(tmp_path, ["v2", "v0"], sizes=[(6, 8), (6, 8)])
    assert len(lf) == 2 and list_feature_names(tmp_path) == ["v0", "v1", "v2"]
    got = lf[0]
    assert got.name == "v2" and got.seg.dtype == np.int32
    np.testing.assert_array_equal(got.seg, views[2].seg)
    np.testing.assert_array_equal(got.features, views[2].features)
    assert [v.name for v in lf] == ["v2", "v0"] and lf[-1].name == "v0"
    with pytest.raises(IndexError):
        lf[2]
    assert lf.shapes(1) == ((4, 6, 8), (7, 5))


def test_level_rows_follow_the_global_offsets(tmp_path):
    write_language_features(tmp_path, planted_view("a"))
    v = read_language_features(tmp_path)[0]
    local_s, rows_s = v.level("s")
    assert rows_s.shape == (3, 5) and set(np.unique(local_s)) == {-1, 0, 1, 2}
    np.testing.assert_array_equal(rows_s, v.features[1:4])
    local_m, rows_m = v.level(2)
    np.testing.assert_array_equal(rows_m, v.features[4:6])
    assert local_m[0, 0] == 0 and local_m[0, -1] == 1


def test_names_default_to_every_view_in_the_folder_sorted(tmp_path):
    for n in ("b", "a", "c"):
        write_language_features(tmp_path, planted_view(n))
    assert [v.name for v in read_language_features(tmp_path)] == ["a", "b", "c"]


def test_camera_names_with_dots_find_langsplats_first_dot_stems(tmp_path):
    """3RScan's frame-000000.color.jpg: the camera is 'frame-000000.color', LangSplat wrote 'frame-000000_s.npy'."""
    write_language_features(tmp_path, planted_view("frame-000000", seed=1))
    write_language_features(tmp_path, planted_view("a.b", seed=2))  # only the full name's files: taken as named
    lf = read_language_features(tmp_path, ["frame-000000.color", "a.b"])
    assert [v.name for v in lf] == ["frame-000000.color", "a.b"]  # views keep the camera names
    np.testing.assert_array_equal(lf[0].seg, planted_view("frame-000000", seed=1).seg)
