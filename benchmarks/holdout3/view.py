"""Pictures of a holdout3 scene: colour, truth and (optionally) a prediction, top and side views.

    .venv/bin/python benchmarks/holdout3/view.py SCENE_DIR [--pred seg.ply] -o picture.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import generator as gen  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", type=Path)
    ap.add_argument("--pred", type=Path, default=None, help="rocksight segment output (PLY with label)")
    ap.add_argument("-o", "--output", type=Path, required=True)
    a = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    errmap = ListedColormap(["#d0d0d0", "#1f4fff", "#ff2020"])  # right, missed rock, false rock

    s = gen.load(a.scene)
    x, y, z = s.xyz.T
    top, side = np.argsort(z), np.argsort(-y)
    panels = [("colour", s.rgb / 255.0, None), ("truth (red rock)", s.label, "coolwarm")]
    if a.pred is not None:
        from plyfile import PlyData

        pred = np.asarray(PlyData.read(str(a.pred))["vertex"].data["label"])
        err = np.where((pred != 0) & (s.label == 0), 2, np.where((pred == 0) & (s.label != 0), 1, 0))
        panels.append(("errors (red false rock, blue missed rock)", err, errmap))
    fig, ax = plt.subplots(2, len(panels), figsize=(7 * len(panels), 9), squeeze=False)
    for j, (title, c, cmap) in enumerate(panels):
        for i, (o, u, v, name) in enumerate(((top, x, y, "top"), (side, x, z, "side, from -y"))):
            cc = c[o]
            ax[i, j].scatter(u[o], v[o], c=cc, s=0.2, cmap=cmap, vmin=0 if cmap else None,
                             vmax=(2 if c.max() > 1 else 1) if cmap else None)
            ax[i, j].set_aspect("equal")
            ax[i, j].set_title(f"{title}: {name}")
    fig.suptitle(f"{a.scene.name}: {s.params['condition']}, {len(s.xyz)} points, rock {100 * s.rock_fraction:.1f} %")
    fig.tight_layout()
    fig.savefig(a.output, dpi=60)
    return 0


if __name__ == "__main__":
    sys.exit(main())
