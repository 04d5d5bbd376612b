"""The ``relags`` command: one command, many subcommands.

Each module in :mod:`flows.commands` registers its subcommands with ``register(app)``. Bad input
(:class:`relags.errors.InputError`) becomes one line on stderr and exit code 2.
"""

from __future__ import annotations

import importlib
import logging
import pkgutil
import sys
from typing import Optional

import typer

from relags.errors import InputError

app = typer.Typer(
    name="relags",
    help="ReLaGS batch system: hierarchical language Gaussian scenes, 3D scene graphs, benchmarks.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _register_all() -> None:
    import flows.commands as pkg

    for mod in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"flows.commands.{mod.name}")
        if hasattr(module, "register"):
            module.register(app)


@app.callback()
def _console(
    verbose: bool = typer.Option(False, "-v", "--verbose", help="Show other libraries' INFO logs and progress bars too."),
    log_level: Optional[str] = typer.Option(None, "--log-level", help="Console log level for every library (DEBUG, INFO, WARNING...)."),
) -> None:
    """ReLaGS batch system: hierarchical language Gaussian scenes, 3D scene graphs, benchmarks."""
    from flows.logs import setup_console

    try:
        setup_console(verbose, log_level)
    except ValueError as e:
        from relags.errors import ConfigError

        raise ConfigError(None, f"--log-level: {e}") from None


_register_all()


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    from flows.logs import FORMAT

    logging.basicConfig(level=logging.WARNING, format=FORMAT)  # the --verbose callback refines it
    try:
        rc = app(args=argv, standalone_mode=False)
        if isinstance(rc, int) and rc:  # click returns (not raises) typer.Exit(code) without standalone mode
            return rc
    except InputError as e:
        print(f"relags: error: {e}", file=sys.stderr)
        return 2
    except typer.Exit as e:
        return int(e.exit_code or 0)
    except SystemExit as e:  # click's usage errors
        return int(e.code or 0) if isinstance(e.code, int) else 2
    except Exception as e:  # click.ClickException and friends
        import click

        if isinstance(e, click.exceptions.Abort):
            return 130
        if isinstance(e, click.ClickException):
            e.show()
            return 2
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
