"""Source ``simulator``: the simulator generating a sequence on the fly.

Paths ``sim:PRESET`` or ``sim:PRESET:SEED`` (``rocksight map sim:short``). Only
this small module is imported to register the source; the simulator itself
(meshes, ray casting) is imported when such a path is opened.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rocksight.errors import InputError
from rocksight.io.sequences.base import Sequence, SequenceSource, register_source

__all__ = ["parse_sim_path"]


def parse_sim_path(path: Path | str) -> tuple[str, int]:
    """``sim:PRESET[:SEED]`` -> (preset, seed); seed 0 when absent."""
    text = str(path)
    parts = text.split(":")
    if len(parts) not in (2, 3) or parts[0] != "sim" or not parts[1]:
        raise InputError("a simulator path is sim:PRESET or sim:PRESET:SEED", text)
    seed = 0
    if len(parts) == 3:
        try:
            seed = int(parts[2])
        except ValueError:
            raise InputError(f"the seed must be an integer, got {parts[2]!r}", text) from None
    return parts[1], seed


def _recognises(path: Path) -> bool:
    return str(path).startswith("sim:")


def _open(path: Path, calibration: Any = None, *, lidar: str | None = None, **options: Any) -> Sequence:
    from rocksight.simulation.sequence import SimulatedSequence
    from rocksight.simulation.sequence_spec import sequence_preset

    if calibration is not None:
        raise InputError("the simulator states its own calibration: do not pass one", str(path))
    if options:
        raise InputError(f"unknown simulator options: {', '.join(sorted(options))}", str(path))
    name, seed = parse_sim_path(path)
    try:
        spec = sequence_preset(name, lidar=lidar)
    except ValueError as error:
        raise InputError(str(error), str(path)) from None
    return SimulatedSequence(spec, seed)


register_source(SequenceSource("simulator", "the simulator generating on the fly: sim:PRESET[:SEED] "
                               "(presets short, traverse, flat)", _recognises, _open, priority=30))
