import math

import numpy as np
import pytest
from reference.metrics import dense_triplet_recall_ref, object_recall_ref, predicate_recall_ref, triplet_recall_ref

from relags.eval import dense_triplet_recall, object_recall, predicate_recall, scan_mean, triplet_recall
from relags.eval.recall import TRIPLET_TEMPERATURE, predicate_softmax


def test_object_recall_counts_hand_computed_hits():
    # object 0: gt class 2 has rank 1; object 1: gt class 0 has rank 3; object 2: rank 2
    scores = np.array([[0.1, 0.2, 0.9], [0.1, 0.5, 0.4], [0.3, 0.8, 0.1]])
    r = object_recall(scores, np.array([2, 0, 0]), ks=(1, 2, 3))
    assert r == {1: pytest.approx(1 / 3), 2: pytest.approx(2 / 3), 3: 1.0}


def test_object_recall_ties_are_pessimistic_by_default_and_optimistic_on_request():
    scores = np.array([[0.5, 0.5, 0.5, 0.1]])
    assert object_recall(scores, np.array([0]), ks=(1, 2, 3))[1] == 0.0
    assert object_recall(scores, np.array([0]), ks=(3,))[3] == 1.0
    assert object_recall(scores, np.array([0]), ks=(1,), ties="optimistic")[1] == 1.0


def test_object_recall_counts_unmatched_objects_as_misses_and_is_nan_without_objects():
    scores = np.array([[0.9, 0.1], [np.nan, np.nan]])
    assert object_recall(scores, np.array([0, 0]), ks=(2,)) == {2: 0.5}
    assert math.isnan(object_recall(np.zeros((0, 3)), np.zeros(0, int), ks=(5,))[5])


def test_predicate_recall_applies_the_far_none_rule_only_to_far_none_edges():
    # 3 predicates: 0 = none. Edge 0: none, far -> hit regardless of scores.
    # Edge 1: none, near, none ranks 3 -> miss at K=2. Edge 2: {1, 2}: 1 ranks 1, 2 ranks 3.
    scores = np.array([[0.0, 0.9, 0.8], [0.1, 0.9, 0.8], [0.2, 0.9, 0.1]])
    gt = [{0}, {0}, {1, 2}]
    dist = np.array([0.8, 0.3, 0.1])
    assert predicate_recall(scores, gt, dist, ks=(2,)) == {2: 0.5}  # hits: e0, e2/p1 of 4 pairs
    assert predicate_recall(scores, gt, dist, ks=(3,)) == {3: 1.0}
    # exactly at the threshold is not "far"
    assert predicate_recall(scores[:1], [{0}], np.array([0.5]), ks=(1,)) == {1: 0.0}


def test_predicate_recall_is_nan_without_gt_pairs():
    assert math.isnan(predicate_recall(np.zeros((2, 3)), [set(), set()], np.zeros(2), ks=(3,))[3])


def test_triplet_recall_uses_ceil_of_the_percent_of_all_candidates():
    # 4 edges x 5 predicates = 20 candidates; 1% -> top 1, 10% -> top 2, 25% -> top 5
    rng = np.random.default_rng(0)
    scores = rng.uniform(0, 0.5, size=(4, 5))
    scores[0, 1] = 0.99  # rank 1
    scores[2, 3] = 0.95  # rank 2
    scores[3, 4] = 0.01  # last
    gt = [{1}, set(), {3}, {4}]
    r = triplet_recall(scores, gt, percents=(1, 10, 100))
    assert r == {1: pytest.approx(1 / 3), 10: pytest.approx(2 / 3), 100: 1.0}


def test_triplet_recall_can_drop_the_none_predicate_from_candidates_and_gt():
    scores = np.array([[0.9, 0.2, 0.1], [0.8, 0.3, 0.7]])
    gt = [{0, 1}, {2}]
    # without none: candidates {0.2,0.1,0.3,0.7}, 25% -> top 1 = (1,2) -> GT (1,2) hit, (0,1) miss
    assert triplet_recall(scores, gt, percents=(25,), none_index=0) == {25: 0.5}
    # with none (6 candidates, 1% -> top 1 = (0,0) which is GT), GT = 3 triplets
    assert triplet_recall(scores, gt, percents=(1,)) == {1: pytest.approx(1 / 3)}


def test_triplet_recall_counts_gt_without_a_predicted_edge_as_a_miss_but_not_as_a_candidate():
    scores = np.array([[0.9, 0.1], [np.nan, np.nan]])
    # 2 finite candidates, 50% -> top 1 = (0, 0): hit; the NaN row's GT triplet is a miss
    assert triplet_recall(scores, [{0}, {1}], percents=(50,)) == {50: 0.5}


def test_triplet_recall_ties_at_the_cut_count_against_the_prediction():
    scores = np.array([[0.5, 0.5], [0.5, 0.1]])
    assert triplet_recall(scores, [{0}, set()], percents=(50,)) == {50: 0.0}  # 3 tie for top 2
    assert triplet_recall(scores, [{0}, set()], percents=(50,), ties="optimistic") == {50: 1.0}


def test_dense_triplet_recall_ranks_per_edge_softmax_probabilities_not_raw_cosines():
    # columns: none, a, b. Edge 0 is sure of nothing (a 0.9, b 0.8 close); edge 1 prefers a clearly.
    scores = np.array([[0.0, 0.9, 0.8], [0.0, 0.5, 0.1]])
    gt = [set(), {1}]
    # T = 1: edge 0 -> e^0.9 / (1 + e^0.9 + e^0.8) = 2.4596 / 5.6851 = 0.4326;
    #        edge 1 -> e^0.5 / (1 + e^0.5 + e^0.1) = 1.6487 / 3.7539 = 0.4392: edge 1's `a` ranks first
    np.testing.assert_allclose(predicate_softmax(scores, 1.0)[:, 1], [0.43264, 0.43920], atol=1e-5)
    assert dense_triplet_recall(scores, gt, (25,), temperature=1.0) == {25: 1.0}
    # the raw-cosine ranking (our all-edges variant) puts edge 0's `a` first: a miss
    assert triplet_recall(scores, gt, (25,), none_index=0) == {25: 0.0}


def test_dense_triplet_recall_softmax_includes_none_so_a_confident_none_pushes_its_pair_down():
    # edge 0: none dominates (0.8 vs a 0.5); edge 1: a 0.5, none 0.0. Same raw cosine on `a` (a tie),
    # but at T = 0.07 edge 0's a gets e^(-0.3/0.07) / (1 + e^(-0.3/0.07) + ...) ~ 0.0136, edge 1's ~ 0.9992
    scores = np.array([[0.8, 0.5, -1.0], [0.0, 0.5, -1.0]])
    p = predicate_softmax(scores)
    e0 = math.exp(-0.3 / 0.07) / (1 + math.exp(-0.3 / 0.07) + math.exp(-1.8 / 0.07))
    np.testing.assert_allclose(p[0, 1], e0, rtol=1e-12)
    assert TRIPLET_TEMPERATURE == 0.07
    # 4 candidates (none dropped), 25% -> top 1
    assert dense_triplet_recall(scores, [set(), {1}], (25,)) == {25: 1.0}
    assert dense_triplet_recall(scores, [{1}, set()], (25,)) == {25: 0.0}
    assert triplet_recall(scores, [{1}, set()], (25,), none_index=0) == {25: 0.0}  # tie: pessimistic


def test_dense_triplet_recall_counts_pairs_outside_the_dense_graph_as_misses_not_candidates():
    scores = np.array([[0.0, 0.9, 0.1], [np.nan, np.nan, np.nan]])
    # 2 candidates: 50% -> top 1 = edge 0's `a` (hit); the NaN row's GT triplet is a miss
    assert dense_triplet_recall(scores, [{1}, {2}], (50,)) == {50: 0.5}
    assert math.isnan(dense_triplet_recall(scores, [set(), set()], (50,))[50])
    with pytest.raises(ValueError, match="temperature"):
        predicate_softmax(scores, 0.0)


@pytest.mark.parametrize("seed", range(3))
def test_dense_triplet_recall_matches_the_loop_reference(seed):
    rng = np.random.default_rng(seed)
    s = rng.uniform(-0.2, 0.9, size=(30, 8))
    s[-3:] = np.nan
    gt = [set(rng.choice(8, size=rng.integers(0, 3), replace=False).tolist()) for _ in range(30)]
    for t in (0.07, 1.0):
        got = dense_triplet_recall(s, gt, (1, 5, 20), temperature=t)
        ref = dense_triplet_recall_ref(s, gt, (1, 5, 20), temperature=t)
        for k in (1, 5, 20):
            np.testing.assert_allclose(got[k], ref[k], rtol=0, atol=1e-12)


def test_scan_mean_ignores_nan_scans():
    assert scan_mean([0.5, math.nan, 1.0]) == 0.75
    assert math.isnan(scan_mean([math.nan]))
    assert math.isnan(scan_mean([]))


@pytest.mark.parametrize("ties", ["pessimistic", "optimistic"])
@pytest.mark.parametrize("seed", range(4))
def test_recalls_match_the_loop_references_on_random_quantised_scores(seed, ties):
    rng = np.random.default_rng(seed)
    m, c, e, p = 12, 7, 15, 6
    # quantised scores make ties frequent
    so = np.round(rng.uniform(size=(m, c)), 1)
    go = rng.integers(0, c, size=m)
    ks = (1, 3, 5)
    got = object_recall(so, go, ks, ties=ties)
    ref = object_recall_ref(so, go, ks, ties)
    for k in ks:
        np.testing.assert_allclose(got[k], ref[k], rtol=0, atol=1e-12)
    sp = np.round(rng.uniform(size=(e, p)), 1)
    sp[-2:] = np.nan  # GT pairs without a predicted edge
    gp = [set(rng.choice(p, size=rng.integers(0, 3), replace=False).tolist()) for _ in range(e)]
    dist = rng.uniform(0, 1, size=e)
    got = predicate_recall(sp, gp, dist, ks, ties=ties)
    ref = predicate_recall_ref(sp, gp, dist, ks, ties=ties)
    for k in ks:
        np.testing.assert_allclose(got[k], ref[k], rtol=0, atol=1e-12)
    for none in (None, 0):
        got = triplet_recall(sp, gp, (1, 5, 20), none_index=none, ties=ties)
        ref = triplet_recall_ref(sp, gp, (1, 5, 20), none_index=none, ties=ties)
        for k in (1, 5, 20):
            np.testing.assert_allclose(got[k], ref[k], rtol=0, atol=1e-12)


def test_recalls_reject_bad_shapes_and_indices():
    with pytest.raises(ValueError, match="gt class indices"):
        object_recall(np.zeros((1, 3)), np.array([3]))
    with pytest.raises(ValueError, match="pair_distance"):
        predicate_recall(np.zeros((2, 3)), [{0}, {1}], np.zeros(3))
    with pytest.raises(ValueError, match="outside"):
        triplet_recall(np.zeros((1, 3)), [{5}])
