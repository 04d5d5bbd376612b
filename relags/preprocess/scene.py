"""Images to LangSplat language features, per image and per scene folder (resumable).

Per image, as LangSplat's ``preprocess.py``: read (RGB), cap the size (:func:`capped_size`), SAM's
automatic masks at four levels (:mod:`relags.preprocess.amg`), LangSplat's mask NMS per level
(:func:`mask_nms`, scores = stability × predicted IoU, kept masks in SAM's order), one OpenCLIP
embedding per mask crop (:mod:`relags.preprocess.clip`), written as ``<stem>_s.npy`` / ``<stem>_f.npy``.

Caching: after an image's two files are written (together, atomically), a record
``.<stem>.preprocess.json`` holds the key of what made them (the image's content hash, the
settings, the checkpoints' sizes and times). An image whose files and record exist with the same
key is skipped, so a killed run resumes where it stopped and changed settings recompute.
"""

from __future__ import annotations

import json
import logging
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from relags.config import PreprocessConfig, config_hash, to_dict
from relags.errors import InputError
from relags.preprocess.layout import LEVELS, assemble_view, capped_size, image_stem, write_view
from relags.scene import ViewLanguage

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".webp")
PARTS = ("sam_encoder", "sam_decoder", "sam_postprocess", "nms", "clip")


@dataclass(frozen=True, eq=False)
class Models:
    """The loaded SAM model and OpenCLIP image encoder."""

    sam: object
    clip: object


@dataclass(frozen=True)
class ImageRecord:
    """What preprocessing one image reports (small).

    Attributes:
        image: the image path.
        stem: the feature files' stem.
        action: 'ran' or 'cached'.
        masks: masks kept per level (default, s, m, l); empty when cached.
        seconds: seconds per part (``PARTS``); empty when cached.
    """

    image: str
    stem: str
    action: str
    masks: tuple[int, ...] = ()
    seconds: tuple[tuple[str, float], ...] = ()


_MODELS: dict[str, Models] = {}


def load_models(cfg: PreprocessConfig) -> Models:
    """SAM and CLIP for ``cfg`` (loaded once per process and settings); both checkpoints are looked
    for before either model loads, so a missing one is named at once."""
    from relags.preprocess.clip import load_clip
    from relags.preprocess.clip import require_checkpoint as require_clip
    from relags.preprocess.sam import load_sam
    from relags.preprocess.sam import require_checkpoint as require_sam

    if not cfg.random_weights:
        require_sam(cfg.sam_model, cfg.sam_checkpoint)
        require_clip(cfg.clip_model, cfg.clip_checkpoint)

    names = ("sam_model", "sam_checkpoint", "sam_image_size", "clip_model", "clip_checkpoint", "clip_image_size",
             "device", "random_weights", "seed")  # fmt: skip
    key = json.dumps([getattr(cfg, n) for n in names])
    if key not in _MODELS:
        sam = load_sam(cfg.sam_model, cfg.sam_checkpoint, cfg.device, cfg.random_weights, cfg.sam_image_size, cfg.seed)
        clip = load_clip(cfg.clip_model, cfg.clip_checkpoint, cfg.device, cfg.random_weights, cfg.clip_image_size, cfg.seed)
        _MODELS.clear()  # one pair of models per process
        _MODELS[key] = Models(sam, clip)
    return _MODELS[key]


def read_image(path: str | Path, resolution: int = -1) -> np.ndarray:
    """(H, W, 3) uint8 RGB at LangSplat's preprocessing size (bilinear, no antialiasing, like cv2.resize)."""
    from PIL import Image, UnidentifiedImageError

    from relags.preprocess.crops import resize_linear

    try:
        with Image.open(path) as im:
            rgb = np.asarray(im.convert("RGB"), dtype=np.uint8)
    except (UnidentifiedImageError, OSError) as e:
        raise InputError(path, f"not a readable image: {e.__class__.__name__}") from None
    hw = capped_size(rgb.shape[0], rgb.shape[1], resolution)
    return rgb if hw == rgb.shape[:2] else resize_linear(rgb, hw)


def preprocess_image(image: np.ndarray, models: Models, cfg: PreprocessConfig, name: str,
                     timer: dict[str, float] | None = None) -> ViewLanguage:  # fmt: skip
    """One (H, W, 3) uint8 RGB image's four levels as a :class:`ViewLanguage` named ``name``."""
    import torch

    from relags.preprocess.amg import generate_levels
    from relags.preprocess.crops import mask_crops
    from relags.preprocess.clip import encode_crops
    from relags.preprocess.nms import mask_nms

    timer = defaultdict(float) if timer is None else timer
    torch.manual_seed(cfg.seed)
    levels = generate_levels(models.sam, image, cfg, timer)
    masks, rows = [], []
    for lev in levels:
        t = time.perf_counter()
        keep = mask_nms(lev.masks, lev.stability * lev.iou, cfg.nms_iou, cfg.nms_score, cfg.nms_inner)
        kept = lev.masks[keep]
        timer["nms"] += time.perf_counter() - t
        t = time.perf_counter()
        crops = mask_crops(image, kept, models.clip.image_size)
        rows.append(encode_crops(models.clip, crops, cfg.clip_batch) if len(kept) else np.zeros((0, models.clip.dim), np.float32))
        timer["clip"] += time.perf_counter() - t
        masks.append(kept)
    return assemble_view(masks, rows, name, image.shape[:2])


def _record_path(out: Path, stem: str) -> Path:
    return out / f".{stem}.preprocess.json"


def _file_id(path: str) -> list:
    p = Path(path)
    return [str(p), p.stat().st_size, p.stat().st_mtime_ns] if path and p.is_file() else [path]


def image_key(path: str | Path, cfg: PreprocessConfig) -> str:
    """Cache key of one image's features: its content, the settings and the checkpoints."""
    from relags.hashing import hash_file, hash_json

    ckpt = [_file_id(cfg.sam_checkpoint), _file_id(cfg.clip_checkpoint)]
    return hash_json({"image": hash_file(Path(path)), "config": config_hash(cfg), "checkpoints": ckpt, "layout": list(LEVELS)})


def is_current(out: str | Path, stem: str, key: str) -> bool:
    """Whether ``out`` holds ``stem``'s two feature files, made with ``key``."""
    out = Path(out)
    rec = _record_path(out, stem)
    if not (rec.is_file() and (out / f"{stem}_s.npy").is_file() and (out / f"{stem}_f.npy").is_file()):
        return False
    try:
        return json.loads(rec.read_text()).get("key") == key
    except (OSError, ValueError):
        return False


def preprocess_file(path: str | Path, out: str | Path, cfg: PreprocessConfig, models: Models | None = None) -> ImageRecord:
    """Preprocess one image file into ``out`` unless its files are current; returns its record."""
    from relags.atomic import atomic_write

    path, out = Path(path), Path(out)
    stem, key = image_stem(path.name), image_key(path, cfg)
    if is_current(out, stem, key):
        return ImageRecord(str(path), stem, "cached")
    image = read_image(path, cfg.resolution)
    timer: dict[str, float] = defaultdict(float)
    view = preprocess_image(image, models or load_models(cfg), cfg, stem, timer)
    out.mkdir(parents=True, exist_ok=True)
    write_view(out, view)
    counts = tuple(int(len(np.unique(view.seg[j][view.seg[j] >= 0]))) for j in range(len(LEVELS)))
    with atomic_write(_record_path(out, stem), "w") as f:  # after the features: a crash before it recomputes them
        f.write(json.dumps({"key": key, "image": path.name, "config": to_dict(cfg)}, sort_keys=True))
    return ImageRecord(str(path), stem, "ran", counts, tuple((p, round(timer[p], 4)) for p in PARTS))


def list_images(folder: str | Path) -> list[Path]:
    """The image files of a folder, sorted by name (LangSplat: ``sorted(os.listdir(images))``).

    Raises:
        InputError: the folder is missing or empty, or two images share a feature stem.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "images folder not found")
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise InputError(folder, f"no images ({', '.join(IMAGE_SUFFIXES)}) in the folder")
    seen: dict[str, Path] = {}
    for p in files:
        stem = image_stem(p.name)
        if stem in seen:
            why = f"has the same feature stem {stem!r} as {seen[stem].name} (LangSplat keeps the name up to its first dot)"
            raise InputError(p, why)
        seen[stem] = p
    return files


def preprocess_scene(images: str | Path, out: str | Path, cfg: PreprocessConfig | None = None) -> list[ImageRecord]:
    """Every image of ``images`` into ``out`` (a ``language_features`` folder), skipping current ones,
    then the folder's encoder record (:mod:`relags.preprocess.record`)."""
    from relags.preprocess.record import drop_stale_record, write_record

    cfg = cfg or PreprocessConfig()
    files = list_images(images)
    drop_stale_record(out, cfg)
    records = [preprocess_file(p, out, cfg) for p in files]
    write_record(out, cfg)  # last: which encoder made the features (relags_features.json)
    return records
