"""The ``rocksight`` command. Each command lives in its own module and registers
itself on ``app`` (or a sub-app); heavy imports stay inside the commands so
``--help`` is instant."""

from __future__ import annotations

import sys

import typer

from rocksight.errors import InputError, RocksightError

app = typer.Typer(
    name="rocksight",
    help="Perception for field rock-sampling robots: which of these things is rock, "
    "where on it to strike, and with what arm pose.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
simulate_app = typer.Typer(help="Make simulated field data with ground truth.", no_args_is_help=True)
evaluate_app = typer.Typer(help="Score results against ground truth; rerun the paper's experiments.", no_args_is_help=True)
app.add_typer(simulate_app, name="simulate")
app.add_typer(evaluate_app, name="evaluate")


def fail(message: str) -> None:
    """Print one line on stderr and exit 2 (bad input or arguments)."""
    raise InputError(message)


def main(argv: list[str] | None = None) -> int:
    """Entry point: runs the app, turns errors into one line and an exit code."""
    # Each command module registers itself on import.
    from rocksight.cli import commands  # noqa: F401

    try:
        # Standalone mode: usage errors print and exit 2 the usual way.
        app(args=argv, prog_name="rocksight")
    except SystemExit as exc:
        code = exc.code
        return code if isinstance(code, int) else (0 if code is None else 1)
    except InputError as exc:
        print(f"rocksight: error: {exc}", file=sys.stderr)
        return 2
    except RocksightError as exc:
        print(f"rocksight: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("rocksight: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # internal error: one line, exit 1; ROCKSIGHT_DEBUG=1 shows the traceback
        import os

        if os.environ.get("ROCKSIGHT_DEBUG"):
            raise
        print(f"rocksight: internal error: {type(exc).__name__}: {exc} (set ROCKSIGHT_DEBUG=1 for the traceback)",
              file=sys.stderr)
        return 1
    return 0


def _entry() -> None:
    sys.exit(main())
