import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _viz_scene import (  # noqa: E402
    FakeEncoder,
    FakePredicateEncoder,
    edges_frame,
    features,
    query_config,
    tiny_camera,
    tiny_labels,
    tiny_scene,
)
from reference.viz import mask_loop  # noqa: E402

from relags.query import Match, QueryResult, tree_search, triplet_search  # noqa: E402
from relags.render import rasterize  # noqa: E402
from relags.viz.levels import render_view  # noqa: E402
from relags.viz.overlay import OBJECT_RGB, SUBJECT_RGB, gaussian_mask, overlay_figure, query_overlay  # noqa: E402


class _H:
    labels = tiny_labels()
    parents = [tiny_labels()[1][np.unique(tiny_labels()[0], return_index=True)[1]],
               tiny_labels()[2][np.unique(tiny_labels()[1], return_index=True)[1]]]  # fmt: skip
    sizes = [np.bincount(lab).astype(np.int64) for lab in tiny_labels()]


@pytest.fixture(scope="module")
def view():
    return render_view(tiny_scene(), tiny_camera())


@pytest.fixture(scope="module")
def dominant():
    return rasterize(tiny_scene(), tiny_camera(), dominant=True).dominant_id


def test_overlay_marks_exactly_the_pixels_whose_dominant_gaussian_is_in_the_result(view, dominant):
    res = tree_search(FakeEncoder().encode(["box"])[0], features(), _H, query_config())
    assert [(m.level, m.cluster) for m in res.matches] == [(3, 0)]
    assert res.gaussians.tolist() == np.flatnonzero(tiny_labels()[2] == 0).tolist()
    ov = query_overlay(view, res, names={(3, 0): "box"})
    want = mask_loop(dominant, res.gaussians)
    assert want.sum() > 100
    np.testing.assert_array_equal(ov.mask, want)
    changed = (ov.image != view.rgb).any(axis=-1)
    np.testing.assert_array_equal(changed, want)  # the scene is grey-ish: every tinted pixel changes
    assert not ov.object_mask.any()
    assert ov.lines == ("L3 #0 box 1.000",)


def test_part_level_query_marks_every_matched_part(view, dominant):
    res = tree_search(FakeEncoder().encode(["top"])[0], features(), _H, query_config())
    assert sorted((m.level, m.cluster) for m in res.matches) == [(2, 0), (2, 2), (2, 4)]
    ov = query_overlay(view, res)
    np.testing.assert_array_equal(ov.mask, mask_loop(dominant, np.flatnonzero(np.isin(tiny_labels()[1], [0, 2, 4]))))


def test_triplet_overlay_marks_subject_and_object_in_two_colours(view, dominant):
    enc, penc = FakeEncoder(), FakePredicateEncoder()
    s, o = enc.encode(["box", "ball"])
    res = triplet_search(s, penc.encode(["left"])[0], o, features(), _H, edges_frame(), query_config())
    assert res.mode == "triplet" and res.matches[0].cluster == 0 and res.objects[0].cluster == 1
    ov = query_overlay(view, res, tiny_labels())
    labels = tiny_labels()[2]
    np.testing.assert_array_equal(ov.mask, mask_loop(dominant, np.flatnonzero(labels == 0)))
    np.testing.assert_array_equal(ov.object_mask, mask_loop(dominant, np.flatnonzero(labels == 1)))
    a = 0.6
    want_s = np.round((1 - a) * view.rgb[ov.mask].astype(float) + a * np.array(SUBJECT_RGB))
    want_o = np.round((1 - a) * view.rgb[ov.object_mask].astype(float) + a * np.array(OBJECT_RGB))
    np.testing.assert_array_equal(ov.image[ov.mask], want_s)
    np.testing.assert_array_equal(ov.image[ov.object_mask], want_o)
    rest = ~(ov.mask | ov.object_mask)
    np.testing.assert_array_equal(ov.image[rest], view.rgb[rest])
    assert "-> L3 #1" in ov.lines[0] and "rel 1.000" in ov.lines[0]


def test_a_triplet_overlay_without_labels_is_refused(view):
    res = QueryResult(np.arange(3), (Match(3, 0, 0.9),), (Match(3, 1, 0.8),), (0.7,), "triplet")
    with pytest.raises(ValueError, match="labels"):
        query_overlay(view, res)


def test_gaussian_mask_matches_the_pixel_loop_on_random_ids():
    rng = np.random.default_rng(3)
    dom = rng.integers(-1, 50, (17, 23)).astype(np.int32)
    sel = rng.choice(50, 11, replace=False)
    np.testing.assert_array_equal(gaussian_mask(dom, sel), mask_loop(dom, sel))
    assert not gaussian_mask(dom, np.zeros(0, np.int64)).any()


def test_overlay_figure_lists_each_match_as_a_text_artist(view):
    res = QueryResult(np.flatnonzero(tiny_labels()[1] == 0), (Match(2, 0, 0.91), Match(2, 2, 0.88)))
    fig = overlay_figure(query_overlay(view, res, names={(2, 0): "top"}), "top")
    texts = {t.get_gid(): t.get_text() for t in fig.texts if (t.get_gid() or "").startswith("match:")}
    assert texts == {"match:0": "L2 #0 top 0.910", "match:1": "L2 #2 0.880"}
    assert fig.get_suptitle() == "top"
    assert fig.axes[0].images[0].get_array().shape == (64, 96, 3)
