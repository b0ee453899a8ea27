"""ColoredCloud: the point set every stage passes around."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rocksight.errors import InputError

#: the per-point attribute that marks which points' colour was measured (nonzero) and which carry a
#: placeholder (0: no camera saw the point; its ``rgb`` is meaningless, e.g. the colourer's grey 128)
COLOUR_SEEN = "colour_seen"


@dataclass(frozen=True, eq=False)
class ColoredCloud:
    """A point cloud with optional colour, normals and named per-point attributes.

    Parameters
    ----------
    xyz : (N, 3) float64, metres
    rgb : (N, 3) uint8 or None
        ``None`` means the source had no colour.
    normals : (N, 3) float64 or None
        Unit normals, if the source carried them.
    attributes : dict of str -> (N,) or (N, k) array
        Any other per-point property (``label``, ``intensity``, ...), kept
        through reading, processing and writing.
    """

    xyz: np.ndarray
    rgb: np.ndarray | None = None
    normals: np.ndarray | None = None
    attributes: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        xyz = np.ascontiguousarray(self.xyz, dtype=np.float64)
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise InputError(f"xyz must have shape (N, 3), got {xyz.shape}")
        n = len(xyz)
        object.__setattr__(self, "xyz", xyz)
        if self.rgb is not None:
            rgb = np.asarray(self.rgb)
            if rgb.shape != (n, 3):
                raise InputError(f"rgb must have shape ({n}, 3), got {rgb.shape}")
            if rgb.dtype != np.uint8:
                rgb = np.clip(np.rint(rgb.astype(np.float64)), 0, 255).astype(np.uint8)
            object.__setattr__(self, "rgb", np.ascontiguousarray(rgb))
        if self.normals is not None:
            normals = np.ascontiguousarray(self.normals, dtype=np.float64)
            if normals.shape != (n, 3):
                raise InputError(f"normals must have shape ({n}, 3), got {normals.shape}")
            object.__setattr__(self, "normals", normals)
        attrs = {}
        for name, values in dict(self.attributes).items():
            values = np.asarray(values)
            if values.shape[:1] != (n,):
                raise InputError(f"attribute {name!r} has {values.shape[:1]} rows, cloud has {n} points")
            attrs[name] = values
        object.__setattr__(self, "attributes", attrs)

    def __len__(self) -> int:
        return len(self.xyz)

    @property
    def has_color(self) -> bool:
        return self.rgb is not None

    @property
    def colour_known(self) -> np.ndarray | None:
        """(N,) bool: points whose colour was measured; None when the cloud has no colour.

        All True unless the ``colour_seen`` attribute (:data:`COLOUR_SEEN`, nonzero = seen) says otherwise.
        No colour value is read as "unknown" by itself: black and grey are colours too.
        """
        if self.rgb is None:
            return None
        seen = self.attributes.get(COLOUR_SEEN)
        if seen is None:
            return np.ones(len(self), dtype=bool)
        seen = np.asarray(seen)
        return (seen.reshape(len(self), -1) != 0).all(axis=1)

    @property
    def finite(self) -> np.ndarray:
        """(N,) bool: points whose three coordinates are finite."""
        x = self.xyz  # column by column: ~5x faster than all(axis=1) over (N, 3) booleans
        return np.isfinite(x[:, 0]) & np.isfinite(x[:, 1]) & np.isfinite(x[:, 2])

    def subset(self, index: np.ndarray) -> ColoredCloud:
        """A new cloud of the points selected by a boolean mask or an index array."""
        return ColoredCloud(
            xyz=self.xyz[index],
            rgb=None if self.rgb is None else self.rgb[index],
            normals=None if self.normals is None else self.normals[index],
            attributes={k: v[index] for k, v in self.attributes.items()},
        )

    def with_attributes(self, **attributes: np.ndarray) -> ColoredCloud:
        """A new cloud with these attributes added or replaced."""
        return ColoredCloud(self.xyz, self.rgb, self.normals, {**self.attributes, **attributes})
