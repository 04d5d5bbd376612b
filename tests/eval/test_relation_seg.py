import math

import numpy as np
import pytest

from relags.eval import gaussians_to_vertices, mean_over_queries, subject_iou


def test_subject_iou_compares_against_subject_vertices_only():
    labels = np.array([1, 1, 2, 0, 1])
    pred = np.array([True, True, True, False, False])  # 2 of 3 subject + 1 object vertex
    assert subject_iou(pred, labels) == pytest.approx(2 / 4)
    assert subject_iou(np.zeros(5, bool), labels) == 0.0


def test_gaussian_selection_transfers_to_vertices_by_nearest_gaussian():
    means = np.array([[0, 0, 0], [10, 0, 0], [0.5, 0, 0]], float)
    verts = np.array([[0.1, 0, 0], [9, 0, 0], [0.45, 0, 0]], float)
    assert gaussians_to_vertices(verts, means, np.array([0])).tolist() == [True, False, False]
    # the transparent Gaussian 0 is not a candidate: vertex 0 now takes Gaussian 2
    op = np.array([0.01, 1, 1])
    assert gaussians_to_vertices(verts, means, np.array([2]), op, 0.1).tolist() == [True, False, True]


def test_mean_over_queries_skips_undefined_queries():
    assert mean_over_queries([0.5, math.nan, 1.0]) == 0.75
