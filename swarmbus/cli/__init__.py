"""The swarmbus command line: one verb a job. Every module of this package adds its verbs via ``register``."""

from __future__ import annotations

import time

#: When the command started, for start-up figures (`swarmbus up` reports nodes ready relative to it).
STARTED = time.monotonic()

import importlib  # noqa: E402
import pkgutil  # noqa: E402
import sys  # noqa: E402
import traceback  # noqa: E402

import typer  # noqa: E402
from rich.console import Console  # noqa: E402
from rich.markup import escape  # noqa: E402

from swarmbus.contract.errors import SwarmbusError  # noqa: E402

app = typer.Typer(name="swarmbus", no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False,
                  help="Automatic navigation of magnetic microrobot swarms: plugins over Zenoh, runs in MCAP.")
state = {"debug": False}
err_console = Console(stderr=True)


@app.callback()
def _root(debug: bool = typer.Option(False, "--debug", help="Show tracebacks of errors.")) -> None:
    state["debug"] = debug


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
    _register_all()
    state["debug"] = "--debug" in sys.argv
    try:
        code = app(standalone_mode=False)  # click returns typer.Exit's code instead of exiting
        if isinstance(code, int) and code:
            raise SystemExit(code)
    except SwarmbusError as exc:
        if state["debug"]:
            traceback.print_exc()
        raise SystemExit(fail(str(exc)).exit_code) from None
    except typer.Exit as exc:
        raise SystemExit(exc.exit_code) from None
    except typer.Abort:
        raise SystemExit(130) from None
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
        raise SystemExit(1) from None
