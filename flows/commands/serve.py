"""``relags serve FILE``: Prefect deployments with cron schedules, served until interrupted."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    @app.command("serve")
    def serve(
        schedule: Path = typer.Argument(..., help="YAML with a 'deployments' list (see flows/schedule.py)."),
        dry_run: bool = typer.Option(False, "--dry-run", help="Build and list the deployments, serve nothing."),
    ) -> None:
        """Serve scheduled benchmark/annotate runs (one Prefect deployment per entry)."""
        from flows.runner import ensure_api_server, prefect_environment
        from flows.schedule import build_deployments

        prefect_environment()
        deployments = build_deployments(schedule)
        for d in deployments:
            cron = ", ".join(str(s.schedule.cron) for s in d.schedules)
            typer.echo(f"{d.name}: cron {cron} -> {d.parameters['kind']} {d.parameters['dataset']} {d.parameters['root']}")
        if dry_run:
            return
        from prefect import serve as prefect_serve

        typer.echo(f"Prefect API: {ensure_api_server()}")
        prefect_serve(*deployments)
