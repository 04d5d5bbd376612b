"""``relags hierarchy``: pruning, THGS hierarchy and ROFA lifting of one scene folder.

Reads a scene folder in any layout of :mod:`relags.datasets.layout` (the synthetic one:
``model/point_cloud/iteration_30000/point_cloud.ply``, ``model/cameras.json``,
``source/language_features``) and runs the ``load``, ``prune``, ``hierarchy`` and ``lift`` stages
through the stage runner of ``relags process`` (:data:`relags.pipeline.HIERARCHY_STAGES`): the
outputs are cached by stage key and recorded in ``manifest.json``, so a second call with the same
inputs and config recomputes nothing. It writes ``gaussians.parquet`` and ``clusters.parquet`` (the
schemas of :mod:`relags.artifacts`; the box columns are left to the graph stage), ``timings.parquet``,
the resolved ``config.yaml`` and one coloured PLY per level of the kept Gaussians for viewers
(:func:`relags.viz.export.export_levels_ply`, the one cluster palette).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import typer

from flows.commands._common import CONFIG_HELP, SET_HELP, resolve_config


def register(app: typer.Typer) -> None:
    @app.command("hierarchy")
    def hierarchy(
        scene_dir: Path = typer.Argument(..., help="Scene folder (model/ and source/ as written by `relags synth`)."),
        out: Path = typer.Option(..., "--out", help="Output folder for gaussians.parquet, clusters.parquet, PLYs."),
        config: Optional[Path] = typer.Option(None, "--config", help=CONFIG_HELP),
        sets: Optional[list[str]] = typer.Option(None, "--set", help=SET_HELP),
        plys: bool = typer.Option(True, "--ply/--no-ply", help="Write a coloured PLY per level."),
        force: bool = typer.Option(False, "--force", help="Recompute stages whose outputs are current."),
    ) -> None:
        """Prune, build the 3-level hierarchy and lift language features; print a summary.

        Cached and resumable like ``relags process`` (same stage keys, manifest and lock).
        """
        from flows.scenes import scene_inputs
        from relags.datasets.layout import LANGUAGE, find_first
        from relags.lock import output_lock
        from relags.pipeline import HIERARCHY_STAGES, process_scene
        from relags.scene_output import load_scene_output
        from relags.viz.export import export_levels_ply

        cfg = resolve_config(config, sets)
        inputs = scene_inputs(scene_dir)
        find_first(scene_dir, LANGUAGE, "language features")  # required here: refuse before pruning
        with output_lock(out, lambda: (out,)):
            res = process_scene(inputs, cfg, out, force=force, stages=HIERARCHY_STAGES)
            so = load_scene_output(out)
            keep = np.flatnonzero(so.labels[0] >= 0)
            if plys:  # the kept Gaussians coloured by cluster, the palette of relags viewer-export
                export_levels_ply(so.scene.subset(keep), so.labels[:, keep], out)
        sizes = "/".join(str(s.size) for s in so.sizes)
        done = [f"{r.stage} {r.seconds:.1f} s" if r.action == "ran" else f"{r.stage} {r.action}" for r in res.records[1:]]
        secs = ", ".join(done)
        typer.echo(f"kept {keep.size}/{so.labels.shape[1]} Gaussians; clusters per level {sizes}; {secs} -> {out}")
