"""Preprocessing benchmark: LangSplat's mask NMS, vectorised vs its plain loop, and the cost per image part.

    .venv/bin/python benchmarks/preprocess.py                       # NMS at 100/200/300 masks, parts with vit_b
    .venv/bin/python benchmarks/preprocess.py --full-loop           # time the loop on every pair (minutes)
    .venv/bin/python benchmarks/preprocess.py --sam vit_h --points 32 --crop-layers 1   # LangSplat's settings

1. NMS: seeded SAM-like mask sets (relags/references/nms_masks.py: near-duplicates, nested parts,
   scores in SAM's range) at 1000x700. The reference is the plain loop of relags/references/mask_nms.py
   (LangSplat's scheme: every pair's AND and OR counted over the full image). By default the loop is
   timed on every pair for the smallest set and on a random sample of pairs for the others
   (reported as extrapolated); the kept sets are compared wherever the loop ran in full.
2. Parts per image on this machine's CPU with randomly initialised models of the real architectures
   (SAM encoder, SAM mask decoding incl. its filters, mask NMS, CLIP): the weights are random, so the
   mask counts are arbitrary; the SAM figures are per crop / per point batch and are also scaled to
   LangSplat's settings (32x32 points, 1 crop layer = 5 crops). CLIP is timed per crop.
   The GPU path was not measured (no device lent to this task).
Peak memory: the process's high-water mark per part (relags.peak_memory.PeakMemory).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the project's packages (relags)


def _loop_pairs_seconds(masks: np.ndarray, pairs: int, rng) -> float:
    """Seconds of the reference loop's per-pair work on ``pairs`` random pairs (AND, OR, two counts)."""
    k = len(masks)
    ii, jj = rng.integers(0, k, pairs), rng.integers(0, k, pairs)
    t = time.perf_counter()
    for i, j in zip(ii, jj):
        np.float32(np.logical_and(masks[i], masks[j]).sum())
        np.float32(np.logical_or(masks[i], masks[j]).sum())
    return (time.perf_counter() - t) / pairs


def bench_nms(counts, h, w, full_loop: bool, sample: int) -> None:
    from relags.peak_memory import PeakMemory
    from relags.preprocess.nms import mask_nms
    from relags.references.mask_nms import mask_nms_loop
    from relags.references.nms_masks import random_masks

    print(f"mask NMS at {w}x{h} (LangSplat thresholds 0.8 / 0.7 / 0.5)")
    for n, k in enumerate(counts):
        rng = np.random.default_rng(100 + n)
        masks, scores = random_masks(rng, k, h, w)
        mask_nms(masks[:4], scores[:4])  # warm-up
        with PeakMemory() as mem:
            t = time.perf_counter()
            kept = mask_nms(masks, scores)
            fast = time.perf_counter() - t
        pairs = k * (k + 1) // 2
        if full_loop or n == 0:
            t = time.perf_counter()
            ref = mask_nms_loop(masks, scores)
            loop, how, same = time.perf_counter() - t, "measured", bool(np.array_equal(kept, ref))
        else:
            loop, how, same = _loop_pairs_seconds(masks, sample, rng) * pairs, f"extrapolated from {sample} pairs", None
        agree = "n/a (loop not run in full)" if same is None else ("identical" if same else "DIFFERENT")
        print(f"  {k:4d} masks: kept {len(kept):4d}; vectorised {fast:7.3f} s (peak RSS {mem.peak_mb:7.1f} MiB); "
              f"loop {loop:8.2f} s ({how}); speed-up {loop / fast:7.1f}x; kept sets {agree}")  # fmt: skip


def bench_parts(args) -> None:
    import torch

    from relags.config import PreprocessConfig
    from relags.peak_memory import PeakMemory
    from relags.preprocess.amg import generate_levels
    from relags.preprocess.crops import mask_crops
    from relags.preprocess.clip import encode_crops, load_clip
    from relags.preprocess.nms import mask_nms
    from relags.preprocess.sam import load_sam

    h, w = args.height, args.width
    cfg = PreprocessConfig(sam_model=args.sam, random_weights=True, points_per_side=args.points, crop_n_layers=args.crop_layers,
                           pred_iou_thresh=0.0, stability_score_thresh=0.0, points_per_batch=64)  # fmt: skip
    print(f"\nparts per image at {w}x{h}, CPU ({torch.get_num_threads()} torch threads), random weights; "
          f"SAM {args.sam} at 1024 px, {args.points}x{args.points} points, {args.crop_layers} crop layer(s)")  # fmt: skip
    t = time.perf_counter()
    sam = load_sam(cfg.sam_model, random_weights=True, image_size=1024, seed=0)
    clip = load_clip(random_weights=True, seed=0)
    print(f"  model set-up (random init) {time.perf_counter() - t:.1f} s")
    rng = np.random.default_rng(0)
    image = (rng.random((h, w, 3)) * 255).astype(np.uint8)
    timer: dict[str, float] = defaultdict(float)
    with PeakMemory() as mem_sam:
        cpu, wall = time.process_time(), time.perf_counter()
        levels = generate_levels(sam, image, cfg, timer)
        cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    print(f"  SAM total     {wall:8.2f} s wall, {cpu:8.2f} s CPU of this process (wall >> CPU / threads: a loaded machine)")
    n_crops = 1 + (4 if args.crop_layers else 0)  # the image, plus 4 crops in layer 1
    batches = -(-args.points**2 // 64) * n_crops
    full = -(-32**2 // 64) * 5
    enc, dec = timer["sam_encoder"] / n_crops, timer["sam_decoder"] / batches
    print(f"  SAM encoder   {enc:8.2f} s per crop  (x5 crops at LangSplat's settings: {5 * enc:8.1f} s)")
    print(f"  mask decoding {dec:8.2f} s per 64-point batch incl. filters (x{full} batches at LangSplat's: {full * dec:8.1f} s)")
    print(f"  SAM clean-up  {timer['sam_postprocess']:8.2f} s for {sum(len(lv.masks) for lv in levels)} masks; peak RSS {mem_sam.peak_mb:.0f} MiB")
    from relags.references.nms_masks import random_masks

    masks, scores = random_masks(np.random.default_rng(7), 200, h, w)
    with PeakMemory() as mem_nms:
        t = time.perf_counter()
        for _ in range(4):  # four levels
            keep = mask_nms(masks, scores)
        nms = time.perf_counter() - t
    print(f"  mask NMS      {nms:8.2f} s for 4 levels of 200 masks; peak RSS {mem_nms.peak_mb:.0f} MiB")
    crops = mask_crops(image, masks[: args.clip_crops])
    with PeakMemory() as mem_clip:
        t = time.perf_counter()
        encode_crops(clip, crops, batch=args.clip_crops)
        c = (time.perf_counter() - t) / len(crops)
    print(f"  CLIP ViT-B-16 {c:8.3f} s per crop at 224 px (timed on {len(crops)}; x200 masks: {200 * c:8.1f} s); peak RSS {mem_clip.peak_mb:.0f} MiB")
    print("  GPU path: not measured (no device lent to this task)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--masks", default="100,200,300", help="comma-separated mask counts per set")
    ap.add_argument("--height", type=int, default=700)
    ap.add_argument("--width", type=int, default=1000)
    ap.add_argument("--full-loop", action="store_true", help="run the reference loop on every pair of every set")
    ap.add_argument("--sample", type=int, default=1500, help="pairs timed for the extrapolated loop figures")
    ap.add_argument("--sam", default="vit_b", help="SAM architecture for the parts (vit_b, vit_l, vit_h)")
    ap.add_argument("--points", type=int, default=8, help="points per side for the parts run")
    ap.add_argument("--crop-layers", type=int, default=0, help="crop layers for the parts run")
    ap.add_argument("--clip-crops", type=int, default=16, help="crops CLIP is timed on")
    ap.add_argument("--no-parts", action="store_true", help="only the NMS comparison")
    args = ap.parse_args()
    bench_nms([int(k) for k in args.masks.split(",")], args.height, args.width, args.full_loop, args.sample)
    if not args.no_parts:
        bench_parts(args)


if __name__ == "__main__":
    main()
