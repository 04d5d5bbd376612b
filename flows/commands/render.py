"""``relags render``: rasterise one view of a Gaussian PLY to a PNG (colour, dominant ids or weights)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

MODES = ("color", "ids", "weight")


def _id_palette(ids):
    """(H, W) int32 ids -> (H, W, 3) uint8, a fixed pseudo-random colour per id, black for −1."""
    import numpy as np

    h = (ids.astype(np.int64) * 2654435761) & 0xFFFFFF
    rgb = np.stack([(h >> 16) & 255, (h >> 8) & 255, h & 255], -1).astype(np.uint8)
    rgb[ids < 0] = 0
    return rgb


def register(app: typer.Typer) -> None:
    @app.command("render")
    def render(
        ply: Path = typer.Argument(..., help="Gaussian PLY (INRIA 3DGS / 2DGS layout), or a scene output folder (holds gaussians.parquet)."),
        cameras: Optional[Path] = typer.Option(None, "--cameras", help="cameras.json, COLMAP sparse/0 or transforms.json (a PLY needs it; a scene output folder names its own)."),
        view: int = typer.Option(0, "--view", help="Index of the camera to render."),
        out: Path = typer.Option(..., "--out", help="Output PNG."),
        mode: str = typer.Option("color", "--mode", help="color | ids (dominant Gaussian) | weight (its w)."),
        device: str = typer.Option("cpu", "--device", help="cpu (numba) or cuda (torch)."),
        color_by: Optional[str] = typer.Option(None, "--color-by", help="Scene output folders only: rgb, level1..level3, levels or query:TEXT (query:s|p|o for a triplet); default levels."),
        vocab: Optional[Path] = typer.Option(None, "--vocab", help="Scene output folders only: class names, one per line, to name matched clusters."),
        width: int = typer.Option(0, "--width", help="Scene output folders only: render at most this wide (0: the camera's size)."),
    ) -> None:
        """Render one view and write it as a PNG (a scene output folder: coloured by level or by a query)."""
        from flows.commands.viz import is_scene_output, render_scene_output

        if is_scene_output(ply):
            typer.echo(f"wrote {render_scene_output(ply, view, color_by or 'levels', out, vocab, width, device)}")
            return
        import numpy as np
        from PIL import Image

        from relags.errors import CameraError, InputError
        from relags.io import read_cameras, read_gaussians
        from relags.render import rasterize

        if cameras is None:
            raise InputError(ply, "--cameras is required to render a PLY (or give a scene output folder)")
        if mode not in MODES:
            raise InputError(None, f"--mode must be one of {', '.join(MODES)}, got {mode!r}")
        scene = read_gaussians(ply)
        cams = read_cameras(cameras)
        if not 0 <= view < len(cams):
            raise CameraError(cameras, f"--view {view} is out of range: the file has {len(cams)} cameras")
        res = rasterize(scene, cams[view], color=mode == "color", dominant=mode != "color", device=device)
        if mode == "color":
            img = (np.clip(res.color, 0.0, 1.0) * 255 + 0.5).astype(np.uint8)
        elif mode == "ids":
            img = _id_palette(res.dominant_id)
        else:
            img = (np.clip(res.dominant_weight, 0.0, 1.0) * 255 + 0.5).astype(np.uint8)
        out.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(img).save(out)
        typer.echo(f"wrote {out} ({cams[view].width}x{cams[view].height}, view {view} '{cams[view].name}', {mode})")
