"""A view coloured by cluster at each hierarchy level, beside the RGB render.

One rasterisation per view gives the colour and the dominant Gaussian of every pixel (the one of
largest blending weight); a pixel's cluster at level l is its dominant Gaussian's level-l label,
and pixels without a dominant Gaussian, or whose Gaussian is unlabelled (pruned), are background.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from jaxtyping import Float, Int, UInt8
from matplotlib.figure import Figure

from relags.scene import Camera, GaussianScene
from relags.viz.colors import BACKGROUND, colorize


@dataclass(frozen=True, eq=False)
class ViewRender:
    """One rendered view.

    Attributes:
        rgb: (H, W, 3) uint8 colour render.
        dominant: (H, W) int32 dominant Gaussian per pixel (−1 = none).
        alpha: (H, W) float32 accumulated opacity.
        name: the camera's name.
    """

    rgb: np.ndarray
    dominant: np.ndarray
    alpha: np.ndarray
    name: str = ""


def to_uint8(color: Float[np.ndarray, "H W 3"]) -> UInt8[np.ndarray, "H W 3"]:
    """(H, W, 3) float colour in [0, 1] → uint8 (rounded, clipped)."""
    return np.clip(np.round(np.asarray(color, np.float64) * 255.0), 0, 255).astype(np.uint8)


def render_view(
    scene: GaussianScene,
    camera: Camera,
    *,
    device: str = "cpu",
    near: float = 0.2,
    background: Sequence[float] = (0.0, 0.0, 0.0),
) -> ViewRender:
    """Rasterise one view with colour and dominant ids (one pass)."""
    from relags.render import rasterize

    r = rasterize(scene, camera, color=True, dominant=True, background=background, device=device, near=near)
    return ViewRender(to_uint8(r.color), np.asarray(r.dominant_id, np.int32), np.asarray(r.alpha), camera.name)


def cluster_map(dominant: Int[np.ndarray, "H W"], labels: Int[np.ndarray, "N"]) -> Int[np.ndarray, "H W"]:
    """Per-pixel cluster ids.

    Args:
        dominant: (H, W) int dominant Gaussian ids (−1 = none).
        labels: (N,) int cluster id of every Gaussian at one level (−1 = unlabelled).

    Returns:
        (H, W) int32 cluster ids, −1 where there is no dominant Gaussian or it is unlabelled.
    """
    labels = np.asarray(labels, np.int32)
    padded = np.append(labels, np.int32(-1))  # index −1 → the appended −1
    d = np.asarray(dominant)
    if d.size and int(d.max()) >= labels.shape[0]:
        raise ValueError(f"dominant id {int(d.max())} out of range for {labels.shape[0]} labels")
    return padded[d]


def level_images(view: ViewRender, labels: Int[np.ndarray, "L N"], background=BACKGROUND) -> list[np.ndarray]:
    """(L, N) labels → L images (H, W, 3) uint8 coloured by the stable cluster palette."""
    labels = np.asarray(labels)
    if labels.ndim != 2:
        raise ValueError(f"expected labels (L, N), got {labels.shape}")
    return [colorize(cluster_map(view.dominant, lab), background=background) for lab in labels]


def level_panel(view: ViewRender, labels: np.ndarray, gap: int = 4) -> np.ndarray:
    """The RGB render and every level side by side, separated by ``gap`` white columns.

    Returns:
        (H, (L + 1)·W + L·gap, 3) uint8.
    """
    tiles = [view.rgb, *level_images(view, labels)]
    h = view.rgb.shape[0]
    sep = np.full((h, gap, 3), 255, np.uint8)
    out = [tiles[0]]
    for t in tiles[1:]:
        out += [sep, t]
    return np.concatenate(out, axis=1)


def level_figure(view: ViewRender, labels: np.ndarray, width_in: float = 3.0) -> Figure:
    """A figure with the RGB render and one panel per level, titled with the cluster counts."""
    labels = np.asarray(labels)
    imgs = [view.rgb, *level_images(view, labels)]
    h, w = view.rgb.shape[:2]
    fig = Figure(figsize=(width_in * len(imgs), width_in * h / w + 0.5))
    axes = fig.subplots(1, len(imgs), squeeze=False)[0]
    for i, (ax, img) in enumerate(zip(axes, imgs)):
        ax.imshow(img, interpolation="nearest")
        ax.set_axis_off()
        if i == 0:
            ax.set_title(f"RGB {view.name}".strip(), fontsize=9)
        else:
            m = cluster_map(view.dominant, labels[i - 1])
            ax.set_title(f"level {i}: {len(np.unique(m[m >= 0]))} clusters in view", fontsize=9)
    fig.tight_layout()
    return fig
