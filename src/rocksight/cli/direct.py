"""Plain invocations of ``rocksight segment`` run without building the typer app.

typer (0.29) turns each command into a click command and each parameter into
a pydantic adapter on every call; with its import that is about 0.15-0.2 s of
CPU, more than reading and writing the cloud, on every ``rocksight segment``.
For the invocations that need none of it -- the options of :data:`SPECS`, each
once, values that are plain numbers or paths -- :func:`parse` reads ``argv``
itself and the command's body (:func:`run_segment`, which the typer command
calls too) runs directly. Anything else (``--help``, an unknown or repeated
option, a missing argument, a value typer might read differently: a leading
``-``, ``nan``, an empty string) returns None and goes through typer, so help,
usage errors and their messages are typer's own. ``tests/cli`` checks that
each spec matches the typer command's parameters and that both parsers give
the same values.

No typer import here: this module is on the path of every ``rocksight`` start.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Param:
    """One parameter of a command as typer declares it.

    Attributes
    ----------
    name : str, the Python parameter name
    flags : tuple of str, its option names ("--output", "-o"); empty for the positional argument
    kind : "path", "float" or "str"
    nargs : int, values per use (3 for a point)
    required : bool
    default : the value when not given (typer's default: None, or "multimodal" for ``--method``)
    """

    name: str
    flags: tuple[str, ...]
    kind: str
    nargs: int = 1
    required: bool = False
    default: object = None


# `rocksight segment` (rocksight.cli.segment.segment_command): the same names, flags, types and defaults.
SEGMENT = (
    Param("cloud", (), "path", required=True),
    Param("output", ("--output", "-o"), "path", required=True),
    Param("config", ("--config", "-c"), "path"),
    Param("method", ("--method",), "str", default="multimodal"),
    Param("center", ("--center",), "float", nargs=3),
    Param("radius", ("--radius",), "float"),
    Param("summary", ("--summary",), "path"),
)

# A decimal number exactly as float() and typer read it alike (no nan / inf / underscores / spaces).
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


def _value(kind: str, token: str):
    """The typed value of one token, or None when typer should judge it."""
    if not token or token.startswith("-"):
        return None  # empty, or an option name (or a negative number: click's reading of it is typer's call)
    if kind == "float":
        return float(token) if _NUMBER.fullmatch(token) else None
    if token != token.strip() or "\x00" in token:
        return None
    return Path(token) if kind == "path" else token


def parse(argv: list[str], params: tuple[Param, ...]) -> dict | None:
    """The keyword arguments of a plain invocation (``argv`` after the command name), or None.

    None means "let typer parse it": help, an unknown, repeated or
    incomplete option, more than one positional argument, a missing required
    parameter, or any value this parser does not read exactly as typer does.
    """
    by_flag = {flag: p for p in params for flag in p.flags}
    positional = [p for p in params if not p.flags]
    values: dict = {}
    rest = list(argv)
    while rest:
        token = rest.pop(0)
        if token.startswith("-"):
            flag, eq, inline = token.partition("=")
            p = by_flag.get(flag)
            if p is None or p.name in values or (eq and (p.nargs != 1 or not flag.startswith("--"))):
                return None
            tokens = [inline] if eq else rest[:p.nargs]
            if not eq:
                del rest[:p.nargs]
            if len(tokens) != p.nargs:
                return None
            typed = [_value(p.kind, t) for t in tokens]
            if any(v is None for v in typed):
                return None
            values[p.name] = typed[0] if p.nargs == 1 else tuple(typed)
        else:
            if not positional:
                return None
            p = positional.pop(0)
            v = _value(p.kind, token)
            if v is None:
                return None
            values[p.name] = v
    for p in params:
        if p.name not in values:
            if p.required:
                return None
            values[p.name] = p.default
    return values


def run_segment(cloud: Path, output: Path, config: Path | None = None, method: str = "multimodal",
                center: tuple[float, float, float] | None = None, radius: float | None = None,
                summary: Path | None = None) -> None:
    """The body of ``rocksight segment`` (read, segment, write; see ``rocksight.pipeline.SegmentPipeline``)."""
    from rocksight.pipeline import SegmentPipeline

    SegmentPipeline(
        cloud_path=cloud, output_path=output, config_path=config, method=method,
        center=center, radius=radius, summary_path=summary,
    ).run()


# command name -> (its parameters, its body)
COMMANDS = {"segment": (SEGMENT, run_segment)}


def dispatch(argv: list[str]) -> bool:
    """Run ``argv`` directly when it is a plain invocation of a command of :data:`COMMANDS`; False otherwise."""
    if not argv or argv[0] not in COMMANDS:
        return False
    params, body = COMMANDS[argv[0]]
    kwargs = parse(argv[1:], params)
    if kwargs is None:
        return False
    body(**kwargs)
    return True
