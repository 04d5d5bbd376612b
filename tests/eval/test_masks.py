import math

import numpy as np
import pytest
from reference.metrics import mask_iou_ref

from relags.eval import category_mask, lerf_average, mask_iou, polygon_mask


def test_mask_iou_of_hand_made_masks():
    a = np.zeros((4, 4), bool)
    b = np.zeros((4, 4), bool)
    a[:2, :2] = True  # 4 px
    b[1:3, 1:3] = True  # 4 px, overlap 1
    assert mask_iou(a, b) == pytest.approx(1 / 7)
    assert mask_iou(a, a) == 1.0
    assert mask_iou(np.zeros((2, 2), bool), b[:2, :2]) == 0.0  # empty prediction
    assert math.isnan(mask_iou(np.zeros((2, 2), bool), np.zeros((2, 2), bool)))


@pytest.mark.parametrize("seed", range(3))
def test_mask_iou_matches_the_loop_reference(seed):
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(size=(2, 9, 7)) > 0.5
    np.testing.assert_allclose(mask_iou(a, b), mask_iou_ref(a, b), rtol=0, atol=1e-12)


def test_polygon_mask_fills_a_rectangle_including_its_outline():
    m = polygon_mask([[[1, 1], [4, 1], [4, 3], [1, 3]]], 5, 6)
    expect = np.zeros((5, 6), bool)
    expect[1:4, 1:5] = True
    np.testing.assert_array_equal(m, expect)


def test_category_mask_unions_all_polygons_of_one_category_only():
    objs = [
        {"category": "cup", "segmentation": [[0, 0], [1, 0], [1, 1], [0, 1]]},
        {"category": "cup", "segmentation": [[3, 3], [4, 3], [4, 4], [3, 4]]},
        {"category": "bowl", "segmentation": [[0, 3], [1, 3], [1, 4], [0, 4]]},
    ]
    m = category_mask(objs, "cup", 5, 5)
    assert m.sum() == 8 and m[0, 0] and m[4, 4] and not m[3, 0]


def test_lerf_average_means_per_frame_then_frames_then_scenes():
    per = {
        "a": {"f1": {"x": 1.0, "y": 0.0}, "f2": {"x": 1.0}},  # frames 0.5, 1.0 -> 0.75
        "b": {"f1": {"x": 0.25}},  # 0.25
    }
    r = lerf_average(per)
    assert r["scenes"] == {"a": 0.75, "b": 0.25} and r["mean"] == 0.5
    part = lerf_average(per, queries={"y"})
    assert part["scenes"]["a"] == 0.0 and math.isnan(part["scenes"]["b"]) and part["mean"] == 0.0
