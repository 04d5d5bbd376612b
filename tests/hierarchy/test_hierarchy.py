"""build_hierarchy end to end on a planted scene: two coloured boxes of splats, masks drawn from
their rendered ids (level s = faces, m and l = boxes)."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _scenes import boxes_scene, planted_views, ring_cameras, unit  # noqa: E402

from relags.config import HierarchyConfig, PruneConfig  # noqa: E402
from relags.errors import FeatureError, InputError  # noqa: E402
from relags.hierarchy import Hierarchy, build_hierarchy  # noqa: E402
from relags.prune import prune_gaussians  # noqa: E402
from relags.scene import ViewLanguage  # noqa: E402


@pytest.fixture(scope="module")
def planted():
    scene, box, face = boxes_scene(
        [(-1.2, 0, 0), (1.2, 0, 0)], [(1, 1, 1), (1, 0.8, 1.2)], [(0.9, 0.1, 0.1), (0.1, 0.8, 0.2)]
    )
    cams = ring_cameras(8)
    rng = np.random.default_rng(1)
    cf, pf = unit(rng.normal(size=(2, 8))), unit(rng.normal(size=(12, 8)))
    views = planted_views(scene, cams, box, face, cf, pf)
    h = build_hierarchy(scene, cams, views, HierarchyConfig())
    return scene, box, face, cams, views, h, cf


def test_two_boxes_give_two_top_level_clusters_matching_the_boxes(planted):
    scene, box, _, _, _, h, _ = planted
    assert h.labels.shape == (3, scene.n) and h.labels.dtype == np.int32
    top = h.labels[2]
    assert h.sizes[2].size == 2
    for c in range(2):
        assert np.unique(box[top == c]).size == 1, "a top-level cluster mixes the two boxes"
    assert set(np.unique(box[top == 0])) != set(np.unique(box[top == 1]))


def test_every_kept_gaussian_is_labelled_and_levels_nest(planted):
    _, _, _, _, _, h, _ = planted
    assert (h.labels >= 0).all()
    for li in range(2):
        np.testing.assert_array_equal(h.parents[li][h.labels[li]], h.labels[li + 1])
        assert h.sizes[li].size >= h.sizes[li + 1].size
    assert (h.superpoints >= 0).all()
    # Superpoints nest in level 1.
    sp_to_l1 = np.zeros(h.superpoints.max() + 1, np.int64) - 1
    sp_to_l1[h.superpoints] = h.labels[0]
    np.testing.assert_array_equal(sp_to_l1[h.superpoints], h.labels[0])


def test_level_one_respects_the_face_masks(planted):
    _, box, face, _, _, h, _ = planted
    # Level-s masks are faces: no level-1 cluster spans both boxes, and most are face-pure.
    l1 = h.labels[0]
    for c in range(h.sizes[0].size):
        assert np.unique(box[l1 == c]).size == 1
    assert h.sizes[0].size >= 6


def test_hierarchy_is_deterministic(planted):
    scene, _, _, cams, views, h, _ = planted
    h2 = build_hierarchy(scene, cams, views, HierarchyConfig())
    np.testing.assert_array_equal(h.labels, h2.labels)
    np.testing.assert_array_equal(h.superpoints, h2.superpoints)


def test_pruned_gaussians_get_minus_one_and_the_rest_keeps_its_clusters(planted):
    scene, box, _, cams, views, _, _ = planted
    keep = np.flatnonzero(np.arange(scene.n) % 5 != 0)
    h = build_hierarchy(scene, cams, views, HierarchyConfig(), keep=keep)
    assert h.labels.shape == (3, scene.n)
    assert (h.labels[:, ::5] == -1).all()
    assert (h.labels[:, keep] >= 0).all()
    np.testing.assert_array_equal(h.keep, keep)
    assert h.sizes[2].size == 2
    top = h.labels[2]
    for c in range(2):
        assert np.unique(box[(top == c)]).size == 1


def test_zero_scaled_background_uses_a_separate_trace_and_still_separates_the_boxes(planted):
    scene, box, _, cams, views, _, _ = planted
    h = build_hierarchy(scene, cams, views, HierarchyConfig(zero_scale=0.2))
    assert h.sizes[2].size == 2


def test_hierarchy_rejects_levels_that_do_not_nest():
    labels = np.array([[0, 0, 1, 1], [0, 1, 1, 1]], np.int32)
    with pytest.raises(ValueError, match="nest"):
        Hierarchy(labels, [np.array([0, 1])], [np.array([2, 2]), np.array([1, 3])])
    with pytest.raises(ValueError, match="−1"):
        Hierarchy(np.array([[0, -1], [0, 0]], np.int32), [np.array([0])], [np.array([1]), np.array([2])])
    with pytest.raises(ValueError, match="contiguous"):
        Hierarchy(np.array([[0, 2]], np.int32), [], [np.array([1, 0, 1])])


def test_views_that_do_not_match_their_cameras_raise_one_line_errors(planted):
    scene, _, _, cams, views, _, _ = planted
    bad = [ViewLanguage(v.seg[:, :-1], v.features, v.name) for v in views]
    with pytest.raises(FeatureError, match="language maps are 47x64"):
        build_hierarchy(scene, cams, bad, HierarchyConfig())
    with pytest.raises(FeatureError, match="views for"):
        build_hierarchy(scene, cams, views[:3], HierarchyConfig())


@pytest.fixture(scope="module")
def touching():
    scene, box, face = boxes_scene(
        [(-0.53, 0, 0), (0.53, 0, 0)], [(1, 1, 1), (1, 1, 1)], [(0.6, 0.5, 0.4), (0.5, 0.5, 0.5)]
    )
    cams = ring_cameras(8)
    rng = np.random.default_rng(2)
    cf, pf = unit(rng.normal(size=(2, 8))), unit(rng.normal(size=(12, 8)))
    # A gap of one splat spacing: the boxes touch in the 8-NN graph. Their inner faces are hardly
    # seen; Maximum Weight Pruning removes the hidden splats, as in the pipeline.
    keep = prune_gaussians(scene, cams, PruneConfig()).kept
    assert keep.size < 0.9 * scene.n
    return scene, box, face, cams, cf, pf, keep


@pytest.mark.parametrize("trace,mask_split,floor", [("sum", 0, 0.97), ("dominant", 0, 0.8), ("dominant", 5, 0.97)])
def test_touching_boxes_are_kept_apart_by_their_masks(touching, trace, mask_split, floor):
    # The price of the dominant trace (docs/hierarchy.md): the boxes' contact faces are seen by no
    # view, so nothing labels them and the reweighting has no votes there; with colours this close
    # the superpoints straddle the contact and 17 % of one box goes with the other (sum: < 3 %).
    # Splitting superpoints where the masks separate them (hierarchy.mask_split) wins it back.
    scene, box, face, cams, cf, pf, keep = touching
    cfg = HierarchyConfig(trace=trace, mask_split=mask_split)
    h = build_hierarchy(scene, cams, planted_views(scene, cams, box, face, cf, pf), cfg, keep=keep)
    top = h.labels[2]
    big = np.flatnonzero(h.sizes[2] >= 100)
    assert big.size == 2
    purity = [np.bincount(box[top == c], minlength=2).max() / (top == c).sum() for c in big]
    assert min(purity) > floor


def test_touching_boxes_under_one_large_mask_merge_at_the_top_level_only(touching):
    scene, box, face, cams, cf, pf, keep = touching
    views = planted_views(scene, cams, box, face, cf, pf, top_group=[0, 0])
    h = build_hierarchy(scene, cams, views, HierarchyConfig(), keep=keep)
    big2 = np.flatnonzero(h.sizes[1] >= 100)
    major = [np.bincount(box[h.labels[1] == c], minlength=2) for c in big2]
    # level 2 (one mask per box) keeps the boxes apart; the contact face no view sees may stay a
    # cluster of its own there (the mask split keeps it off the other box) until the top level
    assert {int(m.argmax()) for m in major} == {0, 1}, "level 2 (one mask per box) keeps the boxes apart"
    assert min(m.max() / m.sum() for m in major) > 0.95
    big3 = np.flatnonzero(h.sizes[2] >= 100)
    assert big3.size == 1 and h.sizes[2][big3[0]] > 0.95 * keep.size, "level 3 (one mask) joins them"


def test_an_empty_or_unsorted_keep_is_an_input_error(planted):
    scene, _, _, cams, views, _, _ = planted
    with pytest.raises(InputError, match="kept 0"):
        build_hierarchy(scene, cams, views, keep=np.zeros(0, np.int64))
    with pytest.raises(InputError, match="sorted unique"):
        build_hierarchy(scene, cams, views, keep=np.array([3, 1]))


def test_labels_do_not_depend_on_the_processes_thread_count():
    # cut pursuit's splits depend on OpenMP's thread count, which numba (and a one-thread Dask
    # worker) changes; build_hierarchy pins it to cfg.cp_threads, so both runs must agree.
    import subprocess
    import sys
    from pathlib import Path

    here = Path(__file__).resolve().parent
    code = (
        f"import sys; sys.path[:0] = [{str(here)!r}, {str(here.parent)!r}]\n"
        "import numpy as np\n"
        "from _scenes import boxes_scene, planted_views, ring_cameras, unit\n"
        "from relags.hierarchy import build_hierarchy\n"
        "from relags.config import HierarchyConfig\n"
        "s, box, face = boxes_scene([(-1.2, 0, 0), (1.2, 0, 0)], [(1, 1, 1), (1, 0.8, 1.2)],"
        " [(0.9, 0.1, 0.1), (0.1, 0.8, 0.2)])\n"
        "cams = ring_cameras(8); rng = np.random.default_rng(1)\n"
        "cf, pf = unit(rng.normal(size=(2, 8))), unit(rng.normal(size=(12, 8)))\n"
        "h = build_hierarchy(s, cams, planted_views(s, cams, box, face, cf, pf), HierarchyConfig())\n"
        "sys.stdout.write(h.labels.tobytes().hex())\n"
    )
    import os

    outs = []
    for threads in ("1", "2"):
        env = dict(os.environ, NUMBA_NUM_THREADS=threads)
        outs.append(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout)
    assert outs[0] and outs[0] == outs[1]
