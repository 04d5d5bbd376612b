"""The diagnostics task (what MWP and ROFA did in a run) that the report's ablation reasons read."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.hierarchy_merge import best_match_iou_loop  # noqa: E402
from reference.rofa import rofa_loop  # noqa: E402

from relags.eval.diagnostics import min_views_to_reject, part_match_iou, rofa_stats  # noqa: E402


def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


@pytest.mark.parametrize("tau", [1.0, 2.0, 3.0, 4.0])
def test_min_views_is_where_the_loop_reference_first_rejects_one_opposite_view(tau):
    # the most rejectable set: n − 1 identical views and one opposite one
    d = 4
    good, bad = np.eye(d)[0], -np.eye(d)[0]
    rejects = [rofa_loop([good] * (n - 1) + [bad], tau)[1] < n for n in range(3, 30)]
    assert rejects.index(True) + 3 == min_views_to_reject(tau)


def test_min_views_refuses_an_infinite_tau():
    with pytest.raises(ValueError):
        min_views_to_reject(math.inf)


def test_rofa_stats_count_rejections_and_average_the_feature_change_over_changed_clusters():
    nv = [np.array([12, 3, 0]), np.array([20])]
    nk = [np.array([11, 3, 0]), np.array([18])]
    cos = [np.array([0.99, 1.0, 0.0], np.float32), np.array([0.97], np.float32)]
    s = rofa_stats(nv, nk, cos, 3.0)
    assert s["rofa_views"] == 35 and s["rofa_rejected_views"] == 3 and s["rofa_changed_clusters"] == 2
    assert s["rofa_rejectable_clusters"] == 2 and s["rofa_max_views"] == 20  # 12 and 20 views >= 11
    assert s["rofa_feature_change"] == pytest.approx(((1 - 0.99) + (1 - 0.97)) / 2, abs=1e-6)
    same = [np.array([1.0, 1.0, 0.0], np.float32), np.array([1.0], np.float32)]
    none = rofa_stats(nv, nv, same, 3.0)
    assert none["rofa_rejected_views"] == 0 and none["rofa_changed_clusters"] == 0 and math.isnan(none["rofa_feature_change"])
    assert rofa_stats(nv, nv, same, None)["rofa_rejectable_clusters"] == 0  # the mean baseline
    # mask-scope ROFA: no view rejected, but a kept view lost a mask (cos 0.95): the cluster changed
    lost = rofa_stats(nv, nv, [np.array([1.0, 0.95, 0.0], np.float32), np.array([1.0], np.float32)], 3.0)
    assert lost["rofa_rejected_views"] == 0 and lost["rofa_changed_clusters"] == 1
    assert lost["rofa_feature_change"] == pytest.approx(0.05, abs=1e-6)


def test_part_match_iou_is_the_mean_of_the_loop_references_best_matches():
    rng = np.random.default_rng(3)
    parts = rng.integers(-1, 7, 500)
    level2 = np.where(rng.random(500) < 0.8, parts + 10, rng.integers(-1, 20, 500))
    assert part_match_iou(parts, level2) == pytest.approx(float(np.mean(best_match_iou_loop(parts, level2))), rel=1e-12)
    assert math.isnan(part_match_iou(parts, level2[:-1]))
