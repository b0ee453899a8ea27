"""The machine a benchmark ran on, printed at the top of every benchmark."""

from __future__ import annotations

import os
import platform


def describe_machine() -> str:
    import numpy as np
    import scipy

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            names = [line.split(":", 1)[1].strip() for line in f if line.startswith("model name")]
        if names:
            cpu = names[0]
    except OSError:
        pass
    return (f"machine: {cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}; "
            f"Python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}")


def apply_overrides(section, items) -> None:
    """Set ``KEY=VALUE`` strings (a benchmark's ``--set``) on a config section, each value cast to the
    type of the field's default."""
    for item in items:
        key, value = item.split("=", 1)
        setattr(section, key, type(getattr(section, key))(value))
