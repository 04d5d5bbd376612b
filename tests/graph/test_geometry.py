import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.geometry import (  # noqa: E402
    box_distance_sampled,
    edge_descriptor_loop,
    iou_monte_carlo,
    node_descriptor_loop,
    sor_mask_bruteforce,
)

from relags.graph.geometry import (  # noqa: E402
    OBB,
    candidate_edges,
    edge_descriptor,
    fit_obb,
    node_descriptor,
    obb_gap,
    obb_iou,
    obb_iou_matrix,
    pairwise_gap,
    statistical_outlier_mask,
)


def rot(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def random_boxes(n, seed):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        R = rot(rng.normal(size=3), rng.uniform(0, np.pi))
        out.append(OBB(rng.uniform(-3, 3, 3), R, rng.uniform(0.1, 1.5, 3)))
    return out


def test_fit_obb_recovers_a_planted_rotated_box_with_half_extents():
    rng = np.random.default_rng(0)
    R = rot([1, 2, 0.5], 0.7)
    half = np.array([2.0, 1.0, 0.25])
    local = rng.uniform(-1, 1, (20000, 3)) * half
    pts = np.array([3.0, -1.0, 0.5]) + local @ R.T
    box = fit_obb(pts, sor_neighbors=0)
    np.testing.assert_allclose(box.center, [3.0, -1.0, 0.5], atol=0.03)
    np.testing.assert_allclose(box.half_extents, half, rtol=0.03)
    np.testing.assert_allclose(np.abs(box.R.T @ R), np.eye(3), atol=0.02)
    assert np.isclose(np.linalg.det(box.R), 1.0)


def test_fit_obb_ignores_a_far_outlier_through_statistical_outlier_removal():
    rng = np.random.default_rng(1)
    pts = np.vstack([rng.uniform(-1, 1, (800, 3)) * [1.0, 0.5, 0.2], [[40.0, 40.0, 40.0]]])
    box = fit_obb(pts)
    np.testing.assert_allclose(box.half_extents, [1.0, 0.5, 0.2], rtol=0.1)
    assert fit_obb(pts, sor_neighbors=0).half_extents.max() > 10


def test_statistical_outlier_mask_matches_the_brute_force_reference():
    rng = np.random.default_rng(2)
    pts = np.vstack([rng.normal(size=(120, 3)), rng.normal(size=(4, 3)) * 8])
    np.testing.assert_array_equal(statistical_outlier_mask(pts, 20, 2.0), sor_mask_bruteforce(pts, 20, 2.0))


def test_fit_obb_half_extents_are_half_of_open3d_full_extents_for_an_elongated_cloud():
    o3d = pytest.importorskip("open3d")
    rng = np.random.default_rng(3)
    R = rot([0.3, 0.2, 1.0], 0.5)
    pts = rng.uniform(-1, 1, (3000, 3)) * [3.0, 1.0, 0.3] @ R.T
    ours = fit_obb(pts, sor_neighbors=0)
    theirs = o3d.geometry.OrientedBoundingBox.create_from_points(o3d.utility.Vector3dVector(pts))
    np.testing.assert_allclose(np.sort(ours.half_extents), np.sort(np.asarray(theirs.extent) / 2), rtol=0.12)  # a full/half mix-up would be off by 100 %


def test_node_descriptor_matches_the_loop_reference():
    boxes = random_boxes(6, 4)
    got = node_descriptor(boxes)
    want = np.array([node_descriptor_loop(b.center, b.R, b.half_extents) for b in boxes])
    assert got.shape == (6, 19)
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)


def test_edge_descriptor_matches_the_loop_reference():
    boxes = random_boxes(7, 5)
    src = np.array([0, 1, 2, 3, 6, 5, 4])
    dst = np.array([1, 0, 5, 6, 2, 4, 3])
    got = edge_descriptor(boxes, src, dst)
    want = np.array(
        [edge_descriptor_loop(boxes[i].center, boxes[i].R, boxes[i].half_extents, boxes[j].center, boxes[j].R, boxes[j].half_extents) for i, j in zip(src, dst)]
    )
    assert got.shape == (7, 19)
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


def test_edge_descriptor_of_two_planted_axis_aligned_boxes():
    a = OBB.axis_aligned([0, 0, 0], [1, 1, 1])
    b = OBB.axis_aligned([4, 0, 0.5], [1, 2, 0.5])
    d = edge_descriptor([a, b], [0], [1])[0]
    np.testing.assert_allclose(d[:3], [4, 0, 0.5])
    np.testing.assert_allclose(d[7:10], [1, 1, 1])
    np.testing.assert_allclose(d[10:13], [1, 2, 0.5])
    np.testing.assert_allclose(d[13], 0.0, atol=1e-7)  # same volume
    np.testing.assert_allclose(d[14], 2.0)  # 4 − (1 + 1)
    np.testing.assert_allclose(d[15], 0.5)
    np.testing.assert_allclose(d[16:19], [0.0, 1.0, 1.0])  # 1 − 2/2 along x; overlapping in y, z


def test_gap_is_exact_for_axis_aligned_boxes_and_a_lower_bound_for_rotated_ones():
    a = OBB.axis_aligned([0, 0, 0], [1, 1, 1])
    b = OBB.axis_aligned([4, 5, 0], [1, 1, 1])
    assert obb_gap(a, b) == pytest.approx(np.hypot(2, 3))
    assert obb_gap(a, OBB.axis_aligned([1.5, 0, 0], [1, 1, 1])) == 0.0
    boxes = random_boxes(8, 6)
    for i in range(0, 8, 2):
        g = obb_gap(boxes[i], boxes[i + 1])
        true = box_distance_sampled(boxes[i], boxes[i + 1])
        assert g <= true + 1e-6


def test_candidate_edges_are_directed_both_ways_and_respect_the_threshold():
    # unit cubes (half extent 0.5) at x = 0, 2, 10: gaps 0–1 = 1, 1–2 = 7, 0–2 = 9
    boxes = [OBB.axis_aligned([x, 0, 0], [0.5, 0.5, 0.5]) for x in (0.0, 2.0, 10.0)]
    assert candidate_edges(boxes, max_gap=5.0).T.tolist() == [[0, 1], [1, 0]]
    assert candidate_edges(boxes, max_gap=8.0).T.tolist() == [[0, 1], [1, 0], [1, 2], [2, 1]]
    assert candidate_edges(boxes, max_gap=7.0).T.tolist() == [[0, 1], [1, 0]]  # strict <
    e = candidate_edges(random_boxes(30, 9), max_gap=1.0)
    assert np.all(pairwise_gap(random_boxes(30, 9), e[0], e[1]) < 1.0)
    assert set(map(tuple, e.T.tolist())) == set(map(tuple, e[::-1].T.tolist()))


def test_iou_is_one_for_identical_boxes_and_zero_for_disjoint_ones():
    b = random_boxes(1, 7)[0]
    assert obb_iou(b, b) == pytest.approx(1.0, abs=1e-9)
    far = OBB(b.center + 10, b.R, b.half_extents)
    assert obb_iou(b, far) == 0.0
    touching = OBB.axis_aligned([2, 0, 0], [1, 1, 1])
    assert obb_iou(OBB.axis_aligned([0, 0, 0], [1, 1, 1]), touching) == pytest.approx(0.0, abs=1e-9)


def test_iou_of_axis_aligned_half_overlap_is_one_third():
    a = OBB.axis_aligned([0, 0, 0], [1, 1, 1])
    b = OBB.axis_aligned([1, 0, 0], [1, 1, 1])
    assert obb_iou(a, b) == pytest.approx(1 / 3, abs=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_iou_of_rotated_boxes_matches_monte_carlo(seed):
    rng = np.random.default_rng(seed)
    a = OBB(rng.uniform(-0.3, 0.3, 3), rot(rng.normal(size=3), rng.uniform(0, 3)), rng.uniform(0.5, 1.2, 3))
    b = OBB(rng.uniform(-0.3, 0.3, 3), rot(rng.normal(size=3), rng.uniform(0, 3)), rng.uniform(0.5, 1.2, 3))
    exact = obb_iou(a, b)
    assert 0.05 < exact < 0.95
    assert exact == pytest.approx(iou_monte_carlo(a, b, seed=seed), abs=0.01)


def test_iou_matrix_agrees_with_pairwise_iou():
    boxes = random_boxes(5, 8)
    m = obb_iou_matrix(boxes, boxes[::-1])
    for i in range(5):
        for j in range(5):
            assert m[i, j] == pytest.approx(obb_iou(boxes[i], boxes[::-1][j]), abs=1e-12)
