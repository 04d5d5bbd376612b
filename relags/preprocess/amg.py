"""SAM automatic mask generation at LangSplat's four levels (default, s, m, l).

SAM's generator prompts a point grid on the image and on overlapping crops (``crop_n_layers``),
and keeps each point's 3 multimask outputs. LangSplat's fork of segment-anything splits them: the
output index 0, 1, 2 of every point forms level s, m, l, and all three together form ``default``
(what the stock generator returns). Each level goes through the stock generator's filters on its
own: predicted IoU > ``pred_iou_thresh``; stability score >= ``stability_score_thresh``; boxes
touching a crop edge dropped; box NMS per crop (scores: predicted IoU); box NMS across crops
(scores: 1 / crop area, smaller crops preferred); small holes and islands (< ``min_mask_region_area``
px, 8-connected) removed, then box NMS preferring unchanged masks. This module drives the
package's model and ``utils.amg`` helpers through those steps; box NMS (torchvision's) and the
small-region clean-up (OpenCV's) are re-implemented (stable order for equal scores).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

STREAMS = ("default", "s", "m", "l")


@dataclass(frozen=True, eq=False)
class LevelMasks:
    """One level's masks: (K, H, W) bool, (K,) predicted IoU and (K,) stability score, in SAM's order."""

    masks: np.ndarray
    iou: np.ndarray
    stability: np.ndarray


def box_nms(boxes: np.ndarray, scores: np.ndarray, thr: float) -> np.ndarray:
    """Greedy box NMS (torchvision's rule: drop IoU > thr); kept indices by descending score (stable)."""
    b = np.asarray(boxes, np.float64)
    order = np.argsort(-np.asarray(scores, np.float64), kind="stable")
    area = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    lt = np.maximum(b[:, None, :2], b[None, :, :2])
    wh = np.clip(np.minimum(b[:, None, 2:], b[None, :, 2:]) - lt, 0, None)
    inter = wh[..., 0] * wh[..., 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        over = inter / (area[:, None] + area[None, :] - inter) > thr
    alive = np.ones(len(b), bool)
    keep = []
    for i in order:
        if alive[i]:
            keep.append(i)
            alive &= ~over[i]
    return np.array(keep, np.int64)


def remove_small_regions(mask: np.ndarray, area: int, mode: str) -> tuple[np.ndarray, bool]:
    """SAM's clean-up: fill holes (``mode='holes'``) or drop islands smaller than ``area`` (8-connected)."""
    holes = mode == "holes"
    lab, n = ndimage.label(mask ^ holes, structure=np.ones((3, 3), bool))
    sizes = np.bincount(lab.ravel(), minlength=n + 1)[1:]
    small = np.flatnonzero(sizes < area) + 1
    if not len(small):
        return mask, False
    if holes:
        fill = np.r_[0, small]
    else:
        fill = np.setdiff1d(np.arange(1, n + 1), small)
        if not len(fill):
            fill = np.array([int(np.argmax(sizes)) + 1])
    return np.isin(lab, fill), True


def _batch_stream(amg, masks, iou, points, crop_box, hw, s, threshold):
    import torch

    data = amg.MaskData(masks=masks, iou_preds=iou, points=torch.as_tensor(points))
    if s.pred_iou_thresh > 0:
        data.filter(data["iou_preds"] > s.pred_iou_thresh)
    data["stability_score"] = amg.calculate_stability_score(data["masks"], threshold, s.stability_score_offset)
    if s.stability_score_thresh > 0:
        data.filter(data["stability_score"] >= s.stability_score_thresh)
    data["masks"] = data["masks"] > threshold
    data["boxes"] = amg.batched_mask_to_box(data["masks"])
    keep = ~amg.is_box_near_crop_edge(data["boxes"], crop_box, [0, 0, hw[1], hw[0]])
    if not torch.all(keep):
        data.filter(keep)
    data["masks"] = amg.uncrop_masks(data["masks"], crop_box, hw[0], hw[1])
    data["rles"] = amg.mask_to_rle_pytorch(data["masks"])
    del data["masks"]
    return data


def _crop_streams(sam, amg, image, crop_box, grid, s, timer):
    """The four streams' MaskData of one crop (encoder once, decoder per point batch)."""
    import torch

    from relags.preprocess.sam_predict import decode_points, encode_image

    x0, y0, x1, y1 = crop_box
    crop = image[y0:y1, x0:x1]
    t = time.perf_counter()
    enc = encode_image(sam, crop)
    timer["sam_encoder"] += time.perf_counter() - t
    t = time.perf_counter()
    points_all = grid * np.array(crop.shape[:2])[None, ::-1]
    out = {k: amg.MaskData() for k in STREAMS}
    for (points,) in amg.batch_iterator(s.points_per_batch, points_all):
        masks, iou = decode_points(sam, enc, points)  # [B, 3, h, w], [B, 3]
        per = {"default": (masks.flatten(0, 1), iou.flatten(0, 1), points.repeat(3, axis=0))}
        per.update({k: (masks[:, j], iou[:, j], points) for j, k in enumerate(STREAMS[1:])})
        for k, (m, q, p) in per.items():
            out[k].cat(_batch_stream(amg, m, q, p, crop_box, image.shape[:2], s, sam.mask_threshold))
        del masks, per
    for data in out.values():
        keep = box_nms(data["boxes"].float().numpy(), data["iou_preds"].numpy(), s.box_nms_thresh)
        data.filter(torch.as_tensor(keep))
        data["boxes"] = amg.uncrop_boxes_xyxy(data["boxes"], crop_box)
        data["points"] = amg.uncrop_points(data["points"], crop_box)
        data["crop_boxes"] = torch.tensor([crop_box for _ in range(len(data["rles"]))])
    timer["sam_decoder"] += time.perf_counter() - t
    return out


def _small_regions(amg, data, s) -> list[np.ndarray]:
    """Binary masks after SAM's hole/island clean-up and its follow-up NMS (``data`` filtered in place)."""
    import torch

    masks = [amg.rle_to_mask(r) for r in data["rles"]]
    if s.min_mask_region_area <= 0 or not masks:
        return masks
    scores = []
    for i, m in enumerate(masks):
        m, a = remove_small_regions(m, s.min_mask_region_area, "holes")
        m, b = remove_small_regions(m, s.min_mask_region_area, "islands")
        masks[i] = m
        scores.append(float(not (a or b)))
    boxes = amg.batched_mask_to_box(torch.as_tensor(np.stack(masks))).float().numpy()
    keep = box_nms(boxes, np.array(scores), max(s.box_nms_thresh, s.crop_nms_thresh))
    data.filter(torch.as_tensor(keep))
    return [masks[i] for i in keep]


def generate_levels(sam, image: np.ndarray, s, timer: dict[str, float]) -> list[LevelMasks]:
    """The four levels' masks of an (H, W, 3) uint8 RGB image (``s``: a PreprocessConfig)."""
    import torch

    from relags.preprocess.sam import sam_modules

    _, amg = sam_modules()
    hw = image.shape[:2]
    grids = amg.build_all_layer_point_grids(s.points_per_side, s.crop_n_layers, s.crop_n_points_downscale_factor)
    boxes, layers = amg.generate_crop_boxes(hw, s.crop_n_layers, s.crop_overlap_ratio)
    streams = {k: amg.MaskData() for k in STREAMS}
    with torch.no_grad():
        for box, layer in zip(boxes, layers):
            for k, d in _crop_streams(sam, amg, image, box, grids[layer], s, timer).items():
                streams[k].cat(d)
    t = time.perf_counter()
    out = []
    for k in STREAMS:
        data = streams[k]
        if len(boxes) > 1 and len(data["rles"]):
            area = (data["crop_boxes"][:, 2] - data["crop_boxes"][:, 0]) * (data["crop_boxes"][:, 3] - data["crop_boxes"][:, 1])
            keep = box_nms(data["boxes"].float().numpy(), 1.0 / area.double().numpy(), s.crop_nms_thresh)
            data.filter(torch.as_tensor(keep))
        if not len(data["rles"]):
            out.append(LevelMasks(np.zeros((0, *hw), bool), np.zeros(0), np.zeros(0)))
            continue
        data.to_numpy()
        masks = _small_regions(amg, data, s)
        out.append(LevelMasks(np.stack(masks).astype(bool), np.asarray(data["iou_preds"], np.float64),
                              np.asarray(data["stability_score"], np.float64)))  # fmt: skip
    timer["sam_postprocess"] += time.perf_counter() - t
    return out
