"""LangSplat per-view language features: ``<name>_s.npy`` maps and ``<name>_f.npy`` rows.

``_s``: (4, H, W) float32 (integers stored as floats), levels default, s, m, l; −1 = no mask,
other values GLOBAL row indices into ``_f`` (ΣK, D) float32. Views are loaded lazily: a
:class:`LanguageFeatures` holds only names and paths until an item is asked for.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from relags.errors import FeatureError
from relags.io._atomic import atomic_write_many
from relags.io._npy import load_npy
from relags.scene import ViewLanguage

log = logging.getLogger(__name__)


def feature_paths(folder: str | Path, name: str) -> tuple[Path, Path]:
    """(``<folder>/<name>_s.npy``, ``<folder>/<name>_f.npy``)."""
    folder = Path(folder)
    return folder / f"{name}_s.npy", folder / f"{name}_f.npy"


def _load(path: Path, mmap: bool = False) -> np.ndarray:
    return load_npy(path, FeatureError, mmap=mmap)


def _validate(sp: Path, fp: Path, seg: np.ndarray, feats: np.ndarray,
              size: tuple[int, int] | None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Checks one view; returns the (4, H, W) int32 maps and the (M, D) float32 features."""
    if seg.ndim != 3 or seg.shape[0] != 4:
        raise FeatureError(sp, f"expected segmentation maps (4, H, W), got {seg.shape}")
    if feats.ndim != 2 or feats.dtype.kind != "f":
        raise FeatureError(fp, f"expected float features (M, D), got {feats.dtype} {feats.shape}")
    if size is not None and tuple(seg.shape[1:]) != tuple(size):
        h, w = seg.shape[1:]
        raise FeatureError(sp, f"maps are {h}x{w} (HxW) but the camera image is {size[0]}x{size[1]}")
    if seg.dtype.kind == "f":
        if not np.all(np.isfinite(seg)) or not np.array_equal(seg, np.round(seg)):
            raise FeatureError(sp, "segmentation maps hold non-integer or NaN/inf values")
    elif seg.dtype.kind not in "iu":
        raise FeatureError(sp, f"segmentation maps have dtype {seg.dtype}, expected float32 or integers")
    lo, hi = (int(seg.min()), int(seg.max())) if seg.size else (-1, -1)
    if lo < -1:
        raise FeatureError(sp, f"segmentation index {lo} is below -1 (the 'no mask' value)")
    if hi >= feats.shape[0]:
        raise FeatureError(sp, f"segmentation index {hi} exceeds the {feats.shape[0]} feature rows of {fp.name}")
    with np.errstate(over="ignore", invalid="ignore"):  # past float32 -> inf, signalling NaNs: checked below
        feats32 = np.ascontiguousarray(feats, dtype=np.float32)
    if not np.all(np.isfinite(feats32)):
        raise FeatureError(fp, "features hold NaN/inf values (or values past the float32 range)")
    return seg.astype(np.int32), feats32


def load_view(folder: str | Path, name: str, size: tuple[int, int] | None = None) -> ViewLanguage:
    """Load and validate one view.

    Args:
        folder: the ``language_features`` folder.
        name: the view's image name (no extension).
        size: expected (H, W) of the maps (the camera's image size), or None to skip that check.

    Raises:
        FeatureError: missing/corrupt files, wrong shapes, indices past the feature rows, a size
            that disagrees with the camera.
    """
    sp, fp = feature_paths(folder, name)
    seg, feats = _load(sp), _load(fp)
    seg32, feats32 = _validate(sp, fp, seg, feats, size)
    return ViewLanguage(seg=seg32, features=feats32, name=name)


class LanguageFeatures(Sequence):
    """A lazy sequence of :class:`ViewLanguage`: ``len()`` = views, ``[i]`` loads view i from disk."""

    def __init__(self, folder: Path, names: list[str], sizes: list[tuple[int, int]] | None):
        self.folder = folder
        self.names = names
        self.sizes = sizes

    def __len__(self) -> int:
        return len(self.names)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        i = range(len(self))[i]  # IndexError / negative indices as for a list
        return load_view(self.folder, self.names[i], None if self.sizes is None else self.sizes[i])

    def shapes(self, i: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """(maps shape, features shape) of view i, read from the .npy headers only."""
        sp, fp = feature_paths(self.folder, self.names[i])
        return tuple(_load(sp, mmap=True).shape), tuple(_load(fp, mmap=True).shape)

    def __repr__(self) -> str:
        return f"LanguageFeatures({str(self.folder)!r}, {len(self)} views)"


def list_feature_names(folder: str | Path) -> list[str]:
    """Sorted view names that have a ``_s.npy`` file in ``folder``."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FeatureError(folder, "language_features folder does not exist")
    return sorted(p.name[: -len("_s.npy")] for p in folder.glob("*_s.npy"))


def langsplat_stem(folder: Path, name: str) -> str:
    """``name``, or LangSplat's stem ``name.split('.')[0]`` when only that one's files exist.

    LangSplat names the files by the image name up to its FIRST dot (``frame-000000.color.jpg`` ->
    ``frame-000000_s.npy``), while camera names keep every dot but the extension's.
    """
    if "." not in name or feature_paths(folder, name)[0].is_file():
        return name
    stem = name.split(".")[0]
    return stem if feature_paths(folder, stem)[0].is_file() else name


def read_language_features(
    folder: str | Path, names: Sequence[str] | None = None, sizes: Sequence[tuple[int, int]] | None = None
) -> LanguageFeatures:
    """Open a LangSplat ``language_features`` folder.

    Args:
        folder: the folder holding ``<name>_s.npy`` and ``<name>_f.npy``.
        names: the views, in the order wanted (usually the cameras' names); None = every
            ``*_s.npy`` in the folder, sorted.
        sizes: optional expected (H, W) per view (same order as ``names``), checked on load.

    Returns:
        A lazy sequence of views. The existence of every file is checked now; contents on access.

    Raises:
        FeatureError: the folder or a view's file is missing; ``sizes`` has the wrong length.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FeatureError(folder, "language_features folder does not exist")
    names = list_feature_names(folder) if names is None else [langsplat_stem(folder, str(n)) for n in names]
    if sizes is not None:
        sizes = [(int(h), int(w)) for h, w in sizes]
        if len(sizes) != len(names):
            raise FeatureError(folder, f"{len(sizes)} expected sizes given for {len(names)} views")
    for n in names:
        for p in feature_paths(folder, n):
            if not p.is_file():
                raise FeatureError(p, f"file does not exist (language features of view {n!r})")
    return LanguageFeatures(folder, names, sizes)


def write_language_features(folder: str | Path, view: ViewLanguage) -> None:
    """Write one view as ``<name>_s.npy`` (float32, LangSplat's dtype) and ``<name>_f.npy`` (float32).

    Both files are replaced together or not at all.

    Raises:
        ValueError: the view has no name or indices past its feature rows.
    """
    if not view.name:
        raise ValueError("a ViewLanguage needs a name to be written")
    hi = int(view.seg.max()) if view.seg.size else -1
    if hi >= view.features.shape[0] or (view.seg.size and int(view.seg.min()) < -1):
        raise ValueError(f"view {view.name!r}: segmentation indices outside -1..{view.features.shape[0] - 1}")
    sp, fp = feature_paths(folder, view.name)
    seg = np.asarray(view.seg, dtype=np.float32)
    feats = np.asarray(view.features, dtype=np.float32)
    atomic_write_many({sp: lambda f: np.save(f, seg), fp: lambda f: np.save(f, feats)})
