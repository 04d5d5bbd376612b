"""Top-level clusters no view labels (an object's hidden back) join the labelled cluster that holds
most of their KNN edges (else of their nearest Gaussians) (``hierarchy.blind_share``), clusters
with a labelled share under ``hierarchy.blind_min_share`` counting as blind: hand-built graphs, random graphs against the
loop reference, and a plate in front of a wall whose back no view shows."""

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.hierarchy_blind import join_blind_loop, join_blind_split_loop, weakly_labelled_loop  # noqa: E402

from relags.config import HierarchyConfig  # noqa: E402
from relags.hierarchy import build_hierarchy  # noqa: E402
from relags.hierarchy.blind import join_blind, join_blind_split, join_blind_top, labelled_anywhere, split_blind, weakly_labelled  # noqa: E402
from relags.errors import ConfigError  # noqa: E402
from relags.hierarchy.knn import KnnGraph, knn_graph_6d, knn_points  # noqa: E402
from relags.references.scenes import SH_C0, boxes_scene, langsplat_view, look_at, masks_from_ids, unit  # noqa: E402
from relags.render import rasterize  # noqa: E402
from relags.scene import Camera  # noqa: E402


def test_a_hidden_back_joins_its_object_and_a_fragment_behind_it_follows():
    # on a line: 0 wall (x 0-3), 1 clock front (x 10-11), 2 clock back, no label (x 12-13),
    # 3 a rim behind the back (x 14); the KNN graph has 2 neighbours each
    x = np.array([0, 1, 2, 3, 10, 11, 12, 13, 14], float)[:, None]
    top = np.array([0, 0, 0, 0, 1, 1, 2, 2, 3])
    seen = np.array([1, 1, 1, 1, 1, 1, 0, 0, 0], bool)
    out, n = join_blind(top, knn_points(x, 2), x, seen, 0.7)
    np.testing.assert_array_equal(out, [0, 0, 0, 0, 1, 1, 1, 1, 1])
    assert n == 2


def test_a_blind_clump_between_two_surfaces_stays_apart_and_share_zero_is_off():
    # cluster 2 (two floaters) lies between the wall (0) at x = 0 and the floor (1) at x = 10
    x = np.array([[0, 0], [0, 1], [10, 0], [10, 1], [4, 0], [6, 1]], float)
    top = np.array([0, 0, 1, 1, 2, 2])
    seen = np.array([1, 1, 1, 1, 0, 0], bool)
    out, n = join_blind(top, knn_points(x, 2), x, seen, 0.7)
    np.testing.assert_array_equal(out, top)
    assert n == 0
    out, n = join_blind(top, knn_points(x, 2), x, seen, 0.5)
    np.testing.assert_array_equal(out, [0, 0, 1, 1, 0, 0])  # 2 votes each: the tie goes to the lowest id
    out, n = join_blind(top, knn_points(x, 2), x, seen, 0.0)
    assert n == 0 and np.array_equal(out, top)


@pytest.mark.parametrize("seed", range(25))
def test_join_blind_matches_the_loop_reference(seed):
    rng = np.random.default_rng(seed)
    n, k, m = int(rng.integers(5, 80)), int(rng.integers(1, 6)), int(rng.integers(1, 12))
    top = np.concatenate([np.arange(m), rng.integers(0, m, n - m)]) if n >= m else np.arange(n)
    m = int(top.max()) + 1
    pts = rng.normal(size=(n, 4))
    index = np.where(rng.random((n, k)) < 0.3, rng.integers(0, n, (n, k)), -1).astype(np.int32)
    graph = KnnGraph(index, np.zeros(index.shape, np.float32))
    seen_c = rng.random(m) < 0.6
    labelled = seen_c[top] & (rng.random(n) < 0.7)
    share = float(rng.choice([0.0, 0.3, 0.5, 0.7, 1.0]))
    got, gn = join_blind(top, graph, pts, labelled, share, wait_thin=bool(seed % 2))
    ref, rn = join_blind_loop(top, index, pts, labelled, share, wait_thin=bool(seed % 2))
    np.testing.assert_array_equal(got, ref)
    assert gn == rn


def test_a_blind_cluster_joins_region_by_region():
    # on a line: 0 wall (x 0-3), 1 clock face (x 10-11); blind cluster 2 holds the clock's hands
    # (x 12-13, its level-below region 5) and three floaters near the wall (x 4.5-4.9, region 6)
    # that the small-region merge glued to them. 3 neighbours each: whole, the cluster has 4 votes
    # for the clock and 3 for the wall and stays apart; region by region the hands (4 edges for 2
    # Gaussians) join the clock and the floaters the wall.
    x = np.array([0, 1, 2, 3, 10, 11, 12, 13, 4.5, 4.7, 4.9], float)[:, None]
    top = np.array([0, 0, 0, 0, 1, 1, 2, 2, 2, 2, 2])
    below = np.array([0, 0, 1, 1, 2, 2, 5, 5, 6, 6, 6])
    seen = np.array([1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0], bool)
    graph = knn_points(x, 3)
    whole, n = join_blind(top, graph, x, seen, 0.6)
    np.testing.assert_array_equal(whole, top)
    assert n == 0
    np.testing.assert_array_equal(split_blind(top, below, seen), [0, 0, 0, 0, 1, 1, 2, 2, 3, 3, 3])
    out, n = join_blind_split(top, below, graph, x, seen, 0.6)
    np.testing.assert_array_equal(out, [0, 0, 0, 0, 1, 1, 1, 1, 0, 0, 0])
    assert n == 2
    # translucent floaters vote as the rest of the cluster, here the same: all their votes go to the wall
    solid = np.array([1, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0], bool)
    np.testing.assert_array_equal(split_blind(top, below, seen, solid), [0, 0, 0, 0, 1, 1, 3, 3, 2, 2, 2])
    out, n = join_blind_split(top, below, graph, x, seen, 0.6, solid)
    np.testing.assert_array_equal(out, [0, 0, 0, 0, 1, 1, 1, 1, 0, 0, 0])


def test_a_region_with_few_edges_of_its_own_follows_the_rest_of_its_cluster():
    # 0-3 wall, 4-5 a clock's face (labelled); blind cluster 2: the clock's rim (6-7, region 5),
    # all of whose edges lead to the face, and its hands (8-9, region 6), dark, whose only edge
    # out of the cluster leads to the wall. Deciding on their own, that one edge sends the hands to
    # the wall; with fewer edges than Gaussians they go where the rim goes.
    top = np.array([0, 0, 0, 0, 1, 1, 2, 2, 2, 2])
    below = np.array([0, 0, 1, 1, 2, 2, 5, 5, 6, 6])
    seen = np.array([1, 1, 1, 1, 1, 1, 0, 0, 0, 0], bool)
    index = np.array([[1, 2], [0, 2], [1, 3], [2, 1], [5, -1], [4, -1], [4, 5], [5, 4], [0, 9], [8, -1]], np.int32)
    graph = KnnGraph(index, np.zeros(index.shape, np.float32))
    pts = np.arange(10, dtype=float)[:, None]
    units = split_blind(top, below, seen)
    np.testing.assert_array_equal(units, [0, 0, 0, 0, 1, 1, 2, 2, 3, 3])
    hasty, _ = join_blind(units, graph, pts, seen, 0.6)
    np.testing.assert_array_equal(hasty, [0, 0, 0, 0, 1, 1, 1, 1, 0, 0])
    out, n = join_blind_split(top, below, graph, pts, seen, 0.6)
    np.testing.assert_array_equal(out, [0, 0, 0, 0, 1, 1, 1, 1, 1, 1])
    assert n == 2
    np.testing.assert_array_equal(join_blind_split_loop(top, below, index, pts, seen, 0.6)[0], out)
    # translucent (floaters), they do not follow the rim: at the end they decide on their own
    # votes, as a whole cluster does, and their one edge takes them to the wall
    solid = np.array([1, 1, 1, 1, 1, 1, 1, 1, 0, 0], bool)
    out, n = join_blind_split(top, below, graph, pts, seen, 0.6, solid)
    np.testing.assert_array_equal(out, [0, 0, 0, 0, 1, 1, 1, 1, 0, 0])
    np.testing.assert_array_equal(join_blind_split_loop(top, below, index, pts, seen, 0.6, solid)[0], out)


def clock_hands_scene():
    """A white clock face (cluster 0, labelled) in front of a grey wall (cluster 1, labelled), dark
    hands on the face (cluster 2, labelled in no view), and a dark floor 0.25 m below (cluster 3,
    labelled). In the KNN space (colour weight 0.3) the hands' colour gap to the face (0.47) is
    larger than their distance to the floor (0.25 m down, alike in colour), so their 4 nearest are
    among themselves and the graph has no edge out of them."""
    g = np.linspace(-0.1, 0.1, 5)
    face = np.array([[x, 0.04, 1.5 + z] for x in g for z in g])
    wall = np.array([[x, 0.0, 1.5 + z] for x in np.linspace(-0.5, 0.5, 9) for z in np.linspace(-0.5, 0.5, 9)])
    hands = np.array([[0.0, 0.045, 1.5 + z] for z in (0.0, 0.02, 0.04, 0.06)] + [[x, 0.045, 1.5] for x in (0.02, 0.04)])
    floor = np.array([[x, 0.02, 1.25 + z] for x in np.linspace(-0.1, 0.1, 4) for z in (-0.02, 0.0)])
    means = np.concatenate([face, wall, hands, floor])
    rgb = np.concatenate([np.full((len(face), 3), 0.95), np.full((len(wall), 3), 0.8), np.full((len(hands), 3), 0.05), np.full((len(floor), 3), 0.05)])
    top = np.repeat([0, 1, 2, 3], [len(face), len(wall), len(hands), len(floor)])
    labelled = top != 2
    return means, rgb, top, labelled


def test_a_blind_region_with_no_edge_out_joins_the_nearest_by_position_not_by_colour():
    means, rgb, top, labelled = clock_hands_scene()
    cfg = HierarchyConfig()
    graph = knn_graph_6d(means, rgb, 4, cfg.knn_color_weight, np.inf)
    hands = np.flatnonzero(top == 2)
    assert np.all(top[graph.index[hands]] == 2)  # no edge out: the fallback decides
    idx = [np.flatnonzero(labelled)]
    out, n = join_blind_top(top, means, rgb, graph, idx, cfg)
    assert n == 1 and np.all(out[hands] == out[0])  # position: the hands lie on the face
    out, n = join_blind_top(top, means, rgb, graph, idx, replace(cfg, blind_nearest="knn"))
    assert n == 1 and np.all(out[hands] == out[top == 3][0])  # colour: the dark floor 0.25 m away
    with pytest.raises(ConfigError, match="blind_nearest"):
        join_blind_top(top, means, rgb, graph, idx, replace(cfg, blind_nearest="colour"))


def test_a_cluster_with_one_stray_label_counts_as_blind_above_its_share():
    # one of the six hand Gaussians takes a label (a boundary splat under the face's mask): with
    # blind_min_share 0 the hands are labelled and stay apart; above 1/6 they count as blind and
    # join the face, as with no label at all
    means, rgb, top, labelled = clock_hands_scene()
    hands = np.flatnonzero(top == 2)
    labelled[hands[0]] = True
    cfg = HierarchyConfig()
    graph = knn_graph_6d(means, rgb, 4, cfg.knn_color_weight, np.inf)
    idx = [np.flatnonzero(labelled)]
    out, n = join_blind_top(top, means, rgb, graph, idx, replace(cfg, blind_min_share=0.0))
    assert n == 0 and np.array_equal(out, top)
    out, n = join_blind_top(top, means, rgb, graph, idx, replace(cfg, blind_min_share=0.15))
    assert n == 0 and np.array_equal(out, top)  # 1 of 6 = 0.167 labelled: not under 0.15
    out, n = join_blind_top(top, means, rgb, graph, idx, replace(cfg, blind_min_share=0.2))
    assert n == 1 and np.all(out[hands] == out[0]) and np.unique(out).size == 3


@pytest.mark.parametrize("seed", range(20))
def test_weakly_labelled_matches_the_loop_reference(seed):
    rng = np.random.default_rng(500 + seed)
    n, m = int(rng.integers(1, 90)), int(rng.integers(1, 9))
    top = rng.integers(0, m, n)
    labelled = rng.random(n) < rng.choice([0.05, 0.2, 0.5, 0.9])
    share = float(rng.choice([0.0, 0.1, 0.25, 0.3, 0.5, 1.0]))
    got = weakly_labelled(top, labelled, share)
    np.testing.assert_array_equal(got, weakly_labelled_loop(top, labelled, share))
    assert not (got & ~labelled).any()  # it only clears


def test_a_translucent_floater_in_the_hands_region_does_not_take_the_hands_to_the_wall():
    # 0-3 wall (x 0-3), 4-5 a clock face (x 10, 11), both labelled; blind cluster 2 is one level-below
    # region, mostly opaque: the clock's dark hands (6-7, x 10.4 and 10.6), whose edges stay among
    # themselves, and a floater (8, x 8, opacity 0.006) with edges to the wall and a hand (seed 2323)
    top = np.array([0, 0, 0, 0, 1, 1, 2, 2, 2])
    below = np.array([0, 0, 1, 1, 2, 2, 5, 5, 5])
    seen = np.array([1, 1, 1, 1, 1, 1, 0, 0, 0], bool)
    index = np.array([[1, 2], [0, 2], [1, 3], [2, 1], [5, -1], [4, -1], [7, -1], [6, -1], [3, 6]], np.int32)
    graph = KnnGraph(index, np.zeros(index.shape, np.float32))
    pts = np.array([0, 1, 2, 3, 10, 11, 10.4, 10.6, 8])[:, None]
    solid = np.array([1, 1, 1, 1, 1, 1, 1, 1, 0], bool)
    np.testing.assert_array_equal(split_blind(top, below, seen, solid), [0, 0, 0, 0, 1, 1, 3, 3, 2])
    out, n = join_blind_split(top, below, graph, pts, seen, 0.6, solid)
    # the hands, with no edge out, by their nearest Gaussians: the face; the floater, which voted
    # for the wall with the rest, ends with its region (the levels nest)
    np.testing.assert_array_equal(out, [0, 0, 0, 0, 1, 1, 1, 1, 1])
    np.testing.assert_array_equal(join_blind_split_loop(top, below, index, pts, seen, 0.6, solid)[0], out)
    # as one unit with the floater, the hands' only vote was the floater's edge to the wall
    whole, _ = join_blind_split(top, below, graph, pts, seen, 0.6, np.ones(9, bool))
    np.testing.assert_array_equal(whole, [0, 0, 0, 0, 1, 1, 0, 0, 0])


@pytest.mark.parametrize("seed", range(25))
def test_join_blind_split_matches_the_loop_reference(seed):
    rng = np.random.default_rng(100 + seed)
    n, k, m = int(rng.integers(5, 80)), int(rng.integers(1, 6)), int(rng.integers(1, 10))
    below = np.concatenate([np.arange(min(n, 3 * m)), rng.integers(0, 3 * m, max(n - 3 * m, 0))])
    top = below % m  # nested: every level-below cluster lies in one top cluster
    top = np.unique(top, return_inverse=True)[1]
    pts = rng.normal(size=(n, 3))
    index = np.where(rng.random((n, k)) < 0.4, rng.integers(0, n, (n, k)), -1).astype(np.int32)
    graph = KnnGraph(index, np.zeros(index.shape, np.float32))
    seen_c = rng.random(int(top.max()) + 1) < 0.5
    labelled = seen_c[top] & (rng.random(n) < 0.7)
    share = float(rng.choice([0.0, 0.3, 0.5, 0.7, 1.0]))
    solid = None if seed % 3 == 0 else rng.random(n) < 0.6
    got, gn = join_blind_split(top, below, graph, pts, labelled, share, solid)
    ref, rn = join_blind_split_loop(top, below, index, pts, labelled, share, solid)
    np.testing.assert_array_equal(got, ref)
    assert gn == rn
    assert all(np.unique(got[below == b]).size == 1 for b in np.unique(below))  # the level below nests


def test_labelled_anywhere():
    out = labelled_anywhere(6, [np.array([0, 2], np.int32), np.array([], np.int32), np.array([2, 5], np.int32)])
    np.testing.assert_array_equal(out, [1, 0, 1, 0, 0, 1])


@pytest.fixture(scope="module")
def plate_on_wall():
    """A 3 × 2 m wall and a 40 × 10 × 40 cm plate 10 cm in front of it, its back a darker shade of
    its blue, three frontal views: no view shows the back, masks from the rendered ids (one per
    object). The shade makes the back superpoints of their own, as a picture's back is."""
    scene, box, _ = boxes_scene(
        [(0, 0, 0), (0, -0.2, 0)], [(3.0, 0.1, 2.0), (0.4, 0.1, 0.4)], [(0.8, 0.8, 0.8), (0.2, 0.2, 0.9)],
        spacing=0.06, scale=0.03,
    )
    back = (box == 1) & (scene.means[:, 1] > -0.16)
    sh = scene.sh.copy()
    sh[back] = ((np.array([0.4, 0.3, 0.7]) - 0.5) / SH_C0)[None, None, :]
    scene = replace(scene, sh=sh)
    K = np.array([[60, 0, 40], [0, 60, 30], [0, 0, 1.0]])
    cams = [Camera(look_at((dx, -4.0, 0.0), (0, 0, 0)), K, 80, 60, name=f"v{i}") for i, dx in enumerate((-0.3, 0.0, 0.3))]
    views = []
    for cam in cams:
        m, present = masks_from_ids(rasterize(scene, cam, color=False, dominant=True).dominant_id, box)
        f = unit(np.eye(4)[present])
        views.append(langsplat_view([m, m, m, m], [f, f, f, f], cam.name))
    return scene, box, back, cams, views


def test_the_plates_unseen_back_joins_the_plate(plate_on_wall):
    scene, box, back, cams, views = plate_on_wall
    plate = box == 1
    share = {}
    on = HierarchyConfig().blind_share
    for s in (0.0, on):
        h = build_hierarchy(scene, cams, views, HierarchyConfig(blind_share=s))
        top = h.labels[2]
        main = np.bincount(top[plate]).argmax()
        seen = labelled_anywhere(scene.n, h.view_labels.idx[2])
        share[s] = (np.mean(top[plate] == main), np.mean(plate[top == main]), seen[back].any())
    assert not share[0.0][2]  # no view labels the back
    assert share[0.0][0] < 0.8, share  # off: the back stays a cluster of its own
    assert share[on][0] == 1.0 and share[on][1] == 1.0, share
