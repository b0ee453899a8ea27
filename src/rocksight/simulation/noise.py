"""Smooth procedural noise fields for terrain relief and surface textures.

A field is a fractal sum of random plane waves ``sin(2*pi*(x.u)/lambda + phi)``:
cheap to evaluate on any set of points (one matrix product per octave),
isotropic when several directions are summed, non-repeating, and fully
determined by the generator that drew it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["NoiseField", "smoothstep"]


@dataclass(frozen=True, eq=False)
class NoiseField:
    """A drawn fractal noise field in 2-D or 3-D.

    Attributes
    ----------
    directions : (W, D) float64
        Wave vectors (unit direction times angular frequency, rad/m).
    phases : (W,) float64
    amplitudes : (W,) float64
        Normalised so the field has unit standard deviation.
    """

    directions: np.ndarray
    phases: np.ndarray
    amplitudes: np.ndarray

    @classmethod
    def random(
        cls,
        rng: np.random.Generator,
        wavelength: float,
        *,
        dim: int = 3,
        octaves: int = 3,
        gain: float = 0.5,
        lacunarity: float = 2.0,
        waves_per_octave: int = 5,
    ) -> NoiseField:
        """Draw a field whose coarsest octave has roughly ``wavelength`` (metres)."""
        if wavelength <= 0:
            raise ValueError(f"wavelength must be positive, got {wavelength}")
        n = octaves * waves_per_octave
        u = rng.normal(size=(n, dim))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        octave = np.repeat(np.arange(octaves), waves_per_octave)
        freq = 2.0 * np.pi / wavelength * lacunarity**octave * rng.uniform(0.75, 1.33, size=n)
        amp = gain**octave
        amp = amp / np.sqrt(0.5 * np.sum(amp**2))
        return cls(u * freq[:, None], rng.uniform(0.0, 2.0 * np.pi, size=n), amp)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Evaluate at ``points`` ((N, D) metres); returns (N,) float64, ~zero mean, unit std."""
        # float32 sines are ~10x faster (SIMD) and ample for texture and relief;
        # broadcasting instead of a BLAS product keeps it fast on busy cores
        dim = self.directions.shape[1]
        p = np.asarray(points, dtype=np.float32)
        arg = np.empty((len(p), len(self.phases)), dtype=np.float32)
        arg[:] = self.phases.astype(np.float32)
        dirs = self.directions.astype(np.float32)
        for k in range(dim):
            arg += p[:, k : k + 1] * dirs[:, k]
        np.sin(arg, out=arg)
        return np.einsum("nw,w->n", arg, self.amplitudes.astype(np.float32)).astype(np.float64)


def smoothstep(edge0: float, edge1: float, x: np.ndarray) -> np.ndarray:
    """Hermite step from 0 at ``edge0`` to 1 at ``edge1`` (either order)."""
    t = np.clip((np.asarray(x, dtype=np.float64) - edge0) / (edge1 - edge0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)
