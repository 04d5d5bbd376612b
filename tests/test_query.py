from dataclasses import dataclass, replace

import numpy as np
import pandas as pd
import pytest
from reference.query import joint_choice_ref, relation_probability_ref, tree_search_ref

from relags.config import QueryConfig
from relags.query import CANONICAL_NEGATIVES, level_scores, relation_scores, tree_search, triplet_candidates, triplet_search


@dataclass
class H:
    labels: np.ndarray
    parents: list
    sizes: list


def unit(v):
    v = np.asarray(v, np.float32)
    return v / np.linalg.norm(v)


def hierarchy_from_labels(labels):
    """Build parents and sizes from nested (L, N) labels."""
    L = labels.shape[0]
    sizes = [np.bincount(labels[l][labels[l] >= 0], minlength=labels[l].max() + 1) for l in range(L)]
    parents = []
    for l in range(L - 1):
        par = np.full(len(sizes[l]), -1, np.int64)
        par[labels[l]] = labels[l + 1]
        parents.append(par)
    return H(labels, parents, sizes)


def laptop_scene():
    """Two objects of 100 Gaussians: a laptop (keyboard part + screen part) and a mug.

    Levels: 1 (sub-parts), 2 (parts), 3 (objects). The laptop's keyboard part is 60 Gaussians.
    """
    n = 200
    l3 = np.r_[np.zeros(100, int), np.ones(100, int)]  # laptop 0, mug 1
    l2 = np.r_[np.zeros(60, int), np.ones(40, int), np.full(100, 2)]  # keyboard 0, screen 1, mug 2
    l1 = np.r_[np.zeros(30, int), np.ones(30, int), np.full(40, 2), np.full(100, 3)]
    h = hierarchy_from_labels(np.stack([l1, l2, l3]))
    assert len(l1) == n
    return h


AX = {name: unit(np.eye(6)[i]) for i, name in enumerate(["laptop", "keyboard", "screen", "mug", "table", "x"])}


def feats_for(h, per_level):
    return [np.stack([unit(v) for v in per_level[l]]) for l in range(3)]


def test_a_part_query_returns_the_part_when_the_part_scores_higher_than_its_object():
    h = laptop_scene()
    k, lap, mug = AX["keyboard"], AX["laptop"], AX["mug"]
    feats = feats_for(
        h,
        [
            [k + 0.3 * lap, k + 0.3 * lap, lap + 0.3 * AX["screen"], mug],  # level 1: keyboard halves
            [k + 0.2 * lap, lap + 0.2 * AX["screen"], mug],  # level 2: keyboard, screen, mug
            [lap + 0.1 * k, mug],  # level 3: laptop, mug
        ],
    )
    r = tree_search(k, feats, h)
    assert r.mode == "tree"
    # the level-2 keyboard (0.98) beats the laptop (0.10); its level-1 halves (0.958) do not beat it
    assert [(m.level, m.cluster) for m in r.matches] == [(2, 0)]
    np.testing.assert_array_equal(r.gaussians, np.arange(60))
    r2 = tree_search(lap, feats, h)
    assert [(m.level, m.cluster) for m in r2.matches] == [(3, 0)]
    np.testing.assert_array_equal(r2.gaussians, np.arange(100))


def test_a_part_within_the_descend_margin_of_its_object_does_not_replace_it():
    # a trash can (300 Gaussians) whose 40-Gaussian rim scores 0.005 above the can: the can is returned
    l3 = np.r_[np.zeros(300, int), np.ones(300, int)]
    l2 = np.r_[np.zeros(40, int), np.ones(260, int), np.full(300, 2)]
    h = hierarchy_from_labels(np.stack([l2, l2, l3]))
    can, other = AX["mug"], AX["table"]
    c3 = float(unit(can + 0.30 * AX["x"]) @ can)
    rim = unit(can + 0.28 * AX["x"])  # cos with the query just above the can's
    assert 0 < float(rim @ can) - c3 < 0.01
    f3 = np.stack([unit(can + 0.30 * AX["x"]), unit(other)])
    f2 = np.stack([rim, unit(can + AX["x"]), unit(other)])
    # the body is 0.25 below the can: with the mixture rule on, that reads as a second object (next test)
    cfg = replace(QueryConfig(), size_reference=0, min_root_size=0, split_drop=0.0)
    assert [(m.level, m.cluster) for m in tree_search(can, [f2, f2, f3], h, cfg).matches] == [(3, 0)]
    # the paper's rule (any higher score) descends to the rim
    assert [(m.level, m.cluster) for m in tree_search(can, [f2, f2, f3], h, replace(cfg, descend_margin=0.0)).matches] == [(2, 0)]


def ceiling_wall_scene():
    """Top-level cluster 0: a ceiling (500 Gaussians) and a wall strip (2,000) that region growing
    joined; cluster 1: the floor. The mixture's feature is the ceiling's (ROFA rejected the wall's
    views); at level 2 the ceiling and the strip are apart and the strip has the wall's feature."""
    l3 = np.r_[np.zeros(2500, int), np.ones(1000, int)]
    l2 = np.r_[np.zeros(500, int), np.ones(2000, int), np.full(1000, 2)]
    h = hierarchy_from_labels(np.stack([l2, l2, l3]))
    ceil, wall, floor = AX["mug"], AX["table"], AX["x"]
    f3 = np.stack([unit(ceil + 0.05 * wall), unit(floor)])
    f2 = np.stack([unit(ceil + 0.08 * wall), unit(wall + 0.3 * ceil), unit(floor)])
    return h, f2, f3, ceil


def test_a_cluster_whose_children_disagree_is_replaced_by_the_children_that_match():
    h, f2, f3, ceil = ceiling_wall_scene()
    cfg = replace(QueryConfig(), size_reference=0, min_root_size=0)
    # the ceiling child scores within descend_margin of the mixture, the wall strip 0.7 below
    assert [(m.level, m.cluster) for m in tree_search(ceil, [f2, f2, f3], h, cfg).matches] == [(2, 0)]
    np.testing.assert_array_equal(tree_search(ceil, [f2, f2, f3], h, cfg).gaussians, np.arange(500))
    # the paper's rule (split_drop 0) stops at the mixture: 2,000 wall Gaussians returned for "ceiling"
    assert [(m.level, m.cluster) for m in tree_search(ceil, [f2, f2, f3], h, replace(cfg, split_drop=0.0)).matches] == [(3, 0)]
    # a strip under split_share of the cluster does not make it a mixture
    assert [(m.level, m.cluster) for m in tree_search(ceil, [f2, f2, f3], h, replace(cfg, split_share=0.9)).matches] == [(3, 0)]


def test_a_featureless_child_does_not_make_its_cluster_a_mixture():
    # a book (59 Gaussians): a labelled child of 47 and a child of 12 no view labelled (zero feature)
    h, f2, f3, ceil = ceiling_wall_scene()
    f2 = f2.copy()
    f2[1] = 0.0
    cfg = replace(QueryConfig(), size_reference=0, min_root_size=0)
    assert [(m.level, m.cluster) for m in tree_search(ceil, [f2, f2, f3], h, cfg).matches] == [(3, 0)]


def test_the_search_descends_more_than_one_level():
    h = laptop_scene()
    k, lap, mug = AX["keyboard"], AX["laptop"], AX["mug"]
    feats = feats_for(h, [[k, k + 0.9 * lap, lap, mug], [k + 0.3 * lap, lap, mug], [lap + 0.3 * k, mug]])
    r = tree_search(k, feats, h)
    assert [(m.level, m.cluster) for m in r.matches] == [(1, 0)]
    np.testing.assert_array_equal(r.gaussians, np.arange(30))


def test_two_equally_good_objects_are_both_returned_and_the_largest_drop_cuts_the_rest():
    # four objects of 100 Gaussians each, single cluster per level
    n = 400
    l3 = np.repeat(np.arange(4), 100)
    h = hierarchy_from_labels(np.stack([l3, l3, l3]))
    mug, x = AX["mug"], AX["x"]
    f3 = [mug + 0.1 * x, mug + 0.1 * x, mug + 1.7 * x, mug + 2 * x]  # cos ≈ .995, .995, .507, .447
    feats = [np.stack([unit(v) for v in f3])] * 3
    r = tree_search(mug, feats, h)
    assert sorted(m.cluster for m in r.matches) == [0, 1] and all(m.level == 3 for m in r.matches)
    assert r.gaussians.shape == (200,) and r.gaussians.max() == 199
    assert n == 400


def test_near_equal_pieces_that_fill_keep_roots_are_all_kept_when_the_next_root_is_far_below():
    # a ceiling in five pure pieces scoring 0.950-0.942 (seed 6868), then a wall at 0.59: over the
    # five candidates alone (keep_roots 5) the largest drop is 0.948 -> 0.944 and keeps two; with
    # the drop to the best root left out (the wall) all five
    l3 = np.repeat(np.arange(6), 100)
    h = hierarchy_from_labels(np.stack([l3, l3, l3]))
    mug, x = AX["mug"], AX["x"]
    f3 = [mug * s + x * np.sqrt(1 - s * s) for s in (0.950, 0.948, 0.944, 0.943, 0.942, 0.59)]
    feats = [np.stack([unit(v) for v in f3])] * 3
    cfg = replace(QueryConfig(), size_reference=0, min_root_size=0, keep_roots=5)
    assert sorted(m.cluster for m in tree_search(mug, feats, h, cfg).matches) == [0, 1, 2, 3, 4]
    off = replace(cfg, drop_next_root=False)
    assert sorted(m.cluster for m in tree_search(mug, feats, h, off).matches) == [0, 1]
    # a next root close below the candidates changes nothing: the cut stays among them
    f3[5] = mug * 0.941 + x * np.sqrt(1 - 0.941**2)
    feats = [np.stack([unit(v) for v in f3])] * 3
    assert sorted(m.cluster for m in tree_search(mug, feats, h, cfg).matches) == [0, 1]


def test_matches_far_below_the_best_are_cut_even_before_the_largest_drop():
    # a table 0.995, a coffee table 0.79, a desk 0.69, then a wall far below: the paper's largest
    # drop (0.69 -> 0.1) keeps three; the match gap keeps the table alone
    l3 = np.repeat(np.arange(4), 100)
    h = hierarchy_from_labels(np.stack([l3, l3, l3]))
    mug, x = AX["mug"], AX["x"]
    f3 = [mug + 0.1 * x, mug + 0.78 * x, mug + 1.05 * x, x - 0.1 * mug]
    feats = [np.stack([unit(v) for v in f3])] * 3
    scores = [float(unit(v) @ unit(mug)) for v in f3]
    assert scores[0] > 0.99 and 0.75 < scores[1] < 0.83 and 0.65 < scores[2] < 0.72 and scores[3] < 0.0
    paper = tree_search(mug, feats, h, replace(QueryConfig(), match_gap=0.0))
    assert [m.cluster for m in paper.matches] == [0, 1, 2]
    ours = tree_search(mug, feats, h)
    assert [m.cluster for m in ours.matches] == [0] and ours.gaussians.shape == (100,)
    wide = tree_search(mug, feats, h, replace(QueryConfig(), match_gap=0.25))
    assert [m.cluster for m in wide.matches] == [0, 1]


def test_a_single_candidate_is_kept_and_small_roots_are_dropped():
    l3 = np.r_[np.zeros(100, int), np.ones(50, int)]  # object 1 has exactly 50 Gaussians: dropped
    h = hierarchy_from_labels(np.stack([l3, l3, l3]))
    feats = [np.stack([unit(AX["mug"] + AX["x"]), unit(AX["mug"])])] * 3
    absolute = replace(PAPER, size_reference=0)
    r = tree_search(AX["mug"], feats, h, absolute)
    assert [(m.level, m.cluster) for m in r.matches] == [(3, 0)]
    r = tree_search(AX["mug"], feats, h, replace(absolute, min_root_size=100))
    assert r.matches == () and r.gaussians.size == 0


def test_root_sizes_scale_with_the_scene_and_are_the_papers_at_the_reference_scale():
    l3 = np.r_[np.zeros(100, int), np.ones(50, int)]  # 150 kept Gaussians, object 1 has 50
    h = hierarchy_from_labels(np.stack([l3, l3, l3]))
    feats = [np.stack([unit(AX["mug"] + AX["x"]), unit(AX["mug"])])] * 3
    # default: 50 x 150 / 1e6 = 0.0075 Gaussians; the 50-Gaussian mug is reachable and scores best
    assert [(m.level, m.cluster) for m in tree_search(AX["mug"], feats, h).matches] == [(3, 1)]
    # a scene of the reference size uses the paper's 50: the mug (exactly 50) is dropped
    r = tree_search(AX["mug"], feats, h, replace(QueryConfig(), size_reference=150))
    assert [(m.level, m.cluster) for m in r.matches] == [(3, 0)]
    # twice the reference size: roots need > 25 Gaussians of this 150 (the scene counts as half)
    r = tree_search(AX["mug"], feats, h, replace(QueryConfig(), size_reference=300))
    assert [(m.level, m.cluster) for m in r.matches] == [(3, 1)]


def test_children_under_one_percent_of_the_parent_are_ignored():
    l3 = np.zeros(1000, int)
    l2 = np.r_[np.zeros(995, int), np.ones(5, int)]  # child 1: 0.5 % of the parent
    h = hierarchy_from_labels(np.stack([l2, l2, l3]))
    f3 = np.stack([unit(AX["mug"] + AX["x"])])
    f2 = np.stack([unit(AX["x"]), unit(AX["mug"])])
    r = tree_search(AX["mug"], [f2, f2, f3], h)
    assert [(m.level, m.cluster) for m in r.matches] == [(3, 0)]
    r = tree_search(AX["mug"], [f2, f2, f3], h, replace(QueryConfig(), min_child_fraction=0.001))
    # level 1 repeats level 2 with EQUAL scores: a child must score strictly higher to replace it
    assert [(m.level, m.cluster) for m in r.matches] == [(2, 1)]


def test_the_search_looks_through_a_cluster_repeated_one_level_down():
    # a ceiling with a strip of wall: one cluster at levels 3 and 2 (mixed feature), split at
    # level 1 into the ceiling (90) and the strip (10)
    l3 = np.zeros(100, int)
    l1 = np.r_[np.zeros(90, int), np.ones(10, int)]
    h = hierarchy_from_labels(np.stack([l1, l3, l3]))
    mixed = unit(AX["table"] + 1.2 * AX["x"])  # "ceiling" = table axis here
    feats = [np.stack([AX["table"], AX["x"]]), np.stack([mixed]), np.stack([mixed])]
    cfg = replace(QueryConfig(), size_reference=0, min_root_size=0)
    r = tree_search(AX["table"], feats, h, replace(cfg, pass_through=False))
    assert [(m.level, m.cluster) for m in r.matches] == [(3, 0)]  # level 2 scores the same: the paper stops
    r = tree_search(AX["table"], feats, h, cfg)
    assert [(m.level, m.cluster) for m in r.matches] == [(1, 0)]
    np.testing.assert_array_equal(r.gaussians, np.arange(90))
    # nothing below scores higher: the search ends at the top cluster, not at its repeat
    r = tree_search(mixed, feats, h, cfg)
    assert [(m.level, m.cluster) for m in r.matches] == [(3, 0)]


def random_hierarchy(rng, n=3000, repeat=False):
    """Random nested labels; with ``repeat``, half the top clusters have one child at level 2 and
    some level-2 clusters one child at level 1 (a cluster repeated one level down)."""
    l3 = rng.integers(0, 12, size=n)
    l2 = l3 * 4 + rng.integers(0, 4, size=n)
    if repeat:
        l2 = np.where(l3 % 2 == 0, l3 * 4, l2)
    l1 = l2 * 3 + rng.integers(0, 3, size=n)
    if repeat:
        l1 = np.where(l2 % 3 == 0, l2 * 3, l1)
    labels = []
    for lab in (l1, l2, l3):
        _, inv = np.unique(lab, return_inverse=True)
        labels.append(inv)
    return hierarchy_from_labels(np.stack(labels))


@pytest.mark.parametrize("seed", range(16))
def test_tree_search_matches_the_recursive_reference_on_random_hierarchies(seed):
    rng = np.random.default_rng(seed)
    h = random_hierarchy(rng, repeat=seed >= 6)
    d = 8
    base = rng.normal(size=(len(h.sizes[2]), d))
    f3 = base
    f2 = base[h.parents[1]] + 0.6 * rng.normal(size=(len(h.sizes[1]), d))
    f1 = f2[h.parents[0]] + 0.6 * rng.normal(size=(len(h.sizes[0]), d))
    feats = [f1.astype(np.float32), f2.astype(np.float32), f3.astype(np.float32)]
    text = rng.normal(size=d).astype(np.float32)
    cfg = QueryConfig(min_root_size=200, top_roots=6, keep_roots=4, min_child_fraction=0.05, size_reference=0)
    cfg = replace(cfg, pass_through=bool(seed % 2), split_drop=(0.0, 0.05, 0.1)[seed % 3], match_gap=(0.0, 0.15, 0.05, 0.3)[seed % 4],
                  drop_next_root=seed % 5 != 0)
    if cfg.split_drop > 0:  # a child of every other cluster carries its parent's feature: mixtures to split
        for f_lo, f_hi, par in ((feats[0], feats[1], h.parents[0]), (feats[1], feats[2], h.parents[1])):
            for c in range(len(f_hi)):
                kids = np.flatnonzero(par == c)
                if kids.size > 1:
                    f_lo[kids[0]] = f_hi[c]
    if seed % 4 == 3:  # featureless clusters (no view labelled them) never count as a mixture's other part
        feats[0][rng.random(len(feats[0])) < 0.3] = 0.0
        feats[1][rng.random(len(feats[1])) < 0.2] = 0.0
    r = tree_search(text, feats, h, cfg)
    ref, gauss = tree_search_ref(
        text, feats, h.labels, h.parents, h.sizes,
        cfg.top_roots, cfg.min_root_size, cfg.keep_roots, cfg.min_child_fraction, cfg.descend_margin, cfg.pass_through,
        cfg.split_drop, cfg.split_share, cfg.match_gap, cfg.drop_next_root,
    )  # fmt: skip
    assert [(m.level, m.cluster) for m in r.matches] == [(lv, c) for lv, c, _ in ref]
    np.testing.assert_allclose([m.score for m in r.matches], [s for _, _, s in ref], rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(r.gaussians, gauss)


def test_lerf_relevancy_is_the_min_pairwise_softmax_against_the_negatives():
    rng = np.random.default_rng(3)
    f = rng.normal(size=(5, 4)).astype(np.float32)
    t = rng.normal(size=4).astype(np.float32)
    neg = rng.normal(size=(len(CANONICAL_NEGATIVES), 4)).astype(np.float32)
    got = level_scores([f], t, "lerf", neg)[0]
    un = lambda v: v / np.linalg.norm(v, axis=-1, keepdims=True)  # noqa: E731
    fu, tu, nu = un(f.astype(float)), un(t.astype(float)), un(neg.astype(float))
    ref = []
    for row in fu:
        sq = row @ tu
        vals = [np.exp(10 * sq) / (np.exp(10 * sq) + np.exp(10 * (row @ n))) for n in nu]
        ref.append(min(vals))
    np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-9)
    with pytest.raises(ValueError, match="negative"):
        level_scores([f], t, "lerf", None)


def two_mug_scene():
    """Table (object 0), two mugs (objects 1 and 2, 400 Gaussians each), a shelf (object 3).

    Mug 1 is ON the table, mug 2 is ON the shelf. Both mugs score the same for "mug".
    """
    l3 = np.repeat(np.arange(4), 400)
    h = hierarchy_from_labels(np.stack([l3, l3, l3]))
    mug, table, shelf = AX["mug"], AX["table"], AX["x"]
    f = np.stack([unit(table), unit(mug + 0.01 * table), unit(mug + 0.01 * shelf), unit(shelf)])
    on, near = unit(np.eye(4)[0]), unit(np.eye(4)[1])
    edges = pd.DataFrame(
        {
            "level": [3, 3, 3, 3],
            "src": [1, 2, 1, 0],
            "dst": [0, 3, 3, 1],
            "embedding": [on, on, near, on],
        }
    )
    return h, [f, f, f], edges, on, near


PAPER = replace(QueryConfig(), triplet_rank="paper")
"""The paper's ranking (ALGORITHMS.md §6); ``triplet_rank='relation'`` is tested below."""


def test_triplet_query_picks_the_mug_on_the_table_not_the_mug_on_the_shelf():
    h, feats, edges, on, _ = two_mug_scene()
    r = triplet_search(AX["mug"], on, AX["table"], feats, h, edges, PAPER)
    assert r.mode == "triplet"
    assert [(m.level, m.cluster) for m in r.matches] == [(3, 1)]
    assert [(m.level, m.cluster) for m in r.objects] == [(3, 0)]
    np.testing.assert_allclose(r.relations, [1.0], atol=1e-6)
    np.testing.assert_array_equal(r.gaussians, np.arange(400, 800))
    r = triplet_search(AX["mug"], on, AX["x"], feats, h, edges, PAPER)
    assert [(m.level, m.cluster) for m in r.matches] == [(3, 2)]


def test_triplet_query_falls_back_to_the_best_pair_when_no_pair_passes_the_thresholds():
    h, feats, edges, on, near = two_mug_scene()
    # relation "near" only joins mug 1 -> shelf; with relation_min above every cosine nothing qualifies
    cfg = replace(PAPER, relation_min=1.5)
    r = triplet_search(AX["mug"], near, AX["x"], feats, h, edges, cfg)
    assert r.mode == "triplet_fallback" and len(r.matches) == 1
    # best-ranked pair: subject score ties between mugs -> object score decides (shelf for both), then relation
    assert (r.matches[0].cluster, r.objects[0].cluster) == (1, 3)


def test_triplet_query_returns_up_to_three_subjects_within_the_margin():
    l3 = np.repeat(np.arange(6), 400)
    h = hierarchy_from_labels(np.stack([l3, l3, l3]))
    mug, table = AX["mug"], AX["table"]
    f = np.stack([unit(table)] + [unit(mug + e * AX["x"]) for e in (0.0, 0.01, 0.02, 0.03, 0.5)])
    on = unit(np.eye(4)[0])
    edges = pd.DataFrame({"level": [3] * 5, "src": [1, 2, 3, 4, 5], "dst": [0] * 5, "embedding": [on] * 5})
    r = triplet_search(mug, on, table, [f, f, f], h, edges, PAPER)
    assert [m.cluster for m in r.matches] == [1, 2, 3]


def test_triplet_candidates_drop_clusters_of_at_most_300_gaussians():
    l3 = np.r_[np.zeros(400, int), np.ones(300, int), np.full(400, 2)]
    h = hierarchy_from_labels(np.stack([l3, l3, l3]))
    mug, table = AX["mug"], AX["table"]
    f = np.stack([unit(table), unit(mug), unit(mug + 0.3 * AX["x"])])
    on = unit(np.eye(4)[0])
    edges = pd.DataFrame({"level": [3, 3], "src": [1, 2], "dst": [0, 0], "embedding": [on, on]})
    r = triplet_search(mug, on, table, [f, f, f], h, edges, replace(PAPER, size_reference=0))
    assert [m.cluster for m in r.matches] == [2]
    # scaled (the default): 300 x 1100 / 1e6 Gaussians; the 300-Gaussian mug that fits best is reachable
    assert [m.cluster for m in triplet_search(mug, on, table, [f, f, f], h, edges, PAPER).matches] == [1]
    # at the reference scale the paper's 300 holds again
    r = triplet_search(mug, on, table, [f, f, f], h, edges, replace(PAPER, size_reference=1100))
    assert [m.cluster for m in r.matches] == [2]


def test_a_small_part_scoring_above_its_object_does_not_take_the_object_out_of_the_triplet_candidates():
    # objects: table 0 (400), book 1 (400, a 100-Gaussian cover that scores a little higher), book 2 (400)
    l3 = np.repeat(np.arange(3), 400)
    l2 = np.r_[np.zeros(400, int), np.ones(100, int), np.full(300, 2), np.full(400, 3)]
    h = hierarchy_from_labels(np.stack([l2, l2, l3]))
    book, table = AX["mug"], AX["table"]
    f3 = np.stack([unit(table), unit(book + 0.2 * AX["x"]), unit(book + 0.1 * AX["x"])])
    f2 = np.stack([unit(table), unit(book + 0.1 * AX["screen"]), unit(book + 0.5 * AX["x"]), unit(book + 0.1 * AX["x"])])
    on, near = unit(np.eye(4)[0]), unit(np.eye(4)[1])
    voc = np.eye(4)[:3].astype(np.float32)
    edges = pd.DataFrame({"level": [3, 3], "src": [1, 2], "dst": [0, 0], "embedding": [on, near]})
    cfg = replace(QueryConfig(), size_reference=0, triplet_min_size=300)
    cands = triplet_candidates(level_scores([f2, f2, f3], book), h, cfg)
    # the cover (100 Gaussians) does not replace book 1: book 1 stays a candidate, whole (before, the
    # descent ended at the cover and the size floor then dropped it: book 1 was unreachable)
    assert {(m.level, m.cluster) for m in cands} == {(3, 0), (3, 1), (3, 2)}
    r = triplet_search(book, on, table, [f2, f2, f3], h, edges, cfg, vocabulary=voc)
    assert [(m.level, m.cluster) for m in r.matches] == [(3, 1)]
    # the plain tree search still descends to the cover (no size floor there but min_root_size)
    assert (2, 1) in {(m.level, m.cluster) for m in tree_search(book, [f2, f2, f3], h, replace(cfg, min_root_size=0)).matches}


def test_a_subject_found_as_a_part_pairs_through_its_objects_inter_object_edge():
    # objects: 0 table (400), 1 book (400) whose cover (level-1/2 cluster 1, 300 Gaussians) scores
    # above the whole book, so the tree search ends at the cover; edges exist only at level 3
    l3 = np.repeat(np.arange(2), 400)
    l1 = np.r_[np.zeros(400, int), np.ones(300, int), np.full(100, 2)]
    h = hierarchy_from_labels(np.stack([l1, l1, l3]))
    book, table = AX["mug"], AX["table"]
    f1 = np.stack([unit(table), unit(book), unit(AX["x"])])
    f3 = np.stack([unit(table), unit(book + 0.5 * AX["x"])])
    on = unit(np.eye(4)[0])
    edges = pd.DataFrame({"level": [3], "src": [1], "dst": [0], "embedding": [on]})
    r = triplet_search(book, on, table, [f1, f1, f3], h, edges, PAPER)
    assert r.mode == "triplet" and [(m.level, m.cluster) for m in r.matches] == [(2, 1)]  # level 1 only ties it
    assert [(m.level, m.cluster) for m in r.objects] == [(3, 0)] and r.relations == (1.0,)
    assert r.gaussians.tolist() == list(range(400, 700))
    # the paper's rule alone (same level only) finds no pair: the best subject alone
    assert triplet_search(book, on, table, [f1, f1, f3], h, edges.assign(level=[2]), PAPER).mode == "triplet_subject_only"


def test_triplet_query_without_edges_returns_the_best_subject():
    h, feats, _, on, _ = two_mug_scene()
    empty = pd.DataFrame({"level": [], "src": [], "dst": [], "embedding": []})
    r = triplet_search(AX["mug"], on, AX["table"], feats, h, empty, PAPER)
    assert r.mode == "triplet_subject_only" and r.matches[0].cluster in (1, 2)


def test_features_that_do_not_match_the_hierarchy_are_rejected():
    h = laptop_scene()
    with pytest.raises(ValueError, match="level 1"):
        tree_search(AX["mug"], [np.zeros((3, 6)), np.zeros((3, 6)), np.zeros((2, 6))], h)
    with pytest.raises(ValueError, match=r"query embedding \(6,\)"):
        tree_search(np.ones(5, np.float32), [np.zeros((4, 6)), np.zeros((3, 6)), np.zeros((2, 6))], h)


def test_largest_drop_cut_keeps_all_equal_scores_and_cuts_at_the_first_of_equal_drops():
    from relags.query_search import largest_drop_cut

    assert largest_drop_cut(np.array([0.7, 0.7])) == 2
    assert largest_drop_cut(np.array([0.9, 0.6, 0.3])) == 1
    assert largest_drop_cut(np.array([0.5])) == 1 and largest_drop_cut(np.zeros(0)) == 0


# --- triplet_rank "relation" (ours, the default) -------------------------------------------


def two_mugs_both_joined_to_the_table():
    """Mug 1 scores higher as "mug" and is NEAR the table; mug 2 is ON it. Edge space: eye(4)."""
    l3 = np.repeat(np.arange(4), 400)
    h = hierarchy_from_labels(np.stack([l3, l3, l3]))
    mug, table, shelf = AX["mug"], AX["table"], AX["x"]
    f = np.stack([unit(table), unit(mug), unit(mug + 0.3 * shelf), unit(shelf)])
    on, near = unit(np.eye(4)[0]), unit(np.eye(4)[1])
    voc = np.eye(4)[:3].astype(np.float32)  # on, near, a third predicate
    edges = pd.DataFrame(
        {"level": [3, 3, 3], "src": [1, 2, 2], "dst": [0, 0, 3], "embedding": [unit(on + 2 * near), on, near]}
    )
    return h, [f, f, f], edges, on, voc


def test_relation_probability_matches_the_loop_reference():
    rng = np.random.default_rng(3)
    emb, voc = rng.normal(size=(7, 5)), rng.normal(size=(6, 5))
    for q, tau in ((voc[2], 0.07), (rng.normal(size=5), 0.5)):  # a vocabulary predicate, an open one
        got = relation_scores(emb, q, voc, tau)
        ref = [relation_probability_ref(e, q, voc, tau) for e in emb]
        np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-7)  # cosines in float32, divided by tau
    np.testing.assert_allclose(relation_scores(emb, voc[0], None, 0.07), [float(unit(e) @ unit(voc[0])) for e in emb], rtol=1e-5)


def test_relation_rank_picks_the_mug_on_the_table_where_the_papers_rank_takes_the_better_scoring_mug():
    h, feats, edges, on, voc = two_mugs_both_joined_to_the_table()
    paper = triplet_search(AX["mug"], on, AX["table"], feats, h, edges, PAPER)
    assert [m.cluster for m in paper.matches] == [1]  # cos(on, on + 2 near) = 0.45 passes relation_min
    r = triplet_search(AX["mug"], on, AX["table"], feats, h, edges, vocabulary=voc)
    assert r.mode == "triplet" and [m.cluster for m in r.matches] == [2] and [m.cluster for m in r.objects] == [0]
    assert r.relations[0] == pytest.approx(relation_probability_ref(on, on, voc, 0.07))
    # raw cosines without a vocabulary rank the same way here
    assert [m.cluster for m in triplet_search(AX["mug"], on, AX["table"], feats, h, edges).matches] == [2]


def test_relation_rank_never_pairs_a_cluster_with_itself_when_subject_and_object_share_a_class():
    l3 = np.repeat(np.arange(3), 400)
    h = hierarchy_from_labels(np.stack([l3, l3, l3]))
    box = AX["mug"]
    f = np.stack([unit(box), unit(box + 0.02 * AX["x"]), unit(AX["table"])])
    left, right = unit(np.eye(4)[0]), unit(np.eye(4)[1])
    voc = np.eye(4)[:2].astype(np.float32)
    edges = pd.DataFrame({"level": [3, 3], "src": [0, 1], "dst": [1, 0], "embedding": [right, left]})
    r = triplet_search(box, left, box, [f, f, f], h, edges, vocabulary=voc)
    assert [(m.cluster, o.cluster) for m, o in zip(r.matches, r.objects)] == [(1, 0)]
    r = triplet_search(box, right, box, [f, f, f], h, edges, vocabulary=voc)
    assert [(m.cluster, o.cluster) for m, o in zip(r.matches, r.objects)] == [(0, 1)]


def test_relation_rank_keeps_a_lone_subject_and_says_fallback_below_chance():
    h, feats, edges, on, voc = two_mugs_both_joined_to_the_table()
    # the query "table" has one clear cluster: the relation cannot move it elsewhere
    r = triplet_search(AX["table"], on, AX["mug"], feats, h, edges.assign(src=[0, 0, 0], dst=[1, 2, 3]), vocabulary=voc)
    assert [m.cluster for m in r.matches] == [0]
    # a predicate no edge carries: still the best relation, flagged as a fallback
    third = unit(np.eye(4)[2])
    r = triplet_search(AX["mug"], third, AX["table"], feats, h, edges, vocabulary=voc)
    assert r.mode == "triplet_fallback" and len(r.matches) >= 1


def test_relation_rank_takes_the_lower_scoring_subject_when_only_it_is_related():
    # mug 2 scores 0.1 below mug 1 but only mug 2 is ON the table: a gap of 0.1 costs e^-2 (text_tau
    # 0.05), mug 1's relation (NEAR, cos(on, near) = 0) costs about e^-14
    l3 = np.repeat(np.arange(4), 400)
    h = hierarchy_from_labels(np.stack([l3, l3, l3]))
    mug2 = unit(0.9 * AX["mug"] + np.sqrt(1 - 0.81) * AX["x"])
    f = np.stack([unit(AX["table"]), AX["mug"], mug2, unit(AX["screen"])])
    on, near = unit(np.eye(4)[0]), unit(np.eye(4)[1])
    voc = np.eye(4)[:3].astype(np.float32)
    edges = pd.DataFrame({"level": [3, 3], "src": [1, 2], "dst": [0, 0], "embedding": [near, on]})
    r = triplet_search(AX["mug"], on, AX["table"], [f, f, f], h, edges, vocabulary=voc)
    assert r.mode == "triplet" and [m.cluster for m in r.matches] == [2]
    # the same gap against equal relations: the text decides
    r = triplet_search(AX["mug"], on, AX["table"], [f, f, f], h, edges.assign(embedding=[on, on]), vocabulary=voc)
    assert [m.cluster for m in r.matches] == [1]


@pytest.mark.parametrize("seed", range(6))
def test_relation_rank_matches_the_loop_reference_on_random_scenes(seed):
    rng = np.random.default_rng(seed)
    n_obj, per = 8, 400
    l3 = np.repeat(np.arange(n_obj), per)
    l2 = np.repeat(np.arange(2 * n_obj), per // 2)
    h = hierarchy_from_labels(np.stack([l2, l2, l3]))
    feats = [unit(rng.normal(size=(2 * n_obj, 6)) + 2 * AX["mug"]) for _ in range(2)]
    feats = [np.stack([unit(v) for v in f]) for f in feats] + [np.stack([unit(v) for v in rng.normal(size=(n_obj, 6)) + 2 * AX["mug"]])]
    pairs = [(a, b) for a in range(n_obj) for b in range(n_obj) if a != b and rng.random() < 0.6]
    emb = [unit(rng.normal(size=5)) for _ in pairs]
    edges = pd.DataFrame({"level": [3] * len(pairs), "src": [a for a, _ in pairs], "dst": [b for _, b in pairs], "embedding": emb})
    voc = rng.normal(size=(6, 5)).astype(np.float32)
    pred, subj, obj = voc[1], unit(AX["mug"] + 0.3 * AX["x"]), unit(AX["mug"] + 0.3 * AX["table"])
    cfg = replace(QueryConfig(), size_reference=0, min_root_size=0, triplet_min_size=0)
    r = triplet_search(subj, pred, obj, feats, h, edges, cfg, vocabulary=voc)
    s_scores, o_scores = level_scores(feats, subj), level_scores(feats, obj)
    # the candidate lists are the search's own (triplet_candidates); the choice among them is the reference's
    subs = [(m.level, m.cluster, m.score) for m in triplet_candidates(s_scores, h, cfg)]
    objs = [(m.level, m.cluster, m.score) for m in triplet_candidates(o_scores, h, cfg)]
    table = {(3, a, b): e for (a, b), e in zip(pairs, emb)}
    ref = joint_choice_ref(subs, objs, table, h.parents, 3, pred, voc, cfg.relation_tau, cfg.text_tau)
    assert ref is not None
    assert [(m.level, m.cluster) for m in r.matches] == [ref[0][:2]]
    assert [(m.level, m.cluster) for m in r.objects] == [ref[1][:2]]
    assert r.relations[0] == pytest.approx(ref[2], rel=1e-4, abs=1e-9)


def test_unknown_triplet_rank_is_refused():
    h, feats, edges, on, voc = two_mugs_both_joined_to_the_table()
    with pytest.raises(ValueError, match="triplet_rank"):
        triplet_search(AX["mug"], on, AX["table"], feats, h, edges, replace(QueryConfig(), triplet_rank="best"))
