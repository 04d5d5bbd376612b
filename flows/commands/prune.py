"""``relags prune``: Maximum Weight Pruning of a Gaussian PLY over its training views."""

from __future__ import annotations

import time
from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    @app.command("prune")
    def prune(
        ply: Path = typer.Argument(..., help="Gaussian PLY (INRIA 3DGS / 2DGS layout)."),
        cameras: Path = typer.Option(..., "--cameras", help="cameras.json, COLMAP sparse/0 or transforms.json."),
        out: Path = typer.Option(..., "--out", help="Pruned PLY to write."),
        tau: float = typer.Option(5e-4, "--tau", help="Keep Gaussians whose max weight over all views is > tau."),
        device: str = typer.Option("cpu", "--device", help="cpu (numba) or cuda (torch)."),
        progress: bool = typer.Option(True, "--progress/--no-progress", help="Progress bar over the views."),
    ) -> None:
        """Keep the Gaussians whose max blending weight over the views exceeds tau; print kept/total."""
        from relags.config import PruneConfig
        from relags.io import read_cameras, read_gaussians, write_gaussians
        from relags.prune import prune_gaussians

        scene = read_gaussians(ply)
        cams = read_cameras(cameras)
        t0 = time.perf_counter()
        res = prune_gaussians(scene, cams, PruneConfig(tau_contrib=tau), device=device, progress=progress)
        elapsed = time.perf_counter() - t0
        write_gaussians(scene.subset(res.kept), out)
        share = res.kept.size / max(scene.n, 1)
        typer.echo(f"kept {res.kept.size}/{scene.n} ({100 * share:.1f} %) over {len(cams)} views "
                   f"in {elapsed:.2f} s (tau {tau:g}) -> {out}")  # fmt: skip
