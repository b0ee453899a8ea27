"""Figures: the paper's fig. 7 (top-down RGB beside predicted and true labels)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rocksight.io.atomic import atomic_path

ROCK = np.array([0.85, 0.45, 0.10])
NON_ROCK = np.array([0.78, 0.78, 0.78])


def _label_colours(label: np.ndarray) -> np.ndarray:
    return np.where((np.asarray(label) != 0)[:, None], ROCK, NON_ROCK)


def segmentation_figure(path: str | Path, xyz: np.ndarray, rgb: np.ndarray | None, predicted: np.ndarray,
                        truth: np.ndarray | None = None, *, title: str = "", pose: dict | None = None,
                        max_points: int = 150_000, seed: int = 0) -> None:
    """Write a top-down PNG: RGB | predicted labels | ground truth (if given).

    Parameters
    ----------
    xyz : (N, 3) float64, metres (z up)
    rgb : (N, 3) uint8 or None
    predicted, truth : (N,) labels, nonzero = rock
    pose : optional dict with ``point`` (3,) and ``normal`` (3,) in the cloud's
        frame: the chosen sampling point and its normal, drawn on every panel.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xyz = np.asarray(xyz, dtype=np.float64)
    keep = np.isfinite(xyz).all(axis=1)
    index = np.flatnonzero(keep)
    if len(index) > max_points:  # a figure needs no more points than pixels
        index = np.sort(np.random.default_rng(seed).choice(index, max_points, replace=False))
    index = index[np.argsort(xyz[index, 2], kind="stable")]  # draw low points first: top-down view
    points = xyz[index]
    panels = [("RGB", rgb[index] / 255.0 if rgb is not None else np.full((len(index), 3), 0.5))]
    panels.append(("predicted (rock orange)", _label_colours(np.asarray(predicted)[index])))
    if truth is not None:
        panels.append(("ground truth", _label_colours(np.asarray(truth)[index])))

    size = 1.0 if len(index) < 60_000 else 0.4
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 5.4), squeeze=False)
    for ax, (name, colours) in zip(axes[0], panels):
        ax.scatter(points[:, 0], points[:, 1], c=colours, s=size, marker=".", linewidths=0, rasterized=True)
        if pose is not None:
            p = np.asarray(pose["point"], dtype=float)
            n = np.asarray(pose["normal"], dtype=float)
            ax.plot(p[0], p[1], marker="*", markersize=14, color="red", markeredgecolor="black")
            ax.annotate("", xy=(p[0] + 0.4 * n[0], p[1] + 0.4 * n[1]), xytext=(p[0], p[1]),
                        arrowprops=dict(arrowstyle="->", color="red", lw=2))
        ax.set_title(name)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
