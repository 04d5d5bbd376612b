"""Maximum Weight Pruning (paper §3.2, ALGORITHMS.md §2).

ω_i = max over views and pixels of the blending weight w_i; keep Gaussian i iff ω_i > τ_contrib
(strict). The kept indices refer to the INPUT scene, so every later output maps back to its PLY.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from relags.config import PruneConfig
from relags.render import max_contribution
from relags.scene import Camera, GaussianScene

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class PruneResult:
    """Outcome of MWP.

    Attributes:
        kept: (K,) int64 sorted indices into the input scene of the Gaussians kept.
        max_weight: (N,) float32 ω, the max blending weight over all views (computed also when
            pruning is disabled, so the ablation can report it).
    """

    kept: np.ndarray
    max_weight: np.ndarray


def prune_gaussians(
    scene: GaussianScene,
    cameras: Sequence[Camera],
    cfg: PruneConfig = PruneConfig(),
    *,
    device: str = "cpu",
    near: float = 0.2,
    progress: bool = False,
) -> PruneResult:
    """Keep the Gaussians whose max weight over ``cameras`` exceeds ``cfg.tau_contrib``.

    Args:
        scene: N Gaussians.
        cameras: the training views (streamed one at a time).
        cfg: ``enabled`` (False keeps every Gaussian) and ``tau_contrib`` (strict threshold).
        device: rasteriser device ("cpu" numba, "cuda" torch).
        near: culling depth (RenderConfig.near).
        progress: show a progress bar over the views.

    Returns:
        :class:`PruneResult` with the sorted kept indices and ω.
    """
    omega = max_contribution(scene, cameras, progress=progress, device=device, near=near)
    if cfg.enabled:
        kept = np.flatnonzero(omega > cfg.tau_contrib).astype(np.int64)
    else:
        kept = np.arange(scene.n, dtype=np.int64)
    log.info("MWP: kept %d of %d Gaussians (tau %.3g, %d views)", kept.size, scene.n, cfg.tau_contrib, len(cameras))
    return PruneResult(kept=kept, max_weight=omega)
