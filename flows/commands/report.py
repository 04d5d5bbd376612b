"""``relags report RUN_DIR``: tables (Markdown, CSV) and one self-contained HTML page."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    @app.command("report")
    def report(run_dir: Path = typer.Argument(..., help="A run folder: OUT/runs/<run_id> (from relags benchmark).")) -> None:
        """Write benchmark.md, benchmark.html, tables/*.csv and plots/*.png into RUN_DIR."""
        from relags.report import write_report

        typer.echo(write_report(run_dir))
