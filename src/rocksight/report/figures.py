"""Figures: the paper's fig. 7 (top-down RGB beside predicted and true labels)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rocksight.io.atomic import atomic_path

ROCK = np.array([0.85, 0.45, 0.10])
NON_ROCK = np.array([0.80, 0.80, 0.80])
BACKGROUND = np.array([0.12, 0.12, 0.12])


def top_down_raster(xyz: np.ndarray, colours: list[np.ndarray], *, width: int = 640):
    """Rasterise points seen from above: each pixel shows its highest point.

    Parameters
    ----------
    xyz : (N, 3) float64, metres, finite
    colours : list of (N, 3) float arrays in [0, 1], one image each
    width : pixels along the longer side

    Returns
    -------
    images : list of (H, W, 3) float arrays
    extent : (xmin, xmax, ymin, ymax) in metres, for ``imshow``
    to_pixel : function mapping (x, y) metres to fractional (col, row)
    """
    lo = np.percentile(xyz[:, :2], 0.2, axis=0)
    hi = np.percentile(xyz[:, :2], 99.8, axis=0)
    span = float(max(hi[0] - lo[0], hi[1] - lo[1], 1e-6))
    # A pixel about the size of the point spacing, so the raster has few holes.
    width = int(np.clip(np.sqrt(len(xyz)) * 1.3, 120, width))
    pixel = span / width
    w = int(np.ceil((hi[0] - lo[0]) / pixel)) + 1
    h = int(np.ceil((hi[1] - lo[1]) / pixel)) + 1
    col = np.floor((xyz[:, 0] - lo[0]) / pixel).astype(np.int64)
    row = np.floor((hi[1] - xyz[:, 1]) / pixel).astype(np.int64)  # north up
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    flat = row * w + col
    index = np.flatnonzero(inside)
    # Highest point per pixel: sort by (pixel, z) and keep the last of each pixel.
    index = index[np.lexsort((xyz[index, 2], flat[index]))]
    last = np.r_[flat[index][1:] != flat[index][:-1], True]
    top = index[last]
    # Close one-pixel holes between points: an empty pixel next to a filled one
    # takes its nearest filled neighbour's colour.
    from scipy import ndimage

    filled = np.zeros(h * w, dtype=bool)
    filled[flat[top]] = True
    distance, (near_r, near_c) = ndimage.distance_transform_edt(~filled.reshape(h, w), return_indices=True)
    source = np.where(distance.ravel() <= 1.5, (near_r * w + near_c).ravel(), -1)
    images = []
    for c in colours:
        image = np.tile(BACKGROUND, (h * w, 1))
        image[flat[top]] = c[top]
        image = np.where((source >= 0)[:, None], image[np.maximum(source, 0)], BACKGROUND)
        images.append(image.reshape(h, w, 3))
    extent = (lo[0], lo[0] + w * pixel, hi[1] - h * pixel, hi[1])
    return images, extent


def _label_colours(label: np.ndarray) -> np.ndarray:
    return np.where((np.asarray(label) != 0)[:, None], ROCK, NON_ROCK)


def segmentation_figure(path: str | Path, xyz: np.ndarray, rgb: np.ndarray | None, predicted: np.ndarray,
                        truth: np.ndarray | None = None, *, title: str = "", pose: dict | None = None) -> None:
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
    points = xyz[keep]
    names = ["RGB", "predicted (rock orange)"] + (["ground truth"] if truth is not None else [])
    colours = [rgb[keep] / 255.0 if rgb is not None else np.full((len(points), 3), 0.5),
               _label_colours(np.asarray(predicted)[keep])]
    if truth is not None:
        colours.append(_label_colours(np.asarray(truth)[keep]))
    fig, axes = plt.subplots(1, len(names), figsize=(5.0 * len(names), 5.4), squeeze=False)
    if len(points):
        images, extent = top_down_raster(points, colours)
    else:
        images, extent = [np.tile(BACKGROUND, (2, 2, 1)) for _ in names], (0, 1, 0, 1)
    for ax, name, image in zip(axes[0], names, images):
        ax.imshow(image, extent=extent, interpolation="nearest")
        if pose is not None:
            p = np.asarray(pose["point"], dtype=float)
            n = np.asarray(pose["normal"], dtype=float)
            arrow = 0.15 * (extent[1] - extent[0]) * n[:2] / max(np.linalg.norm(n[:2]), 0.2)
            ax.annotate("", xy=(p[0] + arrow[0], p[1] + arrow[1]), xytext=(p[0], p[1]),
                        arrowprops=dict(arrowstyle="->", color="red", lw=2))
            ax.plot(p[0], p[1], marker="*", markersize=15, color="red", markeredgecolor="white")
        ax.set_title(name)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
