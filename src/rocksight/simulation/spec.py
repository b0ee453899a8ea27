"""SceneSpec: every knob of a simulated field scene, and the named presets.

Most knobs are ranges ``(lo, hi)``: each scene draws its own value from the
range with the scene's generator, so one preset yields a family of scenes
that differ a lot from seed to seed (layout, counts, sizes, colours, light).
A scalar given for a range knob means a fixed value.

Presets
-------
S1, S2, S3
    The paper's three field clouds (§3.1, table 1): ~100k points each of a
    rock-and-gravel test area; S1 midday sun and close views, S2 low evening
    sun with long shadows and farther views, S3 partly overcast, dappled
    light under trees and oblique views.
low_sun, soil_like_rock, heavy_vegetation, noisy
    Hard conditions for sweeps, each S1 with one thing made worse: a strong
    sun a few degrees above the horizon; soil (and hard soil) chromaticity
    close to the rocks'; dense grass, shrubs and trees; 3 cm range noise.
blocks
    Tall angular jointed blocks (0.6-1.4 m wide, height/width 0.4-1.0, flat
    faces, steep sides) and a few tabular slabs among soil, gravel, shrubs and
    trees, seen by a LiDAR 0.4-0.6 m above the ground looking nearly level:
    the blocks' tops are mostly out of view (issue 9's lost boulders).
slabs
    Low tabular slabs (0.8-1.6 m across, 0.08-0.25 m thick, flat tops, short
    flanks) with a few ordinary rocks, gravel heaps and hard-soil crusts.
domes
    Low rounded boulders sunk deep, as on river bars and glacial till: half to
    four fifths of the loose blocks are domes (no cleavage facets, a third of
    the usual weathering relief, height 0.3-0.55 x their length, 40-70 % of
    it buried: the visible part 0.1-0.3 x as high as wide, flanks meeting the
    ground at 35-60 deg), among gravel piles and soil mounds as high and as
    steep (issue 9's domes lost whole).
river_bed
    Wide low boulders on a rough cobble bed (a river bar's big grains):
    seven to nine in ten of the loose blocks (0.5-2 m long) are domes
    0.2-0.35 x as high as long, half to 0.7 of it buried (0.1-0.3 m showing
    on the wide ones), their rims buried in a bed of cobbles 5-20 cm
    (120-200 per m2, class gravel, lapping 0.8 of the way in to the boulder),
    among low cobble bars and gentle swells of the bed paved with the same
    cobbles (issue 9's real river bar: its big boulders ridden over by the
    support surface).
low_sensor
    Mixed rocks (ordinary blocks, tall blocks, slabs) seen from 0.3-0.5 m
    above the ground, nearly level.
outcrop
    A cliff band that fills most of the view: a bedded, jointed rock face
    2-6 m high and 8-20 m long with ledges (soil, grass, small shrubs),
    moss on one end, a talus apron with fallen blocks at its foot and, in
    half of the scenes, a dry-stone wall and a path along the base; seen from
    3-7 m in front of it (rock share > 50 %).
scree
    One or two scree fans (loose rock-coloured stones 3-13 cm at 30-36 deg,
    class gravel) coming down into the area from the side away from the
    robot, 0.3-2.6 m high where they enter it, with 2-5 boulders (rock)
    resting on each; gravel heaps and a few ordinary rocks around.
talus
    A talus slope as a field team meets it: the scree preset's fans on
    20-36 deg slopes with 3-6 blocks of 0.3-1.5 m on each, 10-45 % of their
    height sunk in the stones, seen from below and side-on at robot height;
    fewer ordinary rocks and heaps around.
forest
    S3's walk under trees with what a forest floor holds: 2-5 fallen logs
    (weathered grey or barked, lying on the ground, class trunk; 0.16-0.8 m
    thick, 0.8-4 m long: whole trunks and sawn or broken sections as short as
    one diameter), 2-5 soil mounds (0.2-0.6 m high, class soil; flanks up to
    28-40 deg, smooth to lumpy like a fresh spoil heap), 8-14 shrubs, 3-6
    trees, dense grass, few rocks, and 2-5 tree stumps (class trunk: upright
    cut cylinders 0.2-0.9 m across, 0.1-0.8 m high, sawn flat, broken ragged
    or rotted and dished, barked or weathered grey, some with buttress roots
    flaring at the foot, moss; drawn from their own stream, so the rest of the
    forest scene is what it was before they existed). As a field team meets
    them, forest_sparse's stumps lean 0-20 deg, 30 % have a split top (one side broken
    off higher), their root flare is up to 1.6 x stronger and reaches higher,
    and litter and soil up to 0.2 m high have grown round their foot (class
    soil); drawn from a stream of the stumps' own, so each stump's place,
    size, kind and bark are what they were (in forest_sparse; the dense forest
    keeps the upright stumps its tests describe).
forest_sparse
    The forest preset's floor (stumps, logs, mounds, shrubs, trees) seen
    by a spinning LiDAR from only 2-3 stations 0.4-0.9 m up, with 2 cm range
    noise: a small stump is then off its circle by 0.1-0.2 of its radius.
river_bar
    A river gravel bar at robot height (spinning LiDAR 0.5-0.8 m up, nearly
    level): rounded boulders 0.3-1.4 m among a dense bed of pebbles and low
    cobble bars, 3-6 pieces of grey driftwood (bark gone, weathered 0.85-1,
    colour blended towards the rocks': whole trunks and broken pieces 0.4-3.5
    m long), sometimes a stump left by a flood, few shrubs and little grass.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["LITHOLOGY_NAMES", "PRESETS", "SceneSpec", "preset_spec"]

LITHOLOGY_NAMES = ("granite", "sandstone", "basalt", "limestone", "schist")
SCAN_PATTERNS = ("rosette", "spinning")
VIEW_LAYOUTS = ("around", "along", "facing")

Range = tuple[float, float]
IntRange = tuple[int, int]


@dataclass(frozen=True)
class SceneSpec:
    """Parameters of a simulated field scene (units in the field comments).

    Range knobs are ``(lo, hi)`` and drawn per scene; a scalar means fixed.
    """

    name: str = "custom"
    # --- layout and terrain -------------------------------------------------
    extent: tuple[float, float] = (9.0, 9.0)  # m, terrain size along x, y (centred at 0)
    terrain_resolution: float = 0.07  # m, terrain grid spacing
    terrain_relief: Range = (0.03, 0.14)  # m, std of the low-frequency relief
    terrain_wavelength: Range = (2.5, 6.0)  # m, coarsest relief wavelength
    terrain_slope: Range = (0.0, 0.06)  # overall gradient (rise/run)
    soil_roughness: Range = (0.003, 0.012)  # m, small clod relief
    # --- rocks (class rock) ------------------------------------------------
    rock_cover: Range = (0.22, 0.38)  # fraction of the rock field covered by block footprints
    rock_field_radius: float | None = None  # m, blocks lie within it (None: 0.42 x min extent)
    n_rocks: IntRange = (8, 60)  # loose blocks: at least / at most (cover decides in between)
    rock_size: Range = (0.25, 1.3)  # m, longest axis, log-uniform
    rock_aspect: Range = (0.45, 1.0)  # middle / longest axis
    rock_flatness: Range = (0.3, 0.85)  # shortest (vertical) / longest axis
    rock_burial: Range = (0.08, 0.4)  # buried fraction of the height
    rock_roughness: Range = (0.008, 0.04)  # relative amplitude of weathering bumps
    rock_tilt_deg: float = 20.0  # deg, max tilt of a block
    rock_clustering: float = 0.35  # probability a block lies next to another
    n_outcrops: IntRange = (0, 2)  # large, deeply buried bedrock exposures
    outcrop_size: Range = (1.8, 4.0)  # m, longest axis
    lithologies: tuple[str, ...] = LITHOLOGY_NAMES  # lithologies a scene draws from
    lithologies_per_scene: IntRange = (1, 3)
    lichen_cover: Range = (0.0, 0.25)  # fraction of a rock's upper surface
    # --- jointed blocks and slabs (class rock; 0 of each in the paper's presets) ---
    n_tall_blocks: IntRange = (0, 0)  # tall angular jointed blocks: flat faces, steep sides
    tall_block_width: Range = (0.6, 1.4)  # m, longest horizontal axis
    tall_block_depth: Range = (0.5, 1.0)  # other horizontal axis / width
    tall_block_height: Range = (0.4, 1.0)  # height / width (before burial)
    n_slabs: IntRange = (0, 0)  # tabular slabs: flat tops, short flanks
    slab_width: Range = (0.8, 1.6)  # m, longest axis
    slab_thickness: Range = (0.08, 0.25)  # m
    # --- cliff band / outcrop wall along the +y side (off in the paper's presets) ---
    cliff: bool = False  # a long bedded rock face with ledges, talus and moss
    cliff_offset: float = 3.0  # m, the face's foot line at y = +cliff_offset (the face looks towards -y)
    cliff_length: Range = (8.0, 20.0)  # m, along x
    cliff_height: Range = (2.0, 6.0)  # m
    cliff_dip_deg: Range = (72.0, 88.0)  # deg, steepness of the face's mean plane
    cliff_bed_thickness: Range = (0.25, 1.0)  # m, bedding
    cliff_ledge_fraction: Range = (0.3, 0.6)  # share of bedding planes stepped back into a ledge
    cliff_ledge_vegetation: Range = (0.3, 0.9)  # share of ledge area under soil and grass
    cliff_moss_cover: Range = (0.02, 0.15)  # share of the face under moss (mostly one end)
    cliff_talus_height: Range = (0.2, 1.0)  # m, scree apron's height against the face
    cliff_fallen_blocks: IntRange = (1, 4)  # blocks (> 0.15 m, rock) at the foot
    cliff_drystone: float = 0.0  # probability of a dry-stone wall (rock) and a path (hard soil) along the base
    # --- soil and hard soil --------------------------------------------------
    soil_color: tuple[float, float, float] | None = None  # linear albedo; None: drawn
    soil_rock_similarity: Range = (0.0, 0.4)  # 0: own chromaticity, 1: the rocks'
    n_hard_soil: IntRange = (1, 3)  # flat hard-packed patches
    hard_soil_size: Range = (0.6, 2.0)  # m, diameter
    hard_soil_rock_similarity: Range = (0.5, 0.85)  # colour blend soil -> rock
    # --- vegetation -----------------------------------------------------------
    grass_density: Range = (1.0, 4.0)  # tufts per m^2
    meadow_cover: Range = (0.0, 0.08)  # fraction of the area in dense grass patches
    dry_grass: Range = (0.0, 0.6)  # fraction of straw-coloured tufts
    n_shrubs: IntRange = (2, 6)
    shrub_size: Range = (0.4, 1.2)  # m, diameter
    # --- trees ------------------------------------------------------------------
    n_trees: IntRange = (0, 2)
    trunk_radius: Range = (0.08, 0.25)  # m
    canopy_height: Range = (2.0, 3.5)  # m, crown base above ground
    canopy_radius: Range = (1.2, 2.5)  # m
    canopy_density: Range = (0.5, 0.8)  # fraction of vertical sun blocked by a crown
    trunk_rock_similarity: Range = (0.5, 0.9)  # bark colour blend -> rock colour
    trees_inside: float = 0.4  # probability a tree stands inside the area (else at its edge)
    # --- gravel (class gravel, not a sampling target) ---------------------------
    n_gravel_piles: IntRange = (1, 3)
    gravel_pile_radius: Range = (0.4, 1.2)  # m
    gravel_pile_height: Range = (0.08, 0.35)  # m
    gravel_size: Range = (0.02, 0.1)  # m, stone size, log-uniform
    scattered_gravel: Range = (0.0, 6.0)  # loose stones per m^2 over the area
    # --- field confusers a team meets (none in the paper's presets: no draw then) ---
    n_scree_fans: IntRange = (0, 0)  # scree fans (class gravel) coming down from outside the area
    scree_height: Range = (1.2, 2.6)  # m, the fan's rise where it enters the area
    scree_repose_deg: Range = (30.0, 36.0)  # deg, its slope (the angle of repose of loose stones)
    scree_stone_size: Range = (0.03, 0.13)  # m, stone size, log-uniform
    scree_boulders: IntRange = (2, 5)  # boulders (class rock) resting on each fan
    scree_boulder_size: Range = (0.35, 1.1)  # m, longest axis
    scree_boulder_burial: Range = (0.05, 0.2)  # share of a boulder's height sunk into the scree
    n_logs: IntRange = (0, 0)  # fallen logs (class trunk) lying on the ground
    log_radius: Range = (0.08, 0.3)  # m
    log_length: Range = (1.2, 4.0)  # m
    log_weathering: Range = (0.3, 1.0)  # 0: fresh bark colour, 1: silver-grey, bark gone
    n_stumps: IntRange = (0, 0)  # tree stumps (class trunk), drawn from their own stream after everything else
    stump_diameter: Range = (0.2, 0.9)  # m
    stump_height: Range = (0.1, 0.8)  # m above the ground, to the cut
    # how a stump a field team meets differs from an upright sawn cylinder (all 0: the stumps as before, no draw;
    # drawn from each stump's own stream, so its position, size, kind and bark are the same either way)
    stump_tilt_deg: Range = (0.0, 0.0)  # deg, lean of the stump's axis from up (wind-thrown, on a slope)
    stump_collar: Range = (0.0, 0.0)  # m, litter and soil grown up round its foot (class soil), at the stump
    stump_split: float = 0.0  # probability its top is split: one side broken off higher than the other
    stump_flare_gain: Range = (1.0, 1.0)  # x the buttress flare and its reach up the stump (>1: a stronger root collar)
    n_soil_mounds: IntRange = (0, 0)  # smooth soil domes (class soil): spoil heaps, ant and mole hills
    soil_mound_height: Range = (0.2, 0.6)  # m
    soil_mound_radius: Range = (0.5, 1.5)  # m, toe radius
    soil_mound_max_slope_deg: Range = (33.2, 33.2)  # deg, steepest flank (the toe widens to keep under it)
    soil_mound_clods: Range = (0.003, 0.008)  # m, relief of clods and lumps on it (a fresh spoil heap is lumpy)
    # --- domes: low rounded boulders sunk deep (river bars, glacial till; none in the paper's presets) ---
    dome_share: Range = (0.0, 0.0)  # share of the loose blocks that are domes (0: no draw, the blocks as before)
    dome_flatness: Range = (0.3, 0.55)  # vertical / longest axis of the whole boulder, before burial
    dome_burial: Range = (0.4, 0.7)  # buried fraction of its height (past its equator: flanks under 35-60 deg)
    dome_smoothness: float = 0.3  # x rock_roughness, and no cleavage facets (a water- or ice-worn boulder)
    # --- a cobble bed (river bars, till; none in the paper's presets): rough at the cobble scale ---
    bed_cobbles: Range = (0.0, 0.0)  # per m2, cobbles (class gravel) paving the bed (0: no draw, the scene as before)
    bed_cobble_size: Range = (0.04, 0.16)  # m, longest axis, log-uniform
    bed_cobble_reach: float = 0.8  # x a rock's footprint radius: the cobbles lap this far in, burying its rim
    # --- light and camera -----------------------------------------------------
    sun_elevation_deg: Range = (45.0, 70.0)
    sun_azimuth_deg: Range = (0.0, 360.0)
    overcast: Range = (0.0, 0.2)  # 0 clear, 1 no direct sun
    exposure_bias_ev: Range = (0.0, 0.0)  # EV added to auto exposure (>0 saturates)
    exposure_spread_ev: float = 0.3  # EV, std of the per-viewpoint exposure jitter
    white_balance_spread: float = 0.04  # std of log per-channel gains per viewpoint
    sensor_noise: float = 1.0  # scale of read + shot noise (0: none)
    camera_offset: tuple[float, float, float] = (0.05, 0.0, 0.08)  # m, camera in the LiDAR frame
    calibration_error_deg: float = 0.25  # deg, std of the per-viewpoint camera pointing error
    # --- LiDAR and viewpoints -------------------------------------------------
    scan_pattern: str = "rosette"  # "rosette" (Livox Avia-like) or "spinning"
    n_viewpoints: IntRange = (4, 6)
    view_layout: str = "around"  # "around" the area, "along" one side, or "facing" the cliff
    view_distance: Range = (2.0, 4.0)  # m, horizontal distance from the area centre
    lidar_height: Range = (0.5, 0.8)  # m above ground
    view_pitch_deg: Range = (-30.0, -15.0)  # deg, negative looks down
    view_yaw_jitter_deg: float = 20.0  # deg, heading error from the area centre
    view_yaw_offset_deg: float = 0.0  # deg, systematic oblique heading (sign drawn)
    view_wander: float = 0.3  # m, robot motion while scanning from one viewpoint (smears the pattern)
    range_noise: float = 0.01  # m, 1-sigma along the ray
    min_range: float = 0.3  # m
    max_range: float = 15.0  # m
    n_points: int = 100_000  # points in the merged, subsampled map
    density_equalization: float = 0.6  # 0: uniform subsampling, 1: uniform spatial density

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.type in ("Range", "IntRange"):
                value = _as_range(f.name, value, integer=f.type == "IntRange")
                object.__setattr__(self, f.name, value)
        object.__setattr__(self, "extent", _as_range("extent", self.extent, ordered=False))
        object.__setattr__(self, "lithologies", tuple(str(x) for x in self.lithologies))
        if self.soil_color is not None:
            color = tuple(float(c) for c in self.soil_color)
            if len(color) != 3 or not all(0.0 < c <= 1.0 for c in color):
                raise ValueError(f"soil_color must be 3 albedos in (0, 1], got {self.soil_color!r}")
            object.__setattr__(self, "soil_color", color)
        self._check()

    def _check(self) -> None:
        unknown = [x for x in self.lithologies if x not in LITHOLOGY_NAMES]
        if unknown or not self.lithologies:
            raise ValueError(f"lithologies must be a non-empty subset of {LITHOLOGY_NAMES}, got {unknown}")
        if self.scan_pattern not in SCAN_PATTERNS:
            raise ValueError(f"scan_pattern must be one of {SCAN_PATTERNS}, got {self.scan_pattern!r}")
        if self.view_layout not in VIEW_LAYOUTS:
            raise ValueError(f"view_layout must be one of {VIEW_LAYOUTS}, got {self.view_layout!r}")
        if min(self.extent) <= 0 or self.terrain_resolution <= 0:
            raise ValueError("extent and terrain_resolution must be positive")
        if self.n_points < 1:
            raise ValueError(f"n_points must be >= 1, got {self.n_points}")
        if self.range_noise < 0 or self.range_noise > 0.2:
            raise ValueError(f"range_noise must be in [0, 0.2] m, got {self.range_noise}")
        if not 0 < self.min_range < self.max_range:
            raise ValueError("need 0 < min_range < max_range")
        if not 0 <= self.density_equalization <= 1:
            raise ValueError(f"density_equalization must be in [0, 1], got {self.density_equalization}")
        object.__setattr__(self, "camera_offset", tuple(float(c) for c in self.camera_offset))
        if len(self.camera_offset) != 3 or self.calibration_error_deg < 0:
            raise ValueError("camera_offset must be 3 numbers and calibration_error_deg >= 0")
        if self.view_wander < 0:
            raise ValueError("view_wander must be >= 0")
        if self.rock_field_radius is not None and self.rock_field_radius <= 0:
            raise ValueError("rock_field_radius must be positive")
        if self.n_viewpoints[0] < 1:
            raise ValueError("need at least one viewpoint")
        if self.rock_size[0] <= 0 or self.gravel_size[0] <= 0 or self.outcrop_size[0] <= 0:
            raise ValueError("sizes must be positive")
        for name in ("meadow_cover", "soil_rock_similarity", "hard_soil_rock_similarity", "trunk_rock_similarity",
                     "overcast", "canopy_density", "dry_grass", "lichen_cover", "rock_burial"):
            lo, hi = getattr(self, name)
            if lo < 0 or hi > 1:
                raise ValueError(f"{name} must lie in [0, 1], got {(lo, hi)}")
        if self.canopy_density[1] >= 1:
            raise ValueError("canopy_density must be < 1")
        for name in ("cliff_ledge_fraction", "cliff_ledge_vegetation", "cliff_moss_cover", "tall_block_depth",
                     "log_weathering", "dome_share", "dome_burial"):
            lo, hi = getattr(self, name)
            if lo < 0 or hi > 1:
                raise ValueError(f"{name} must lie in [0, 1], got {(lo, hi)}")
        if not 0 <= self.cliff_drystone <= 1:
            raise ValueError(f"cliff_drystone must be a probability, got {self.cliff_drystone}")
        if min(self.tall_block_width[0], self.tall_block_height[0], self.slab_width[0], self.slab_thickness[0]) <= 0:
            raise ValueError("block and slab sizes must be positive")
        if not 0 < self.scree_repose_deg[0] <= self.scree_repose_deg[1] < 60:
            raise ValueError(f"scree_repose_deg must lie in (0, 60), got {self.scree_repose_deg}")
        if min(self.scree_height[0], self.scree_stone_size[0], self.scree_boulder_size[0], self.log_radius[0],
               self.log_length[0], self.soil_mound_height[0], self.soil_mound_radius[0], self.stump_diameter[0],
               self.stump_height[0]) <= 0:
            raise ValueError("scree, log, stump and soil-mound sizes must be positive")
        if not 0 <= self.scree_boulder_burial[0] <= self.scree_boulder_burial[1] < 1:
            raise ValueError(f"scree_boulder_burial must lie in [0, 1), got {self.scree_boulder_burial}")
        if not 0 < self.soil_mound_max_slope_deg[0] <= self.soil_mound_max_slope_deg[1] < 80:
            raise ValueError(f"soil_mound_max_slope_deg must lie in (0, 80), got {self.soil_mound_max_slope_deg}")
        if not 0 <= self.stump_split <= 1 or self.stump_collar[0] < 0 or self.stump_flare_gain[0] <= 0:
            raise ValueError("stump_split must be a probability, stump_collar >= 0 and stump_flare_gain > 0")
        if not 0 <= self.stump_tilt_deg[0] <= self.stump_tilt_deg[1] < 45:
            raise ValueError(f"stump_tilt_deg must lie in [0, 45), got {self.stump_tilt_deg}")
        if self.bed_cobbles[0] < 0 or self.bed_cobble_size[0] <= 0 or not 0 < self.bed_cobble_reach <= 1.5:
            raise ValueError("bed_cobbles must be >= 0, bed_cobble_size > 0 and bed_cobble_reach in (0, 1.5]")
        if self.dome_flatness[0] <= 0 or self.dome_smoothness < 0:
            raise ValueError("dome_flatness must be positive and dome_smoothness >= 0")
        if self.soil_mound_clods[0] < 0:
            raise ValueError("soil_mound_clods must be >= 0")
        if self.cliff:
            if not 0 < self.cliff_dip_deg[0] <= self.cliff_dip_deg[1] <= 90:
                raise ValueError(f"cliff_dip_deg must lie in (0, 90], got {self.cliff_dip_deg}")
            if self.cliff_height[0] <= 0 or self.cliff_length[0] <= 3 or self.cliff_bed_thickness[0] < 0.05:
                raise ValueError("cliff_height must be > 0, cliff_length > 3 m and cliff_bed_thickness >= 0.05 m")
            if not 0 < self.cliff_offset < self.extent[1] / 2 - 1.0:
                raise ValueError("cliff_offset must leave >= 1 m of terrain behind the face")
        elif self.view_layout == "facing":
            raise ValueError('view_layout "facing" needs cliff = True')

    def replace(self, **changes: Any) -> SceneSpec:
        """A copy with some knobs changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (tuples become lists)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SceneSpec:
        """Inverse of :meth:`to_dict`; unknown keys raise ValueError."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown SceneSpec keys: {unknown}")
        return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()})


def _as_range(name: str, value: Any, *, integer: bool = False, ordered: bool = True) -> tuple:
    if np.ndim(value) == 0:
        value = (value, value)
    value = tuple(value)
    if len(value) != 2:
        raise ValueError(f"{name} must be a scalar or a (lo, hi) pair, got {value!r}")
    if integer:
        if any(int(v) != v for v in value):
            raise ValueError(f"{name} must be integers, got {value!r}")
        value = (int(value[0]), int(value[1]))
        if value[0] < 0:
            raise ValueError(f"{name} must be >= 0, got {value!r}")
    else:
        value = (float(value[0]), float(value[1]))
    if not all(np.isfinite(value)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if ordered and value[0] > value[1]:
        raise ValueError(f"{name} must be (lo, hi) with lo <= hi, got {value!r}")
    return value


# --------------------------------------------------------------------------- presets

_S1 = SceneSpec(
    name="S1",
    extent=(8.0, 8.0),
    rock_size=(0.25, 1.3),
    rock_cover=(0.36, 0.52),
    n_outcrops=(0, 2),
    sun_elevation_deg=(55.0, 72.0),
    overcast=(0.0, 0.15),
    exposure_bias_ev=(0.0, 0.4),
    n_viewpoints=(5, 7),
    view_distance=(1.8, 3.2),
    view_pitch_deg=(-38.0, -22.0),
    n_trees=(0, 1),
    n_points=96_788,
)

_S2 = SceneSpec(
    name="S2",
    extent=(13.0, 13.0),
    terrain_resolution=0.09,
    rock_size=(0.3, 1.5),
    rock_cover=(0.24, 0.36),
    n_outcrops=(1, 3),
    outcrop_size=(2.0, 4.5),
    sun_elevation_deg=(10.0, 22.0),
    overcast=(0.0, 0.1),
    exposure_bias_ev=(-0.2, 0.3),
    n_viewpoints=(4, 6),
    view_distance=(4.5, 6.5),
    view_pitch_deg=(-16.0, -6.0),
    n_gravel_piles=(2, 4),
    n_hard_soil=(2, 5),
    n_trees=(0, 2),
    grass_density=(0.3, 1.2),
    max_range=20.0,
    n_points=92_376,
)

_S3 = SceneSpec(
    name="S3",
    extent=(10.0, 10.0),
    rock_size=(0.25, 1.3),
    rock_cover=(0.34, 0.48),
    sun_elevation_deg=(35.0, 55.0),
    overcast=(0.25, 0.55),
    n_trees=(2, 4),
    trees_inside=0.7,
    canopy_radius=(1.6, 2.8),
    canopy_density=(0.55, 0.85),
    n_viewpoints=(6, 9),
    view_layout="along",
    view_distance=(2.5, 4.0),
    view_pitch_deg=(-24.0, -10.0),
    view_yaw_jitter_deg=8.0,
    view_yaw_offset_deg=22.0,
    n_points=101_540,
)

_HARD = {
    "low_sun": _S1.replace(name="low_sun", sun_elevation_deg=(5.0, 12.0), overcast=(0.0, 0.0),
                           exposure_bias_ev=(0.2, 0.6)),
    "soil_like_rock": _S1.replace(name="soil_like_rock", soil_rock_similarity=(0.85, 1.0),
                                  hard_soil_rock_similarity=(0.85, 1.0), n_hard_soil=(2, 5)),
    "heavy_vegetation": _S1.replace(name="heavy_vegetation", grass_density=(4.0, 7.0), n_shrubs=(6, 12),
                                    meadow_cover=(0.15, 0.3),
                                    n_trees=(1, 3), dry_grass=(0.2, 0.8)),
    "noisy": _S1.replace(name="noisy", range_noise=0.03),
}

# Issue 9: rocks and viewpoints the paper's presets never make (see the module docstring).
_WIDER = {
    "blocks": _S1.replace(name="blocks", extent=(10.0, 10.0), n_tall_blocks=(3, 7), n_slabs=(1, 3),
                          tall_block_width=(0.8, 1.5), tall_block_height=(0.5, 1.0), terrain_slope=(0.0, 0.02),
                          terrain_relief=(0.02, 0.08),
                          n_rocks=(3, 20), rock_cover=(0.12, 0.22), n_outcrops=(0, 0), n_trees=(1, 3),
                          trees_inside=0.6, n_shrubs=(3, 7), lidar_height=(0.4, 0.6), view_distance=(2.6, 3.6),
                          view_pitch_deg=(-10.0, 0.0), n_viewpoints=(4, 6), scan_pattern="spinning",
                          n_points=100_000),
    "slabs": _S1.replace(name="slabs", n_slabs=(4, 8), n_rocks=(2, 15), rock_cover=(0.1, 0.2), n_outcrops=(0, 0),
                         n_gravel_piles=(2, 3), n_hard_soil=(2, 4), view_pitch_deg=(-25.0, -10.0),
                         n_points=90_000),
    "low_sensor": _S1.replace(name="low_sensor", n_tall_blocks=(1, 3), n_slabs=(1, 3), rock_cover=(0.2, 0.35),
                              lidar_height=(0.3, 0.5), view_pitch_deg=(-12.0, -2.0), n_points=90_000),
    # low rounded boulders sunk past their equator (river bars, glacial till) among the heaps they must be told
    # from: gravel piles and soil mounds of the same height and slopes
    "domes": _S1.replace(name="domes", extent=(10.0, 10.0), dome_share=(0.5, 0.8), rock_size=(0.4, 1.5),
                         rock_cover=(0.15, 0.28), n_rocks=(6, 30), n_outcrops=(0, 0), rock_roughness=(0.005, 0.025),
                         n_gravel_piles=(2, 4), gravel_pile_height=(0.1, 0.35), n_soil_mounds=(1, 3),
                         soil_mound_height=(0.15, 0.45), soil_mound_max_slope_deg=(25.0, 40.0),
                         soil_mound_clods=(0.003, 0.02), view_pitch_deg=(-28.0, -8.0), n_points=100_000),
    # wide low boulders on a rough cobble bed (a river bar's big grains, till): 1-2 m wide, 0.1-0.3 m showing, their
    # rims buried in cobbles, among low cobble bars (gravel piles) and sandy swells paved with the same cobbles
    "river_bed": _S1.replace(name="river_bed", extent=(10.0, 10.0), terrain_relief=(0.02, 0.06),
                             dome_share=(0.7, 0.9), dome_flatness=(0.2, 0.35), dome_burial=(0.5, 0.7),
                             rock_size=(0.5, 2.0), rock_cover=(0.12, 0.22), n_rocks=(5, 16), n_outcrops=(0, 0),
                             rock_roughness=(0.005, 0.02), n_gravel_piles=(1, 3), gravel_pile_radius=(0.6, 1.5),
                             gravel_pile_height=(0.08, 0.25), scattered_gravel=(20.0, 40.0), n_hard_soil=(0, 0),
                             n_soil_mounds=(1, 3), soil_mound_height=(0.1, 0.3), soil_mound_radius=(0.8, 1.6),
                             soil_mound_max_slope_deg=(12.0, 25.0), n_shrubs=(0, 2), n_trees=(0, 0),
                             grass_density=(0.2, 1.0), meadow_cover=(0.0, 0.0), soil_rock_similarity=(0.5, 0.9),
                             bed_cobbles=(120.0, 200.0), bed_cobble_size=(0.05, 0.2), lidar_height=(0.5, 0.8),
                             scan_pattern="spinning", view_pitch_deg=(-22.0, -8.0), n_points=100_000),
    "outcrop": SceneSpec(name="outcrop", extent=(24.0, 14.0), terrain_resolution=0.1, cliff=True,
                         cliff_offset=3.5, cliff_length=(14.0, 20.0), cliff_height=(3.0, 6.0), cliff_talus_height=(0.15, 0.6),
                         cliff_drystone=0.5, lithologies=("sandstone", "limestone", "granite"),
                         lithologies_per_scene=(1, 1), rock_field_radius=2.0, n_rocks=(2, 8),
                         rock_cover=(0.02, 0.06), n_outcrops=(0, 0), n_gravel_piles=(0, 2), n_hard_soil=(0, 1),
                         n_shrubs=(2, 6), n_trees=(0, 2), trees_inside=0.3, view_layout="facing",
                         view_distance=(3.0, 6.0), view_pitch_deg=(6.0, 18.0), view_yaw_jitter_deg=12.0,
                         lidar_height=(0.5, 0.8), n_viewpoints=(4, 6), max_range=25.0, n_points=120_000),
}

# Issue 9: what a field team meets that is NOT rock and that the presets above never make (see the module
# docstring): scree at its angle of repose with boulders resting on it; fallen logs, soil mounds, dense shrubs.
# the forest floor: the "forest" preset, and the floor "forest_sparse" scans sparse and noisy
_FOREST = _S3.replace(name="forest", n_logs=(2, 5), log_radius=(0.08, 0.4), log_length=(0.8, 4.0),
                      n_soil_mounds=(2, 5), soil_mound_max_slope_deg=(28.0, 40.0), soil_mound_clods=(0.003, 0.03),
                      n_shrubs=(8, 14), shrub_size=(0.5, 1.6), n_trees=(3, 6), trees_inside=0.8, n_rocks=(3, 12),
                      rock_cover=(0.04, 0.1), n_outcrops=(0, 1), grass_density=(2.0, 5.0),
                      meadow_cover=(0.05, 0.15), n_gravel_piles=(0, 1), n_stumps=(2, 5), n_points=100_000)

_CONFUSERS = {
    "scree": _S1.replace(name="scree", extent=(11.0, 11.0), n_scree_fans=(1, 2), n_rocks=(4, 16),
                         rock_cover=(0.08, 0.16), n_outcrops=(0, 0), n_gravel_piles=(2, 4),
                         gravel_pile_radius=(0.5, 1.4), gravel_pile_height=(0.15, 0.45), n_trees=(0, 1),
                         n_shrubs=(2, 5), view_layout="along", view_distance=(2.0, 3.5),
                         view_pitch_deg=(-24.0, -8.0), view_yaw_jitter_deg=12.0, n_viewpoints=(4, 6),
                         n_points=100_000),
    # a talus slope as a field team meets it: blocks 0.3-1.5 m, up to 45 % sunk in the scree, on 20-36 deg
    "talus": _S1.replace(name="talus", extent=(11.0, 11.0), n_scree_fans=(1, 2), n_rocks=(2, 8),
                         rock_cover=(0.04, 0.1), n_outcrops=(0, 0), n_gravel_piles=(0, 2),
                         gravel_pile_radius=(0.5, 1.4), gravel_pile_height=(0.15, 0.45), n_trees=(0, 1),
                         n_shrubs=(1, 4), scree_repose_deg=(20.0, 36.0), scree_boulders=(3, 6),
                         scree_boulder_size=(0.3, 1.5), scree_boulder_burial=(0.1, 0.45), view_layout="along",
                         view_distance=(2.0, 3.5), view_pitch_deg=(-24.0, -8.0), view_yaw_jitter_deg=12.0,
                         n_viewpoints=(4, 6), n_points=100_000),
    "forest": _FOREST,
    # the forest's stumps and logs in a sparse, noisy scan: 2 cm range noise, 2-3 stations of a spinning LiDAR;
    # its stumps as a field team meets them: leaning, split, flared, grown into litter
    "forest_sparse": _FOREST.replace(name="forest_sparse", range_noise=0.02, scan_pattern="spinning",
                                     n_viewpoints=(2, 3), lidar_height=(0.4, 0.9), stump_tilt_deg=(0.0, 20.0),
                                     stump_collar=(0.0, 0.2), stump_split=0.3, stump_flare_gain=(1.0, 1.6)),
    # a river gravel bar at robot height: boulders among a cobble-and-pebble bed, grey driftwood (whole
    # trunks and broken pieces, bark gone), a stump or root plate left by the last flood, little vegetation
    "river_bar": _S1.replace(name="river_bar", extent=(11.0, 11.0), terrain_relief=(0.02, 0.08),
                             n_rocks=(4, 14), rock_size=(0.3, 1.4), rock_cover=(0.08, 0.18), n_outcrops=(0, 0),
                             rock_roughness=(0.005, 0.02), n_gravel_piles=(2, 5), gravel_pile_radius=(0.5, 1.5),
                             gravel_pile_height=(0.05, 0.2), scattered_gravel=(20.0, 40.0), n_hard_soil=(0, 1),
                             n_logs=(3, 6), log_radius=(0.05, 0.3), log_length=(0.4, 3.5), log_weathering=(0.85, 1.0),
                             trunk_rock_similarity=(0.6, 0.95), n_stumps=(0, 2), n_trees=(0, 1), trees_inside=0.2,
                             n_shrubs=(1, 4), grass_density=(0.2, 1.0), meadow_cover=(0.0, 0.0),
                             soil_rock_similarity=(0.5, 0.9), lidar_height=(0.5, 0.8), scan_pattern="spinning",
                             view_layout="along", view_distance=(2.0, 4.0), view_pitch_deg=(-14.0, -4.0),
                             n_viewpoints=(4, 6), n_points=100_000),
}

_PRESETS: dict[str, SceneSpec] = {"S1": _S1, "S2": _S2, "S3": _S3, **_HARD, **_WIDER, **_CONFUSERS}

PRESETS: list[str] = list(_PRESETS)


def preset_spec(name: str) -> SceneSpec:
    """The SceneSpec of a named preset (``PRESETS`` lists the names)."""
    try:
        return _PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown scene preset {name!r}; known: {', '.join(PRESETS)}") from None
