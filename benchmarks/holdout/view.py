"""Look at a generated scene: RGB top-down, semantic classes, a side view.

    .venv/bin/python benchmarks/holdout/view.py SEED OUT.png [knob=value ...]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from generator import SEMANTIC, generate_scene  # noqa: E402

_CLASS_COLOURS = {
    "soil": (0.55, 0.4, 0.25), "grey_soil": (0.6, 0.6, 0.6), "hard_soil": (0.8, 0.65, 0.4), "gravel": (0.3, 0.3, 0.9),
    "grass": (0.3, 0.8, 0.2), "shrub": (0.0, 0.45, 0.0), "trunk": (0.5, 0.1, 0.5), "branch": (0.8, 0.3, 0.8),
    "canopy": (0.1, 0.3, 0.1), "log": (0.9, 0.2, 0.6), "outlier": (0, 0, 0), "boulder": (1.0, 0.4, 0.0),
    "slab": (1.0, 0.0, 0.0), "pavement": (1.0, 0.9, 0.0), "outcrop": (0.7, 0.0, 0.0),
}


def main() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    seed, out = int(sys.argv[1]), Path(sys.argv[2])
    knobs = {}
    for kv in sys.argv[3:]:
        k, v = kv.split("=")
        knobs[k] = float(v)
    s = generate_scene(seed, **knobs)
    xyz, rgb = s.cloud.xyz, s.cloud.rgb
    o = np.argsort(xyz[:, 2])
    sem_c = np.array([_CLASS_COLOURS[n] for n in SEMANTIC])[s.semantic]
    fig, ax = plt.subplots(1, 3, figsize=(24, 8))
    for a in ax:
        a.set_facecolor("black")
    ax[0].scatter(xyz[o, 0], xyz[o, 1], c=rgb[o] / 255, s=3, marker=".", linewidths=0)
    ax[1].scatter(xyz[o, 0], xyz[o, 1], c=sem_c[o], s=3, marker=".", linewidths=0)
    ax[1].plot(s.path[:, 0], s.path[:, 1], "k--", lw=0.8)
    for a in ax[:2]:
        a.set_aspect("equal")
    # side view of a 1 m strip through the scene centre
    c = np.median(xyz, axis=0)
    strip = np.abs(xyz[:, 1] - c[1]) < 0.5
    ax[2].scatter(xyz[strip, 0], xyz[strip, 2], c=rgb[strip] / 255, s=1, marker=".", linewidths=0)
    ax[2].set_aspect("equal")
    handles = [plt.Line2D([], [], marker="o", ls="", color=_CLASS_COLOURS[n], label=n) for n in SEMANTIC]
    ax[1].legend(handles=handles, fontsize=7, loc="upper right")
    fig.suptitle(f"seed {seed} {knobs}: {len(xyz)} points, rock {100 * s.label.mean():.1f} %")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main()
