"""The swarmbus command line: one verb a job. Every module of this package adds its verbs via ``register``.

Conventions every verb keeps (docs/cli.md): results on stdout, progress and errors on stderr; ``--json`` prints
the results as one JSON document instead of tables; the exit code is one of :data:`EXIT_CODES`.
"""

from __future__ import annotations

import time

#: When the command started, for start-up figures (`swarmbus up` reports nodes ready relative to it).
STARTED = time.monotonic()

import importlib  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import pkgutil  # noqa: E402
import sys  # noqa: E402
import traceback  # noqa: E402

import typer  # noqa: E402
from rich.console import Console  # noqa: E402
from rich.markup import escape  # noqa: E402

from swarmbus import __version__  # noqa: E402
from swarmbus.contract.errors import SwarmbusError  # noqa: E402

#: Exit codes of every command: the run or check did its job / it ran and failed (a node crashed, a check
#: failed, a node is missing, no path was found) / bad usage or input (nothing ran) / interrupted (Ctrl-C).
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
EXIT_CODES = {EXIT_OK: "ok", EXIT_FAILED: "run or check failed", EXIT_USAGE: "usage or input error",
              EXIT_INTERRUPTED: "interrupted"}

# Help texts are shown as written (rich_markup_mode=None): rich markup would eat bracketed words such as
# "[hosts.NAME]". add_completion gives --install-completion and --show-completion (bash, zsh, fish, PowerShell).
app = typer.Typer(name="swarmbus", no_args_is_help=True, add_completion=True, pretty_exceptions_enable=False,
                  rich_markup_mode=None,
                  help="Automatic navigation of magnetic microrobot swarms: plugins over Zenoh, runs in MCAP.")
state = {"debug": False}
err_console = Console(stderr=True)


def _print_version(value: bool) -> None:
    if value:
        typer.echo(f"swarmbus {__version__}")
        raise typer.Exit(EXIT_OK)


@app.callback()
def _root(debug: bool = typer.Option(False, "--debug", help="Show tracebacks of errors."),
          version: bool = typer.Option(False, "--version", is_eager=True, callback=_print_version,
                                       help="Print the version of swarmbus and exit.")) -> None:
    state["debug"] = debug


def print_json(data: object) -> None:
    """Print ``data`` on stdout as strict JSON (what ``--json`` of every command prints): NaN and infinite
    numbers become null, paths and other objects their text."""
    typer.echo(json.dumps(_plain(data), indent=2, allow_nan=False))


def _plain(value: object) -> object:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple | set):
        return [_plain(v) for v in value]
    if value is None or isinstance(value, bool | int | str):
        return value
    if hasattr(value, "item"):  # numpy scalars
        return _plain(value.item())  # type: ignore[union-attr]
    return str(value)


def _register_all() -> None:
    for mod in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{__name__}.{mod.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(app)


def fail(message: str, code: int = 2) -> typer.Exit:
    """Print a one-paragraph error and return the Exit to raise."""
    err_console.print(f"[bold red]error:[/bold red] {escape(message)}", highlight=False, soft_wrap=True)
    return typer.Exit(code)


def main() -> None:
    """Console entry point: user errors become one paragraph and exit 2; tracebacks only with --debug."""
    state["debug"] = "--debug" in sys.argv
    try:
        _register_all()
        code = app(standalone_mode=False)  # click returns typer.Exit's code instead of exiting
        if isinstance(code, int) and code:
            raise SystemExit(code)
    except SwarmbusError as exc:
        if state["debug"]:
            traceback.print_exc()
        raise SystemExit(fail(str(exc)).exit_code) from None
    except typer.Exit as exc:
        raise SystemExit(exc.exit_code) from None
    except (typer.Abort, KeyboardInterrupt):  # Ctrl-C before a command took over SIGINT
        err_console.print("interrupted", highlight=False)
        raise SystemExit(EXIT_INTERRUPTED) from None
    except Exception as exc:  # usage errors (typer bundles its own click) and anything unexpected
        show = getattr(exc, "show", None)
        code = getattr(exc, "exit_code", None)
        if callable(show) and isinstance(code, int):
            show()
            raise SystemExit(code) from None
        if state["debug"]:
            raise
        err_console.print(f"[bold red]error:[/bold red] unexpected {type(exc).__name__}: {exc}. "
                          f"Run again with --debug for the traceback.", highlight=False)
        raise SystemExit(EXIT_FAILED) from None
