"""Images -> language features with randomly initialised SAM vit_b and OpenCLIP ViT-B-16 (the real
architectures at small input sizes): layout, levels, fp16 rows, determinism, resume, bad input.
The end-to-end check (preprocess, then process) is in test_preprocess_end_to_end.py."""

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from relags.errors import InputError
from relags.preprocess.amg import box_nms, remove_small_regions
from relags.preprocess.crops import sam_box, square_crop
from relags.preprocess.scene import list_images, read_image

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "flows"))

RANDOM = (
    "preprocess.random_weights=true", "preprocess.sam_model=vit_b", "preprocess.sam_image_size=64",
    "preprocess.clip_image_size=32", "preprocess.points_per_side=4", "preprocess.crop_n_layers=0",
    "preprocess.pred_iou_thresh=0", "preprocess.stability_score_thresh=0", "preprocess.nms_score=0",
)  # fmt: skip
"""Random weights of the real architectures, small inputs, and filters off so random masks survive."""


def _sets(extra=()):
    return [a for s in (*RANDOM, *extra) for a in ("--set", s)]


def _images(folder: Path, n: int, size=(48, 64)) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        img = np.full((*size, 3), 40, np.uint8)
        img[8:30, 6 + 4 * i : 40] = (200, 60, 60)
        img[30:44, 36:60] = (30, 180, 90)
        Image.fromarray(img).save(folder / f"frame_{i:05d}.jpg", quality=95)


def test_crops_follow_sams_box_and_langsplats_padding():
    img = np.arange(10 * 12 * 3, dtype=np.uint8).reshape(10, 12, 3)
    m = np.zeros((10, 12), bool)
    m[2:5, 3:9] = True  # rows 2..4, cols 3..8
    assert sam_box(m) == (3, 2, 5, 2)  # XYWH from inclusive corners: w = 8 - 3
    sq = square_crop(img, m)
    assert sq.shape == (5, 5, 3)
    np.testing.assert_array_equal(sq[1:3], img[2:4, 3:8])  # (5 - 2) // 2 = 1 black row above
    assert not sq[0].any() and not sq[3:].any()


def test_box_nms_and_small_region_cleanup_follow_their_rules():
    boxes = np.array([[0, 0, 10, 10], [1, 0, 10, 10], [20, 20, 30, 30], [0, 0, 10, 5]], float)
    assert box_nms(boxes, np.array([0.5, 0.9, 0.7, 0.8]), 0.7).tolist() == [1, 3, 2]  # IoU(1,0) 0.9 > 0.7, IoU(1,3) 0.5
    m = np.zeros((30, 30), bool)
    m[2:20, 2:20] = True
    m[8:10, 8:10] = False  # a 4 px hole
    m[25:27, 25:27] = True  # a 4 px island
    filled, changed = remove_small_regions(m, 10, "holes")
    assert changed and filled[8:10, 8:10].all() and filled[25:27, 25:27].all()
    clean, changed = remove_small_regions(filled, 10, "islands")
    assert changed and not clean[25:27, 25:27].any() and clean.sum() == 18 * 18


def test_images_taller_than_1080_px_are_read_at_1080(tmp_path):
    Image.fromarray(np.zeros((1200, 1601, 3), np.uint8)).save(tmp_path / "big.png")
    assert read_image(tmp_path / "big.png").shape == (1080, 1440, 3)


def test_two_images_with_one_stem_are_refused(tmp_path):
    _images(tmp_path, 1)
    shutil.copy(tmp_path / "frame_00000.jpg", tmp_path / "frame_00000.b.png")
    with pytest.raises(InputError, match="same feature stem 'frame_00000'"):
        list_images(tmp_path)


def test_a_missing_checkpoint_is_one_line_naming_the_setting(tmp_path, capsys):
    from flows.cli import main

    _images(tmp_path / "scene" / "images", 1)
    assert main(["preprocess", str(tmp_path / "scene")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "preprocess.sam_checkpoint" in err and "sam_vit_h_4b8939.pth" in err
    assert not (tmp_path / "scene" / "language_features").exists() or not any((tmp_path / "scene" / "language_features").iterdir())


def test_preprocess_writes_langsplats_layout_deterministically_and_resumes(tmp_path, capsys):
    from flows.cli import main

    scene = tmp_path / "scene"
    _images(scene / "images", 2)
    assert main(["preprocess", str(scene), *_sets()]) == 0
    lf = scene / "language_features"
    for i in range(2):
        s, f = np.load(lf / f"frame_{i:05d}_s.npy"), np.load(lf / f"frame_{i:05d}_f.npy")
        assert s.dtype == np.float32 and s.shape == (4, 48, 64) and f.dtype == np.float32 and f.shape[1] == 512
        assert int(s.max()) + 1 == len(f) and s.min() >= -1
        np.testing.assert_array_equal(f, f.astype(np.float16).astype(np.float32))  # fp16 precision
        np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1, atol=2e-3)
        lo = [int(s[j][s[j] >= 0].min()) if (s[j] >= 0).any() else None for j in range(4)]
        assert all(a is None or b is None or a < b for a, b in zip(lo, lo[1:]))  # levels offset in order
    capsys.readouterr()
    before = {p.name: p.read_bytes() for p in lf.iterdir()}
    (lf / ".frame_00001.preprocess.json").unlink()  # as if killed before its record was written
    assert main(["preprocess", str(scene), *_sets()]) == 0
    out = capsys.readouterr().out
    assert "frame_00000: current" in out and "frame_00001: ran" in out
    assert {p.name: p.read_bytes() for p in lf.iterdir()} == before  # recomputed to the same bytes
    assert json.loads((lf / ".frame_00000.preprocess.json").read_text())["config"]["sam_model"] == "vit_b"
    rec = json.loads((lf / "relags_features.json").read_text())  # written by the CLI once all images are done
    assert rec["encoder"] is None and rec["dim"] == 512 and "random" in rec["note"]
    from relags.config import load_config
    from relags.preprocess import preprocess_scene

    (lf / "relags_features.json").unlink()
    cfg = load_config(None, RANDOM).preprocess
    assert {r.action for r in preprocess_scene(scene / "images", lf, cfg)} == {"cached"}  # the library path writes it too
    assert {p.name: p.read_bytes() for p in lf.iterdir()} == before


@pytest.mark.slow
def test_sam_architectures_equal_the_packages_registry():
    import importlib

    from relags.preprocess.sam import build_sam, sam_modules

    sam_modules()  # the package without its torchvision-importing __init__ where need be
    reg = importlib.import_module("segment_anything.build_sam")
    ours, theirs = build_sam("vit_b", 1024).state_dict(), reg.build_sam_vit_b(None).state_dict()
    assert {k: v.shape for k, v in ours.items()} == {k: v.shape for k, v in theirs.items()}


@pytest.mark.slow
def test_checkpoints_saved_from_the_architectures_load_back_through_the_real_paths(tmp_path):
    """The checkpoint code paths (not random_weights) on state dicts of the real architectures."""
    import torch

    from relags.preprocess.sam_predict import encode_image
    from relags.preprocess.clip import encode_crops, load_clip
    from relags.preprocess.sam import load_sam

    sam = load_sam("vit_b", random_weights=True, image_size=1024, seed=1)
    torch.save(sam.state_dict(), tmp_path / "sam_vit_b.pth")
    again = load_sam("vit_b", str(tmp_path / "sam_vit_b.pth"))
    img = np.random.default_rng(0).integers(0, 255, (40, 60, 3)).astype(np.uint8)
    with torch.no_grad():
        assert torch.equal(encode_image(sam, img).features, encode_image(again, img).features)
    with pytest.raises(InputError, match="not a SAM vit_l checkpoint"):
        load_sam("vit_l", str(tmp_path / "sam_vit_b.pth"))
    clip = load_clip(random_weights=True, seed=1)
    torch.save(clip.model.state_dict(), tmp_path / "open_clip_pytorch_model.bin")
    back = load_clip(checkpoint=str(tmp_path / "open_clip_pytorch_model.bin"))
    crops = np.random.default_rng(1).integers(0, 255, (2, 224, 224, 3)).astype(np.uint8)
    np.testing.assert_array_equal(encode_crops(clip, crops), encode_crops(back, crops))
