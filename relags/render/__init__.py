"""Tile-based Gaussian rasteriser with 2D–3D tracing (paper eq. 3–4, ALGORITHMS.md §1).

``rasterize(scene, camera, ...)`` renders one view and returns only what was asked (colour,
dominant ids, per-Gaussian max weight, mask-code traces); ``max_contribution`` streams many views.
CPU path: numba; GPU path: torch (``device="cuda"``).
"""

from relags.render.raster import RasterResult, max_contribution, project, rasterize, sh_colors

__all__ = ["RasterResult", "max_contribution", "project", "rasterize", "sh_colors"]
