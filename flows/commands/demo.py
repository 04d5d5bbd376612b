"""``relags demo``: the small synthetic set, the benchmark with the ablation variants, the report.

This is what ``make demo`` runs. The dataset is synthesised once (when ``ROOT/manifest.yaml`` is
missing); the benchmark's artifacts are cached, so a second demo only redraws the report.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from flows.commands._common import INPROC_HELP, WORKERS_HELP

DEFAULT_OUT = Path("demo_out")
DEMO_OUTLIER_SHARE = 0.05
"""Outlier object masks in the demo's scenes (issue 17: with 24 views ROFA at τ_lang = 3 rejects a
cluster's outlier views only while they are rare, under about 1 in 10; docs/status.md #17)."""


def register(app: typer.Typer) -> None:
    @app.command("demo")
    def demo(
        out: Path = typer.Option(DEFAULT_OUT, "--out", help="Output root (the dataset goes to OUT/data unless --root)."),
        root: Optional[Path] = typer.Option(None, "--root", help="Synthetic dataset folder (default OUT/data)."),
        scenes: int = typer.Option(2, "--scenes", help="Scenes to synthesise when the dataset is absent."),
        size: str = typer.Option("demo", "--size", help="Synthetic size when synthesising: tiny, demo, small, medium, large."),
        outlier_share: float = typer.Option(DEMO_OUTLIER_SHARE, "--outlier-share", help="Share of outlier object masks when synthesising."),
        seed: int = typer.Option(1, "--seed", help="Synthetic seed (default 1: rooms the shipped graph model was not trained on; it saw seeds 0, 2 and 3)."),
        variants: str = typer.Option("ablations", "--variants", help="Variants or groups (flows/variants.yaml)."),
        workers: Optional[int] = typer.Option(None, "--workers", help=WORKERS_HELP),
        in_process: bool = typer.Option(False, "--in-process", help=INPROC_HELP),
        progress: bool = typer.Option(True, "--progress/--no-progress", help="Show the progress bar."),
    ) -> None:
        """Synthesise a small dataset if absent, benchmark it with the ablations, print the report path."""
        from flows.benchmark import run_plan
        from flows.collect import summary_line
        from flows.plan import build_plan
        from flows.variants import resolve_variants
        from relags.report.cache import write_report_cached

        root = root or out / "data"
        if not (root / "manifest.yaml").is_file():
            from relags.synth.synthetic import generate_dataset

            typer.echo(f"synthesising {scenes} {size} scenes into {root} ...")
            generate_dataset(root, n_scenes=scenes, size=size, seed=seed, outlier_share=outlier_share)
        plan = build_plan("synthetic", root, out, None, resolve_variants([v for v in variants.split(",") if v]), run_id="demo")
        summary = run_plan(plan, workers=workers, in_process=in_process, show_progress=progress, echo=typer.echo)
        typer.echo(summary_line(summary))
        html, redrawn = write_report_cached(summary.run_dir)
        typer.echo(f"report: {html}" + ("" if redrawn else " (current, not redrawn)"))
        if summary.n_failed:
            raise typer.Exit(1)
