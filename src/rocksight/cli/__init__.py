"""The ``rocksight`` command. Each command lives in its own module and registers
itself on ``app`` (or a sub-app); heavy imports stay inside the commands so
``--help`` is instant."""

from __future__ import annotations

import sys

from rocksight.errors import InputError, RocksightError

_APPS: dict = {}


def _build_apps() -> dict:
    """The typer app and its sub-apps, made on first use (``rocksight.cli.direct`` runs plain calls without them)."""
    if not _APPS:
        import typer

        app = typer.Typer(
            name="rocksight",
            help="Perception for field rock-sampling robots: which of these things is rock, "
            "where on it to strike, and with what arm pose.",
            no_args_is_help=True,
            add_completion=False,
            pretty_exceptions_enable=False,
        )
        simulate_app = typer.Typer(help="Make simulated field data with ground truth.", no_args_is_help=True)
        evaluate_app = typer.Typer(help="Score results against ground truth; rerun the paper's experiments.",
                                   no_args_is_help=True)
        app.add_typer(simulate_app, name="simulate")
        app.add_typer(evaluate_app, name="evaluate")
        _APPS.update(app=app, simulate_app=simulate_app, evaluate_app=evaluate_app)
    return _APPS


def __getattr__(name: str):
    # ``from rocksight.cli import app`` (each command module registers itself on it) builds the apps
    if name in ("app", "simulate_app", "evaluate_app"):
        return _build_apps()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# The modules whose import registers each top-level command or sub-app (``evaluate table2`` lives in
# pose.py). ``rocksight segment ...`` imports and builds the segment command alone: typer turns every
# registered command into a click command (and each of its parameters into a pydantic adapter) on every
# call, whichever one runs. A name not listed here (``--help``, a typo, a new command) registers them all.
COMMAND_MODULES = {
    "config": ("config_cmd",),
    "demo": ("demo",),
    "evaluate": ("evaluate", "pose"),
    "map": ("map",),
    "pose": ("pose",),
    "run": ("run",),
    "segment": ("segment",),
    "simulate": ("simulate",),
}


def _register_commands(argv: list[str]) -> None:
    """Import the command module(s) that ``argv`` asks for (each registers itself on import); all of them otherwise."""
    import importlib

    modules = COMMAND_MODULES.get(argv[0]) if argv else None
    if modules is None:
        importlib.import_module("rocksight.cli.commands")
        return
    for name in modules:
        importlib.import_module(f"rocksight.cli.{name}")


def fail(message: str) -> None:
    """Print one line on stderr and exit 2 (bad input or arguments)."""
    raise InputError(message)


# Commands whose numpy work is many small LAPACK calls (the segmenter's per-cluster plane fits): a BLAS
# thread pool only adds wake-ups and spinning to them (``rocksight segment`` on a 113k-point scene: about
# 0.15 s CPU, the same labels and clusters), so they run with one BLAS thread unless the user set one.
SINGLE_BLAS_THREAD = ("segment",)
_BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _single_blas_thread(args: list[str]) -> None:
    """One BLAS thread for the commands of :data:`SINGLE_BLAS_THREAD`, read when numpy loads: before it only."""
    import os

    if args[:1] and args[0] in SINGLE_BLAS_THREAD and "numpy" not in sys.modules \
            and not any(name in os.environ for name in _BLAS_THREAD_VARIABLES):
        os.environ["OPENBLAS_NUM_THREADS"] = "1"


# Commands that allocate and free many large arrays in one short process (the segmenter's features, pairs
# and masks, 1-15 MB each): glibc gives blocks above 128 kB fresh pages from the kernel each time, and
# trims the heap as they are freed, so every one is faulted in page by page again (S1 113k: 19k page
# faults a process). For these, blocks up to 32 MB come from the heap and it is not trimmed: freed memory
# is used again (12k faults, ~10 ms CPU less; the same results). Linux with glibc only; a no-op elsewhere.
KEEP_FREED_MEMORY = ("segment",)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters


def _keep_freed_memory(args: list[str]) -> None:
    """glibc's malloc keeps freed memory for reuse in the commands of :data:`KEEP_FREED_MEMORY`."""
    if not (args[:1] and args[0] in KEEP_FREED_MEMORY and sys.platform.startswith("linux")):
        return
    try:
        import ctypes

        mallopt = ctypes.CDLL(None).mallopt  # glibc's (musl has none: AttributeError)
        mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
        mallopt(_M_MMAP_THRESHOLD, 32 << 20)
        mallopt(_M_TRIM_THRESHOLD, 1 << 30)
    except (OSError, AttributeError):
        pass


def main(argv: list[str] | None = None) -> int:
    """Entry point: runs the app, turns errors into one line and an exit code."""
    args = sys.argv[1:] if argv is None else list(argv)
    _single_blas_thread(args)
    _keep_freed_memory(args)
    try:
        from rocksight.cli.direct import dispatch

        if not dispatch(args):  # a plain `rocksight segment ...` runs without typer; all else through it
            _register_commands(args)
            # Standalone mode: usage errors print and exit 2 the usual way.
            _build_apps()["app"](args=args, prog_name="rocksight")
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


# Commands whose process ends when they return, every output written and closed (atomic writes): the
# interpreter's exit then runs a garbage collection over every object the imports made (numpy, the segmenter's
# modules, ...), about 25 ms CPU in a `rocksight segment` process. Frozen (gc.freeze) they are not traversed;
# their memory goes back with the process as before, and no finaliser of ours waits on that collection.
FREEZE_AT_EXIT = ("segment",)


def _freeze_at_exit(args: list[str]) -> None:
    """Before the process exits after a command of :data:`FREEZE_AT_EXIT`: no final traversal of its objects."""
    if args[:1] and args[0] in FREEZE_AT_EXIT:
        import gc

        gc.freeze()


def _entry() -> None:
    """The ``rocksight`` command (and ``python -m rocksight``): :func:`main` on ``sys.argv``, then exit."""
    code = main()
    _freeze_at_exit(sys.argv[1:])
    sys.exit(code)
