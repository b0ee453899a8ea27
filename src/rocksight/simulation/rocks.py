"""Procedural rock meshes: an icosphere displaced by multi-octave noise, cut by
random planes into angular facets, optionally cracked, then stretched to the
requested bounding-box size (:func:`rock_mesh`); and jointed blocks, a
box-like polyhedron bounded by three joint sets, its edges chipped and
slightly rounded, stretched into a tall block or a tabular slab
(:func:`jointed_block_mesh`).

The displacement is purely radial on a unit icosphere, so the surface stays
star-shaped around the centre: the mesh is watertight, consistently wound
(outward normals) and free of self-intersections whatever the noise draws.
"""

from __future__ import annotations

import functools

import numpy as np
import trimesh

__all__ = ["jointed_block_mesh", "rock_mesh", "spherical_noise"]


@functools.lru_cache(maxsize=8)
def _unit_icosphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    vertices = np.asarray(sphere.vertices, dtype=np.float64)
    vertices /= np.linalg.norm(vertices, axis=1, keepdims=True)
    vertices.setflags(write=False)
    faces = np.asarray(sphere.faces, dtype=np.int64)
    faces.setflags(write=False)
    return vertices, faces


def _random_unit_vectors(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def spherical_noise(
    rng: np.random.Generator,
    directions: np.ndarray,
    *,
    octaves: int = 4,
    base_frequency: float = 1.5,
    lacunarity: float = 2.0,
    gain: float = 0.5,
    waves_per_octave: int = 6,
) -> np.ndarray:
    """Smooth band-limited noise on a set of points (fractal sum of random plane waves).

    Each octave is a sum of ``waves_per_octave`` sinusoids ``sin(f * d.u + phi)``
    with random unit directions ``u`` and phases; octave ``k`` has frequency
    ``base_frequency * lacunarity**k`` and amplitude ``gain**k``. Summing several
    random waves per octave gives an isotropic, non-repeating field.

    Parameters
    ----------
    rng : numpy.random.Generator
    directions : (N, 3) float64
        Points at which to evaluate (unit directions for a sphere; any points
        work, the field is defined in 3-D).
    octaves, base_frequency, lacunarity, gain, waves_per_octave
        Fractal parameters; frequencies are in radians per unit of
        ``directions``.

    Returns
    -------
    (N,) float64
        Noise with zero mean and roughly unit standard deviation.
    """
    d = np.asarray(directions, dtype=np.float32)
    total = np.zeros(len(d), dtype=np.float32)
    norm = 0.0
    for k in range(octaves):
        freq = base_frequency * lacunarity**k
        amp = gain**k
        u = _random_unit_vectors(rng, waves_per_octave)
        phase = rng.uniform(0.0, 2.0 * np.pi, size=waves_per_octave)
        jitter = rng.uniform(0.7, 1.4, size=waves_per_octave)
        w = (freq * jitter)[:, None] * u  # (W, 3) wave vectors
        # broadcast sums and float32 sines: no BLAS call, SIMD sin (fast on busy cores)
        arg = np.empty((len(d), waves_per_octave), dtype=np.float32)
        arg[:] = phase.astype(np.float32)
        for c in range(3):
            arg += d[:, c : c + 1] * w[:, c].astype(np.float32)
        total += np.float32(amp) * np.sin(arg).sum(axis=1)
        norm += amp**2 * waves_per_octave * 0.5
    return total.astype(np.float64) / np.sqrt(norm)


def rock_mesh(
    rng: np.random.Generator,
    size: float | tuple[float, float, float],
    *,
    roughness: float = 0.02,
    subdivisions: int = 5,
    facets: int | None = None,
    cracks: int | None = None,
) -> trimesh.Trimesh:
    """A watertight procedural rock, centred at the origin.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of every random draw: the same generator state gives the same rock.
    size : float or (3,) floats, metres
        Bounding-box extents along x, y, z after shaping (a float gives a
        roughly equant rock of that diameter). Use e.g. ``(1.2, 0.8, 0.5)`` for a
        flattened, elongated block.
    roughness : float
        Relative amplitude of the small-scale weathering bumps: their standard
        deviation is ``roughness`` times the mean radius (0.02 = 2 %).
    subdivisions : int
        Icosphere subdivision level (5 gives 10,242 vertices / 20,480 faces).
    facets : int or None
        Number of flat cleavage/joint planes cut into the rock (None: random, 0-6).
    cracks : int or None
        Number of narrow grooves along random great circles (None: random, 0-2).

    Returns
    -------
    trimesh.Trimesh
        Watertight mesh in metres; the bounding box is centred at the origin and
        its extents equal ``size``.
    """
    if np.ndim(size) == 0:
        extents = np.full(3, float(size))
    else:
        extents = np.asarray(size, dtype=np.float64).reshape(3)
    if not np.all(np.isfinite(extents)) or np.any(extents <= 0):
        raise ValueError(f"rock size must be positive and finite, got {size!r}")
    if roughness < 0:
        raise ValueError(f"roughness must be >= 0, got {roughness}")
    if subdivisions < 1:
        raise ValueError(f"subdivisions must be >= 1, got {subdivisions}")

    directions, faces = _unit_icosphere(int(subdivisions))

    # Large-scale shape: low-frequency lumps (a boulder is not a sphere).
    radius = 1.0 + 0.18 * spherical_noise(rng, directions, octaves=2, base_frequency=1.2)
    # Angular facets: pull everything beyond a random plane back onto it.
    n_facets = int(rng.integers(0, 7)) if facets is None else int(facets)
    if n_facets:
        normals = _random_unit_vectors(rng, n_facets)
        offsets = rng.uniform(0.62, 0.92, size=n_facets)
        cos = directions @ normals.T  # (V, F)
        with np.errstate(divide="ignore"):
            limit = np.where(cos > 1e-6, offsets / np.maximum(cos, 1e-6), np.inf)
        radius = np.minimum(radius, limit.min(axis=1))
    # Cracks: narrow grooves along great circles.
    n_cracks = int(rng.integers(0, 3)) if cracks is None else int(cracks)
    for _ in range(n_cracks):
        axis = _random_unit_vectors(rng, 1)[0]
        width = rng.uniform(0.015, 0.04)
        depth = rng.uniform(0.02, 0.06)
        along = spherical_noise(rng, directions, octaves=2, base_frequency=2.0)
        offset = 0.04 * along  # a wandering, not perfectly straight, crack
        radius = radius - depth * np.exp(-(((directions @ axis) - offset) ** 2) / (2 * width**2))
    # Small-scale weathering bumps.
    if roughness > 0:
        bumps = spherical_noise(
            rng, directions, octaves=3, base_frequency=9.0, gain=0.55, waves_per_octave=8
        )
        radius = radius * (1.0 + roughness * bumps)
    radius = np.maximum(radius, 0.25)

    vertices = directions * radius[:, None]
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    vertices = (vertices - 0.5 * (lo + hi)) * (extents / (hi - lo))
    return trimesh.Trimesh(vertices=vertices, faces=np.array(faces), process=False)


def jointed_block_mesh(
    rng: np.random.Generator,
    size: tuple[float, float, float],
    *,
    roughness: float = 0.01,
    subdivisions: int = 5,
    chips: int | None = None,
    joint_jitter_deg: float = 4.0,
    taper_deg: float = 0.0,
    rounding: float = 0.03,
) -> trimesh.Trimesh:
    """A watertight jointed block: flat faces along three joint sets, steep sides, chipped edges.

    The block is the intersection of half-spaces: a top and a bottom bedding
    plane, two pairs of vertical joint planes (each normal jittered by up to
    ``joint_jitter_deg``, so the sets are not exactly orthogonal; side normals
    tilted up by ``taper_deg`` so the block narrows upward) and ``chips``
    extra planes that cut off edges and corners. It is built, like
    :func:`rock_mesh`, as a radial surface over a unit icosphere (limit of
    each plane along each direction, combined by a soft minimum of width
    ``rounding`` that rounds the edges), so it stays watertight and
    consistently wound; then stretched so its bounding box is ``size``.
    Stretching keeps faces flat: ``size = (1.2, 0.9, 0.75)`` is a tall block
    whose sides stay steep (normals far from up), ``(1.2, 1.0, 0.15)`` a
    tabular slab with a flat top and short flanks.

    Parameters
    ----------
    rng : numpy.random.Generator
    size : (3,) floats, metres
        Bounding-box extents along x, y, z (z is the block's height).
    roughness : float
        Relative amplitude of weathering bumps (std over the mean radius).
    subdivisions : int
        Icosphere subdivision level.
    chips : int or None
        Corner / edge cuts (None: random, 1-5).
    joint_jitter_deg, taper_deg : float, degrees
    rounding : float
        Width of the soft minimum relative to the block's half-size (0: sharp edges).

    Returns
    -------
    trimesh.Trimesh
        Centred on its bounding box, extents equal ``size``.
    """
    extents = np.asarray(size, dtype=np.float64).reshape(3)
    if not np.all(np.isfinite(extents)) or np.any(extents <= 0):
        raise ValueError(f"block size must be positive and finite, got {size!r}")
    if roughness < 0 or rounding < 0 or subdivisions < 1:
        raise ValueError("roughness and rounding must be >= 0 and subdivisions >= 1")
    directions, faces = _unit_icosphere(int(subdivisions))
    # three joint sets: bedding (top, bottom) and two vertical sets, normals jittered
    jitter = np.deg2rad(joint_jitter_deg)
    azimuth = rng.uniform(-jitter, jitter, 4) + np.array([0.0, 0.5, 1.0, 1.5]) * np.pi
    tilt = np.deg2rad(taper_deg) + rng.uniform(-0.5, 0.5, 4) * jitter
    sides = np.column_stack([np.cos(azimuth) * np.cos(tilt), np.sin(azimuth) * np.cos(tilt), np.sin(tilt)])
    beds = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]) + rng.uniform(-0.5, 0.5, (2, 3)) * [jitter, jitter, 0]
    normals = np.vstack([beds, sides])
    offsets = np.ones(len(normals))
    n_chips = int(rng.integers(1, 6)) if chips is None else int(chips)
    if n_chips:
        # cut across an edge or corner: the normal is a blend of two or three face normals
        corners = rng.choice([-1.0, 1.0], size=(n_chips, 3)) * (rng.uniform(size=(n_chips, 3)) < 0.8)
        corners[np.all(corners == 0, axis=1), 0] = 1.0
        chip_n = corners + rng.normal(0, 0.15, (n_chips, 3))
        chip_n /= np.linalg.norm(chip_n, axis=1, keepdims=True)
        reach = np.abs(chip_n).sum(axis=1)  # the box corner's support along the normal
        normals = np.vstack([normals, chip_n])
        offsets = np.concatenate([offsets, reach * rng.uniform(0.72, 0.92, n_chips)])
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    cos = directions @ normals.T  # (V, P)
    limit = np.where(cos > 1e-6, offsets / np.maximum(cos, 1e-6), np.inf)
    if rounding > 0:
        lo = limit.min(axis=1, keepdims=True)
        radius = lo[:, 0] - rounding * np.log(np.exp(-(limit - lo) / rounding).sum(axis=1))
    else:
        radius = limit.min(axis=1)
    if roughness > 0:
        bumps = spherical_noise(rng, directions, octaves=3, base_frequency=7.0, gain=0.55, waves_per_octave=8)
        radius = radius * (1.0 + roughness * bumps)
    vertices = directions * radius[:, None]
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    vertices = (vertices - 0.5 * (lo + hi)) * (extents / (hi - lo))
    return trimesh.Trimesh(vertices=vertices, faces=np.array(faces), process=False)
