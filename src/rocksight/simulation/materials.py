"""Surface materials: albedo palettes and procedural textures.

Albedos are linear reflectances in [0, 1] (the camera applies the tone curve).
Textures are evaluated once per mesh vertex when a scene is built and
interpolated across faces at the hit points; the finer, sub-vertex grain is a
per-point multiplicative noise whose strength is ``SPECKLE[material]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rocksight.simulation.noise import NoiseField, smoothstep

__all__ = [
    "LITHOLOGIES",
    "Lithology",
    "Material",
    "SPECKLE",
    "TWO_SIDED",
    "blend_chromaticity",
    "draw_soil_color",
    "rock_albedo",
]


class Material:
    """Material codes stored per face (uint8)."""

    ROCK = 0
    SOIL = 1
    HARD_SOIL = 2
    GRASS = 3
    LEAF = 4
    BARK = 5
    STONE = 6  # a gravel stone
    GRAVEL_BED = 7  # the fines between gravel stones
    MOSS = 8  # moss cushions on a rock face


#: per-point multiplicative grain (std) by material code
SPECKLE = np.array([0.06, 0.10, 0.07, 0.10, 0.08, 0.08, 0.06, 0.12, 0.14])
#: materials lit from both sides (thin blades and leaves)
TWO_SIDED = np.array([False, False, False, True, True, False, False, False, False])


@dataclass(frozen=True)
class Lithology:
    """Colour model of a rock type.

    Attributes
    ----------
    albedo : (3,) linear RGB reflectance of fresh-ish weathered surface
    jitter : std of the per-rock log-brightness and chroma variation
    mottle : amplitude of the low-frequency mottling
    band : amplitude of bedding/foliation banding (0: none)
    band_wavelength : (lo, hi) m
    speckle_albedo : (3,) colour of crystals / vesicles / pits
    speckle_fraction : share of the surface they cover
    """

    albedo: tuple[float, float, float]
    jitter: float
    mottle: float
    band: float
    band_wavelength: tuple[float, float]
    speckle_albedo: tuple[float, float, float]
    speckle_fraction: float


LITHOLOGIES: dict[str, Lithology] = {
    # grey granite: salt-and-pepper of dark mica and pink feldspar
    "granite": Lithology((0.42, 0.41, 0.39), 0.10, 0.08, 0.0, (0.1, 0.1), (0.10, 0.10, 0.11), 0.12),
    # reddish sandstone: iron-oxide bedding bands
    "sandstone": Lithology((0.50, 0.31, 0.21), 0.12, 0.08, 0.10, (0.03, 0.12), (0.60, 0.45, 0.32), 0.05),
    # dark basalt: low contrast, vesicles, brown weathering rind in places
    "basalt": Lithology((0.15, 0.145, 0.14), 0.12, 0.10, 0.0, (0.1, 0.1), (0.06, 0.06, 0.06), 0.08),
    # pale limestone: low-frequency mottling, dissolution pits
    "limestone": Lithology((0.62, 0.60, 0.54), 0.08, 0.10, 0.03, (0.1, 0.4), (0.38, 0.36, 0.32), 0.05),
    # greenish schist: fine foliation banding
    "schist": Lithology((0.32, 0.35, 0.29), 0.10, 0.06, 0.12, (0.008, 0.03), (0.48, 0.50, 0.44), 0.06),
}

_LICHENS = np.array(
    [
        [0.55, 0.58, 0.46],  # pale grey-green crustose
        [0.70, 0.52, 0.18],  # orange-yellow
        [0.08, 0.08, 0.07],  # black
        [0.62, 0.64, 0.60],  # whitish
    ]
)

_SOILS = np.array(
    [
        [0.30, 0.22, 0.15],  # brown
        [0.42, 0.32, 0.20],  # ochre
        [0.30, 0.27, 0.23],  # grey-brown
        [0.40, 0.24, 0.16],  # reddish
        [0.20, 0.16, 0.12],  # dark humus
        [0.48, 0.42, 0.33],  # pale loess
    ]
)


def chromaticity(rgb: np.ndarray) -> np.ndarray:
    """rgb / (r + g + b) along the last axis."""
    rgb = np.asarray(rgb, dtype=np.float64)
    return rgb / np.maximum(rgb.sum(axis=-1, keepdims=True), 1e-12)


def blend_chromaticity(color: np.ndarray, target: np.ndarray, weight: float) -> np.ndarray:
    """Move ``color``'s chromaticity towards ``target``'s by ``weight``, keeping its brightness."""
    color = np.asarray(color, dtype=np.float64)
    brightness = color.sum()
    chroma = (1.0 - weight) * chromaticity(color) + weight * chromaticity(target)
    return chroma * brightness


def lithology_color(rng: np.random.Generator, name: str, tint: np.ndarray | None = None) -> np.ndarray:
    """A rock's base albedo: the lithology's colour with per-rock brightness and hue jitter.

    ``tint`` (3,) multiplies the lithology colour first: a scene-wide staining or
    dust coat, so one lithology does not look the same at every site.
    """
    lith = LITHOLOGIES[name]
    base = np.asarray(lith.albedo) * (1.0 if tint is None else np.asarray(tint))
    gain = np.exp(rng.normal(0.0, lith.jitter))
    hue = np.exp(rng.normal(0.0, 0.35 * lith.jitter, size=3))
    return np.clip(base * gain * hue, 0.02, 0.9)


def draw_soil_color(rng: np.random.Generator, rock_color: np.ndarray, similarity: float) -> np.ndarray:
    """A soil albedo from a palette blend, its chromaticity moved towards ``rock_color`` by ``similarity``."""
    i, j = rng.choice(len(_SOILS), size=2, replace=False)
    w = rng.uniform()
    soil = (w * _SOILS[i] + (1 - w) * _SOILS[j]) * np.exp(rng.normal(0.0, 0.12))
    return np.clip(blend_chromaticity(soil, rock_color, similarity), 0.02, 0.9)


def rock_albedo(
    rng: np.random.Generator,
    points_local: np.ndarray,
    normals: np.ndarray,
    lithology: str,
    base: np.ndarray,
    *,
    lichen_cover: float,
    height_above_ground: np.ndarray | None = None,
    soil_color: np.ndarray | None = None,
) -> np.ndarray:
    """Per-vertex albedo of one rock.

    Parameters
    ----------
    rng : numpy.random.Generator
    points_local : (V, 3) float64, metres, rock frame (bedding follows the rock)
    normals : (V, 3) float64, world frame unit normals (lichen prefers up-facing parts)
    lithology : name in ``LITHOLOGIES``
    base : (3,) base albedo (see :func:`lithology_color`)
    lichen_cover : fraction of up-facing surface with lichen
    height_above_ground : (V,) metres, optional; dirt splash near the ground
    soil_color : (3,) albedo of the soil for the dirt splash

    Returns
    -------
    (V, 3) float64 albedo
    """
    lith = LITHOLOGIES[lithology]
    n = len(points_local)
    scale = float(np.ptp(points_local, axis=0).max()) if n else 1.0
    color = np.tile(base, (n, 1))
    # low-frequency mottling (brightness and a little hue)
    mottle = NoiseField.random(rng, max(0.3 * scale, 0.05), octaves=3)(points_local)
    color *= np.exp(lith.mottle * mottle)[:, None]
    tint = NoiseField.random(rng, max(0.5 * scale, 0.08), octaves=2)(points_local)
    color *= np.exp(0.03 * tint[:, None] * np.array([1.0, 0.0, -1.0]))
    # bedding / foliation bands along a random axis, slightly wavy
    if lith.band > 0:
        axis = rng.normal(size=3)
        axis[2] += 2.0  # bedding mostly sub-horizontal in the rock frame
        axis /= np.linalg.norm(axis)
        lam = rng.uniform(*lith.band_wavelength)
        warp = NoiseField.random(rng, max(0.4 * scale, 0.05), octaves=2)(points_local)
        phase = 2 * np.pi * (points_local @ axis) / lam + 1.5 * warp + rng.uniform(0, 2 * np.pi)
        bands = np.sin(phase) + 0.5 * np.sin(2.1 * phase + 1.0)
        color *= np.exp(lith.band * bands / 1.2)[:, None]
    # crystals / vesicles / pits: a thresholded fine field
    fine = NoiseField.random(rng, 0.025, octaves=2, waves_per_octave=6)(points_local)
    spots = fine > np.quantile(fine, 1.0 - lith.speckle_fraction) if n else np.zeros(0, bool)
    color[spots] = 0.5 * color[spots] + 0.5 * np.asarray(lith.speckle_albedo)
    # lichen patches on up-facing surfaces
    if lichen_cover > 0 and n:
        field = NoiseField.random(rng, rng.uniform(0.06, 0.2), octaves=3)(points_local)
        up = np.clip(normals[:, 2], 0.0, 1.0)
        score = field + 1.5 * up
        cut = np.quantile(score, 1.0 - lichen_cover)
        mask = smoothstep(cut, cut + 0.25, score)
        lichen = _LICHENS[rng.integers(len(_LICHENS))] * np.exp(rng.normal(0.0, 0.1))
        color = color * (1 - 0.85 * mask[:, None]) + 0.85 * mask[:, None] * lichen
    # dirt splash / soil stain just above the ground line
    if height_above_ground is not None and soil_color is not None:
        depth = rng.uniform(0.02, 0.08)
        w = rng.uniform(0.3, 0.7) * np.exp(-np.clip(height_above_ground, 0.0, None) / depth)
        color = color * (1 - w[:, None]) + w[:, None] * np.asarray(soil_color)
    return np.clip(color, 0.01, 0.95)
