"""The data model: Gaussian scenes, cameras and per-view language features.

All three are frozen dataclasses whose shapes are validated on construction. Arrays are stored as
given (no copies) but must not be mutated by callers. Symbols: N Gaussians, K SH coefficients per
channel ((degree + 1)²), H×W image, D feature dimension.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Mapping

import numpy as np

SH_C0 = 0.28209479177387814
"""Degree-0 real spherical-harmonic constant: base colour = 0.5 + SH_C0 · f_dc."""


def _check(cond: bool, msg: str) -> None:
    if not cond:
        raise ValueError(msg)


def _shape(a: np.ndarray) -> str:
    return str(tuple(int(s) for s in a.shape))  # "(5,)" for one axis, like numpy


@dataclass(frozen=True, eq=False)
class GaussianScene:
    """A Gaussian-splatting scene with ACTIVATED parameters.

    Attributes:
        means: (N, 3) float32 centres in world coordinates.
        scales: (N, 3) float32 for 3DGS, (N, 2) for 2DGS; activated (exp of the stored log scale).
        quats: (N, 4) float32 unit quaternions, order (w, x, y, z).
        opacities: (N,) float32 in [0, 1] (sigmoid of the stored logit).
        sh: (N, K, 3) float32 SH coefficients, K = (degree + 1)², coefficient 0 = f_dc.
        kind: ``"3dgs"`` or ``"2dgs"`` (surfels).
        normals: optional (N, 3) float32 normals as stored in the PLY (``nx ny nz``).
        extra: other per-Gaussian PLY properties, name -> (N,) array, preserved on write.
    """

    means: np.ndarray
    scales: np.ndarray
    quats: np.ndarray
    opacities: np.ndarray
    sh: np.ndarray
    kind: Literal["3dgs", "2dgs"] = "3dgs"
    normals: np.ndarray | None = None
    extra: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _check(self.kind in ("3dgs", "2dgs"), f"kind must be '3dgs' or '2dgs', got {self.kind!r}")
        m = self.means
        _check(m.ndim == 2 and m.shape[1] == 3, f"expected means (N, 3), got {_shape(m)}")
        n = m.shape[0]
        ns = 3 if self.kind == "3dgs" else 2
        _check(self.scales.shape == (n, ns), f"expected scales ({n}, {ns}) for {self.kind}, got {_shape(self.scales)}")
        _check(self.quats.shape == (n, 4), f"expected quats ({n}, 4), got {_shape(self.quats)}")
        _check(self.opacities.shape == (n,), f"expected opacities ({n},), got {_shape(self.opacities)}")
        sh = self.sh
        _check(sh.ndim == 3 and sh.shape[0] == n and sh.shape[2] == 3, f"expected sh ({n}, K, 3), got {_shape(sh)}")
        _check(sh.shape[1] in (1, 4, 9, 16), f"SH coefficient count must be 1, 4, 9 or 16, got {sh.shape[1]}")
        if self.normals is not None:
            _check(self.normals.shape == (n, 3), f"expected normals ({n}, 3), got {_shape(self.normals)}")
        for k, v in self.extra.items():
            _check(np.shape(v) == (n,), f"expected extra property {k!r} ({n},), got {np.shape(v)}")

    @property
    def n(self) -> int:
        """Number of Gaussians N."""
        return int(self.means.shape[0])

    def __len__(self) -> int:
        return self.n

    @property
    def sh_degree(self) -> int:
        """SH degree 0..3."""
        return int(round(np.sqrt(self.sh.shape[1]))) - 1

    @property
    def base_colors(self) -> np.ndarray:
        """(N, 3) float32 degree-0 colour 0.5 + SH_C0 · f_dc, clamped to [0, 1]."""
        return np.clip(0.5 + SH_C0 * self.sh[:, 0, :], 0.0, 1.0).astype(np.float32)

    def subset(self, index: np.ndarray) -> "GaussianScene":
        """The scene restricted to ``index`` (an (M,) integer array or an (N,) bool mask)."""
        idx = np.asarray(index)
        return GaussianScene(
            means=self.means[idx],
            scales=self.scales[idx],
            quats=self.quats[idx],
            opacities=self.opacities[idx],
            sh=self.sh[idx],
            kind=self.kind,
            normals=None if self.normals is None else self.normals[idx],
            extra={k: np.asarray(v)[idx] for k, v in self.extra.items()},
        )


@dataclass(frozen=True, eq=False)
class Camera:
    """A pinhole camera, OpenCV convention (x right, y down, z forward).

    Attributes:
        viewmat: (4, 4) float64 world-to-camera transform.
        K: (3, 3) float64 intrinsics; pixel centres sit at (u + 0.5, v + 0.5) in K's coordinates.
        width: image width in pixels.
        height: image height in pixels.
        name: image name without extension (keys the language-feature and image files).
    """

    viewmat: np.ndarray
    K: np.ndarray
    width: int
    height: int
    name: str = ""

    def __post_init__(self) -> None:
        _check(np.shape(self.viewmat) == (4, 4), f"expected viewmat (4, 4), got {np.shape(self.viewmat)}")
        _check(np.shape(self.K) == (3, 3), f"expected K (3, 3), got {np.shape(self.K)}")
        _check(int(self.width) > 0 and int(self.height) > 0, f"image size must be positive, got {self.width}x{self.height}")
        _check(bool(np.all(np.isfinite(self.viewmat))) and bool(np.all(np.isfinite(self.K))), "camera has non-finite values")

    @property
    def R(self) -> np.ndarray:
        """(3, 3) world-to-camera rotation."""
        return np.asarray(self.viewmat)[:3, :3]

    @property
    def t(self) -> np.ndarray:
        """(3,) world-to-camera translation."""
        return np.asarray(self.viewmat)[:3, 3]

    @property
    def center(self) -> np.ndarray:
        """(3,) camera centre in world coordinates."""
        return -self.R.T @ self.t

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])


LANGSPLAT_LEVELS = ("default", "s", "m", "l")
"""Level order of LangSplat's ``_s.npy`` maps. ReLaGS uses s, m, l for its three hierarchy levels."""


@dataclass(frozen=True, eq=False)
class ViewLanguage:
    """One view's multi-level segmentation and mask features (LangSplat layout).

    Attributes:
        seg: (4, H, W) int32 maps in level order default, s, m, l; −1 = no mask, other values are
            GLOBAL row indices into ``features`` (level j's indices are offset by the mask counts of
            earlier levels).
        features: (ΣK, D) float32 L2-normalised mask features.
        name: the view's image name.
    """

    seg: np.ndarray
    features: np.ndarray
    name: str = ""

    def __post_init__(self) -> None:
        s, f = self.seg, self.features
        _check(s.ndim == 3 and s.shape[0] == 4, f"expected seg (4, H, W), got {_shape(s)}")
        _check(f.ndim == 2, f"expected features (M, D), got {_shape(f)}")

    @property
    def height(self) -> int:
        return int(self.seg.shape[1])

    @property
    def width(self) -> int:
        return int(self.seg.shape[2])

    def level(self, level: int | str) -> tuple[np.ndarray, np.ndarray]:
        """Local masks of one level.

        Args:
            level: index into ``LANGSPLAT_LEVELS`` (0 = default, 1 = s, 2 = m, 3 = l) or its name.

        Returns:
            (H, W) int32 map of local mask ids 0..K_l−1 (−1 = none) and the (K_l, D) feature rows.
        """
        j = LANGSPLAT_LEVELS.index(level) if isinstance(level, str) else int(level)
        m = self.seg[j]
        valid = m >= 0
        if not valid.any():
            return np.full(m.shape, -1, np.int32), self.features[:0]
        lo, hi = int(m[valid].min()), int(m[valid].max())
        local = np.where(valid, m - lo, -1).astype(np.int32)
        return local, self.features[lo : hi + 1]
