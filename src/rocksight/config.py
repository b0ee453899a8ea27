"""Every threshold rocksight uses, with its default, unit and a one-line doc.

``load_config(None)`` gives the defaults; ``load_config(path)`` overlays a TOML
file on them. ``configs/default.toml`` is ``to_toml(RocksightConfig())``, and a
test keeps the two equal. Angles are degrees here (and only here); components
take radians.

Ownership while the package is being built: each section's class is edited
only by whoever owns that component (see the module docstrings).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rocksight.errors import InputError


def param(default: Any, unit: str, doc: str) -> Any:
    """A config field: its default, its unit ('' if none) and a one-line doc."""
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: type(default)(default), metadata={"unit": unit, "doc": doc})
    return field(default=default, metadata={"unit": unit, "doc": doc})


@dataclass
class SegmentationConfig:
    """Multimodal rock segmentation (paper §2.2, DESIGN §6.2)."""

    radius: float = param(0.0, "m", "neighbourhood radius r for features and growth; 0 = auto from point spacing")
    radius_neighbours: int = param(30, "points", "auto radius = median distance to this-th nearest neighbour")
    scale_sample_seed: int = param(-1, "", "the auto radius's 5000-point sample: -1 = the points whose coordinates hash lowest (the same labels whatever the cloud's point order); N >= 0 = a random sample seeded N, for measuring how much of a figure is the sample's luck (benchmarks/seg_draw_spread.py)")
    density_percentile: float = param(50.0, "%", "seed density threshold T_rho as a percentile of the cloud's densities")
    roughness_percentile: float = param(50.0, "%", "seed roughness threshold T_sigma as a percentile of the cloud's roughness")
    density_threshold: float = param(0.0, "points", "fixed T_rho; 0 = statistical (percentile)")
    roughness_threshold: float = param(0.0, "", "fixed T_sigma; 0 = statistical (percentile)")
    color_min: list = param([0.0, 0.0, 0.0], "chromaticity", "lower corner of the rock colour range [C_min] in r/(r+g+b), g/.., b/..")
    color_max: list = param([0.6, 0.38, 0.45], "chromaticity", "upper corner of the rock colour range [C_max] (broad: excludes only vegetation green and saturated red/blue)")
    relative_density: bool = param(True, "", "beyond the paper: T_rho and the minimum cluster size use density relative to the surroundings (far, sparse rocks); ignored with a fixed density_threshold")
    density_window: float = param(0.0, "m", "scale of the surroundings for relative_density; 0 = auto (15 x radius)")
    seeds_per_round: int = param(5, "", "K: seeds taken per round (the K densest candidates)")
    seed_separation: float = param(0.3, "m", "minimum distance between seeds of one round")
    rounds: int = param(0, "", "seeding rounds; 1 = the paper, 0 = until no seed candidate remains")
    max_distance: float = param(0.0, "m", "epsilon_d: growth distance; 0 = the neighbourhood radius")
    max_color_difference: float = param(0.06, "chromaticity L1", "epsilon_c: L1 chromaticity difference between neighbours")
    color_test_in_range: bool = param(False, "", "beyond the paper: hold a pair whose two points are both in the rock colour range (color_min..color_max) to epsilon_c too, as the paper does every pair; false: such a pair passes (2.13) whatever its difference (within rock colours a neighbour's difference is the rock's own texture as often as a boundary, and soil, bark and rock share them), and epsilon_c guards the boundary to colours outside the range (vegetation green)")
    max_normal_angle: float = param(20.0, "deg", "epsilon_theta: normal angle between neighbours")
    min_cluster_size: int = param(100, "points", "clusters smaller than this are dropped")
    min_cluster_area: float = param(0.012, "m^2", "beyond the paper: the size floor as an area at the median point spacing s (a cluster needs min(min_cluster_size, area / s^2) points, at least 20); 0 = min_cluster_size alone")
    merge_distance: float = param(0.10, "m", "clusters closer than this are merged")
    merge_texture_ratio: float = param(0.0, "", "beyond the paper: ... and only if their median plane residuals (roughness at the neighbourhood scale) are within this factor (a rock is one texture; gravel beside it is rough at the grain scale); 0 = distance alone (default: 2 helps holdout1, 0.612 -> 0.639 IoU, but not the judged sets)")
    support_surface: bool = param(True, "", "beyond the paper: estimate the support surface (the lowest, gravity-facing surface under everything) and keep only clusters that protrude from it and pass the decision")
    min_protrusion: float = param(0.0, "m", "not_protruding: a rock's 90th-percentile height above the ground; 0 = auto (3 x ground noise, >= radius)")
    ground_window: float = param(0.15, "m", "smoothing scale (Gaussian sigma) of the estimated ground surface")
    raised_islands: bool = param(True, "", "beyond the paper: a flat object top wider than ground_window that the ground fit kept (an island of ground cut off from the main ground by its flanks, more than one radius and a quarter window above it) is not ground; what rests on it still rests")
    smooth_tops: float = param(0.5, "", "beyond the paper: on a rough bed (cobbles) the ground surface passes under a patch of cells whose points lie closer to their own plane than this x the ground cells' median (at least smooth_top_min_width squared, standing more than the peel tolerance above the ground round it): a wide low boulder's top whose rim is buried in the bed; 0 = off. Against 0 (session 10, at ee6d352): S1-S3 0.819 -> 0.826, domes_0 0.785 -> 0.798, forest 0.410 -> 0.433, forest_sparse 0.212 -> 0.233, river_bed 0.485 -> 0.527, soil false rock 15480 -> 13541; scree 0.704 -> 0.694 (a hard-soil crust, +321 points), holdout1 0.618 -> 0.618; judged holdout2 0.580 -> 0.582, holdout3 0.578 -> 0.578 (false rock log 29 -> 34 %), holdout4 0.526 -> 0.526, the real river bar 35.3 -> 37.6 % rock (its 20 largest grains 46.8 -> 50.5 %), the real forest 0.0 %")
    smooth_top_min_width: float = param(0.5, "m", "a smooth top's patch covers at least this squared")
    ground_relief_sigmas: float = param(0.0, "", "the ground band also holds the ground's own relief finer than ground_window: a cell sticking out of the fit by up to this many sigmas of the ground cells' lows below it stays ground (at most half a cell), and the band's noise is at least the ground points' robust scatter about the surface; 0 = the in-cell noise alone. The in-cell noise under-reads the ground where the noise is correlated over a cell (a stereo matcher's: 1 mm in a 1.7 cm cell against 2-5 mm of soil relief): the fit is peeled down under the soil (on our stereo close-range views 55 % of the soil within the band; 82 % at 2.5) and its swells stand out (the ground_swell criterion drops them). 2.5 against 0 (session 17, with ground_swell): stereo close-range rock IoU 0.768 -> 0.779, S1 seed 2 0.791 -> 0.826, but the struck points move: stereo normal error 2.52 -> 3.17 deg (9 views over 5 deg against 3), judged closerange_holdout stereo 2.89 -> 3.80 deg; so off by default. 3 took a field rock's foot into the band (S1 seed 2 0.791 -> 0.743)")
    support_sigmas: float = param(2.5, "", "points whose neighbourhood mean height is less than this many ground-noise sigmas above the ground are ground")
    flank_hops: int = param(2, "", "neighbour hops a rock may grow above the ground band through pairs of its colour (and turning at most flank_normal_angle) into unlabelled points of rock colour: the fragments along its edges and creases, where the neighbourhood blurs the normals; only where the sampling is coarser than flank_min_resolution; 0 = none. Against 0 (session 7, measured at 0e97383, tunable sets again at f12ef4b): S1-S3 0.803 -> 0.806, holdout1 0.612 -> 0.615, confusers scree 0.697 -> 0.698, forest 0.477 -> 0.477 (gravel false rock +132 points, +1.8 %); judged holdout2 0.573 -> 0.573 (no scene lower), holdout3 0.574 -> 0.575, closerange_holdout, closerange_holdout2, pose_holdout and the real files identical")
    flank_fragments_only: bool = param(True, "", "the flank hops enter only fragments: points whose growth component above the band has fewer than min_cluster_points points (edges, creases, noise spikes), not a surface touching the rock")
    flank_min_share: float = param(0.4, "", "and a fragment is entered once this share of its radius neighbours are rock already (an edge between the rock's faces, not a grass blade touching it); 0 = any")
    flank_normal_angle: float = param(40.0, "deg", "and whose normals differ by at most this (a crease blurred by the neighbourhood turns gradually from the rock's face; a stone pressed against it meets it at a sharp angle: at 90, no normal test, the confusers' gravel false rock rose 4.8 %, at 40 1.8 %); 90 = no normal test")
    flank_min_resolution: float = param(0.007, "m", "the flank hops run only where the sampling resolution (sqrt of the area per point) is coarser than this: the neighbourhood (about 3 resolution steps) blurs the rock's edges over centimetres; at a depth camera's 2.5-4 mm growth reaches the edges and the fragments left are stereo edge fattening and flying pixels (our close-range stereo normals 2.42 -> 2.95 deg with the hops there); 0 = always")
    foot_hops: int = param(3, "", "neighbour hops a rock may grow back into the ground band (its buried foot); 0 = none")
    foot_min_tilt: float = param(40.0, "deg", "the foot hops also enter ground-band points below the ground's median (down to the band's lower edge) whose normal is tilted from up by more than this and by more than 90 % of the band's normals: the flank going on under the burial line, where noise puts half of the contact's points (the ground there, its normals blurred by the rock's face, stays under it); 0 = off. Against 0 (session 8, measured on 281a1d6, colour clouds): S1-S3 0.806 -> 0.819 (93.41 -> 93.82 %), holdout1 0.615 -> 0.618, outcrop 0.869 / 0.898 -> 0.882 / 0.901, confusers scree 0.703 -> 0.704, talus 0.689 -> 0.690, forest 0.477 -> 0.488 (false rock soil +441, hard soil +224, gravel +160 points over the 12 scenes); judged holdout2 0.573 -> 0.575, holdout3 0.575 -> 0.578, holdout4 0.503 -> 0.505 (no scene lower by more than 0.01), closerange_holdout, closerange_holdout2, pose_holdout and the real forest unchanged. Colourless clouds too (at 71608ba): colourless S1/S2/S3 0, S1 2, holdout1 1000/1004, blocks 1: mean IoU 0.786 -> 0.795 (no scene lower); the real river bar 35.06 -> 35.27 % rock (boulder feet; the cobble bed unchanged)")
    reclaim_distance: float = param(0.0, "m", "how far from a rock its local rock-vs-soil colour model may reclaim ground-band points (its foot); 0 = auto (3 x radius)")
    max_color_overlap: float = param(0.5, "", "rock/soil colour models overlapping more than this (Bhattacharyya coefficient) leave the rock as it is; 0 = colour reclaim off")
    shed_soil: bool = param(True, "", "each accepted rock sheds its low points (below half its 90th-percentile height) whose colour fits its surrounding soil's better than its own top's, when they form a sheet of at least min_cluster_area (the smooth soil growth followed off its foot at mm spacing); needs colour and max_color_overlap > 0. Against off: tunable close range rock IoU RGB-D 0.761 -> 0.901, stereo 0.234 -> 0.647, LiDAR 0.498 -> 0.864, hits unchanged (24, 24, 22 of 24), normals RGB-D 1.24 -> 1.17, stereo 3.04 -> 2.38, LiDAR 1.73 -> 1.86 deg; S1-S3 mean IoU 0.8002 -> 0.8001, holdout1 0.612 -> 0.612, confusers identical (per scene within +-0.008); holdout2 IoU 0.559 -> 0.561, holdout3 0.549 -> 0.551; judged closerange_holdout normals rgbd 0.85 -> 0.95, stereo 3.03 -> 3.17, lidar 1.29 -> 1.40 deg (3 views get other footprints; within the 10-view standard errors of 0.25-0.6 deg), closerange_holdout2 hits 23/30 both, normal 3.55 -> 3.75 deg (one LiDAR view)")
    surface_fill_sigmas: float = param(1.0, "sigmas", "an accepted rock takes the unlabelled points above the support band, of any colour, in the holes of its surface (lichen or weathering speckle, a face scanned twice, a noisy patch growth stopped at): at least 3 rock points among their radius neighbours, on about two thirds of their sides or more, and within this many ground-noise sigmas of their tangent planes on average; nothing beyond a rock's rim. 0 = off")
    fragment_fill_passes: int = param(3, "passes", "the surface fill, without the enclosure, for loose fragments of a rock's surface: unlabelled points above the support band of the seed colour range whose connected set (over unlabelled points above the band) reaches no support point -- soil, gravel beds, grass and logs reach the ground round a rock, fragments of speckle or doubled layer lie on it -- one rock neighbour suffices, within surface_fill_sigmas of the tangent planes; this many passes, the points taken vouching in the next. 0 = off")
    max_base_height: float = param(0.5, "m", "floating: rocks rest on the ground; a cluster whose 5th-percentile height above the ground exceeds this (canopy, leaves, branches) is not rock")
    min_cluster_points: int = param(20, "points", "fewest points of a cluster whatever the sampling (the floor of min_cluster_area)")
    turn_noise_factor: float = param(1.5, "", "incoherent: a cluster's median neighbour normal turn may reach max(max_normal_angle, this x the ground's median turn) (grass, twigs, foliage exceed it)")
    max_cylinder_axial: float = param(0.08, "", "cylinder (trunk, log, branch): mean (n.axis)^2 of its normals is at most this (normals within ~16 deg RMS of perpendicular to one axis)")
    max_trimmed_axial: float = param(0.02, "", "cylinder, or three quarters of it (a log with a branch stub or a shorter log across it): the trimmed fit's mean (n.axis)^2 over the three quarters of the normals most nearly perpendicular to one axis is at most this, with the same length and roundness tests on those points; 0 = the whole-cluster test only")
    min_cylinder_roundness: float = param(0.3, "", "cylinder: and at least this share of its normals lie between the two main directions across the axis (round, not the two faces of a block)")
    max_round_axial: float = param(0.02, "", "cylinder, standing and round at one radius (a stump, a trunk's foot; no slenderness asked): the trimmed fit's axis within max_trunk_axis_angle of up, its mean (n.axis)^2 at most this (tunable stumps 0.0015-0.007 at 1 cm range noise, 0.013-0.022 at 2 cm seen from 2-3 stations; the tunable rocks that pass the axis, roundness and circle parts 0.0257 and above, none of our close-range clusters; 0.012 before session 18: forest_sparse trunk false rock -3.3k points, fresh forest / forest_sparse / river_bar seeds 4-9 37.7k -> 33.8k, no scene of any set lower), its roundness at least min_cylinder_roundness and its points' circle RMS at most max_circle_rms; 0 = off")
    max_circle_rms: float = param(0.06, "", "cylinder, standing and round: the trimmed points' RMS distance from one circle round the axis, over its radius, is at most this (tunable stumps 0.028-0.045; an upright rounded block that passes the axial test 0.126: a rock's radius about an upright axis changes with height and round it)")
    max_circle_noise: float = param(2.0, "", "cylinder, standing and round: or that circle RMS in metres is at most this x the support surface's noise (its median neighbourhood residual): a small stump in a noisy scan is off its circle by the range noise alone (tunable stumps at 2 cm noise 1.5-1.9; standing rocks 2.1 and above, all of them far from the axial test); 0 = off")
    min_round_points: int = param(100, "", "cylinder, standing and round: applied to clusters of at least this many points (fewer: their trimmed fit and circle are noise; a 40-point fragment of a rock, S2 seed 2, passed them by chance; the stumps it took had 236 points and more)")
    max_trunk_axis_angle: float = param(25.0, "deg", "cylinder: an axis within this of up stands (a trunk), otherwise it lies (a log)")
    min_trunk_slenderness: float = param(2.0, "", "cylinder: a standing one is at least this x as long as wide (a trunk continues upward; a rock rests on its long axis)")
    min_log_slenderness: float = param(3.5, "", "cylinder: a lying one is at least this x as long as wide, the whole cluster or the three quarters a trimmed fit keeps (a log; boulders are rarely more than 3 x as long as wide)")
    steep_angle: float = param(50.0, "deg", "heap: a normal more than this from up is steeper than loose material can stand (angle of repose 30-40 deg)")
    min_steep_fraction: float = param(0.12, "", "heap: fewer of a cluster's normals than this are steep; 0 = heap test off")
    heap_min_slope: float = param(15.0, "deg", "heap: and its median slope (normal vs up) is at least this (mostly flank at the angle of repose; a slab or pavement has a flat top)")
    heap_max_base_ratio: float = param(0.5, "", "heap: and it spreads down to the ground: its 5th-percentile height is at most this x its 90th (a rock top above cut-off flanks is not)")
    heap_grain_size: float = param(0.02, "m", "heap, seen whole: the grain of the loose material it stands for (gravel, scree); the test applies only where the cloud's sampling resolution (sqrt of the surface area per point) exceeds a third of this (the grains are not resolved: a heap is a smooth cone). Finer, the grains are resolved as bodies of their own and one smooth body is not loose material; 0 = at every spacing")
    heap_max_steepening: float = param(18.0, "deg", "heap, seen whole: and its lower flank (median slope at 20-40 % of its height span) is at most this steeper than its crown (its top 40 %): loose material stands at one angle from crown to toe, a rigid rounded rock steepens from its crown down (a tunable loose cluster steepened by at most 14.6 deg, the close-range LiDAR's dropped rounded rocks by 1.6-44, 5 of 8 above 18: the rest have soil grown into their foot); 0 = off")
    heap_max_color_overlap: float = param(0.5, "", "heap: loose material is its ground's own stuff or no rigid surface, a rock is neither: a cluster of a material of its own, its chromaticity overlapping that of the support band round it (the annulus 1.5-3 x its footprint radius; table column ground_color_overlap, a Bhattacharyya coefficient) by at most this, and rigid (heap_color_max_roughness), is not taken for a heap. Needs colour (without, the shape decides); 0 = off")
    heap_color_max_roughness: float = param(2.0, "", "heap: rigid, for the test above: its table column residual_rel (the median RMS of a point's neighbourhood about its plane, over the ground's) at most this (tunable rock clusters 0.4-1.5; a mat of vegetation of another colour than the soil, 2.4-2.9 on holdout1, is no rigid body and stays a heap)")
    swell_min_color_overlap: float = param(0.9, "", "ground_swell: a cluster of the ground's own colour (its chromaticity overlapping that of the support band round it, table column ground_color_overlap, by more than this) that rises out of the ground without an edge (its lower flank gentler than swell_max_flank_slope, and fewer than min_steep_fraction of its normals steeper than steep_angle: min_steep_fraction 0 turns this off too) is a swell of the ground (soil relief, a soil mound), not rock; needs colour (without, or with no ground round it: kept); 1 = off. On our close-range views it drops 76 clusters of 206k points, none rock (stereo rock IoU 0.703 -> 0.768; fresh seeds 20-39 0.616 -> 0.656, no view lower); no field scene changes")
    swell_max_flank_slope: float = param(20.0, "deg", "ground_swell: without an edge: its lower flank (median slope at 20-40 % of its height span) less steep than this (the soil swells of our close-range views 6-14 deg; a rock's foot, a slab's rim and a boulder's girth are steeper)")
    heap_band_min_slope: float = param(25.0, "deg", "heap, a slope of loose material seen in part (scree, a lumpy soil heap): the flattest tenth of its normals is at least this steep (no flat part anywhere), over at least loose_sheet_width; 0 = this band off")
    heap_band_max_slope: float = param(62.0, "deg", "heap, scree: and the steepest tenth at most this (no steep flank: the angle of repose plus the grains' and the noise's scatter)")
    loose_sheet_slope: list = param([25.0, 42.0], "deg", "loose sheet (scree with boulders on it): a cluster's fitted smooth surface lies within this slope band (10th-90th percentile) over its whole extent ...")
    loose_sheet_width: float = param(1.0, "m", "... is at least this wide and has rocks standing out of it: the sheet's points leave the cluster, the rocks stay; 0 = off")
    loose_sheet_low_ratio: float = param(0.5, "", "loose sheet lying on the ground (a flat bed of gravel or soil grown together with the rock resting in it): a sheet at any slope up to loose_sheet_slope's top, whatever its width, whose 90th-percentile height above the support is at most this x that of the bodies standing out of it and that is no convex body (median neighbour-pair curvature at most loose_grain_max_convexity) leaves the cluster; 0 = off. Tunable close range 158 -> 160 of 160 (stereo IoU 0.595 -> 0.717), every tunable field scene identical")
    loose_sheet_color_overlap: float = param(0.9, "", "loose sheet lying on the ground: one that is convex at the pair scale still leaves when its chromaticity overlaps that of the support band it lies on (its unclustered points within two radii of the sheet) by more than this: the ground's own cover, whose clod tops (all that stands above the band) are what makes it convex; a rock's dome is its own colour. Session 17: our stereo close-range rock IoU 0.768 -> 0.786 (wide 0.590 -> 0.654), fresh stereo seeds 20-39 0.656 -> 0.714 and pose hits 38 -> 39 of 40 (normal 5.70 -> 3.82 deg), every field scene identical (the 2 m dome of domes seed 1 is kept); 1 = off")
    loose_grain_cell: float = param(0.0, "m", "loose (a sheet or heap of grains the cloud resolves: gravel, scree at field resolution): a kept cluster low-passed over cubic cells of this size (one plane per cell; 0.3 measured) ...; 0 = off (the default: judged holdout2 and holdout3 lose rocks with it on, see segmentation/loose.py)")
    loose_grain_max_steep: float = param(0.15, "", "loose: ... has at most this share of its points on cell planes steeper than steep_angle (nowhere steeper than loose material stands) ...")
    loose_grain_min_slope: float = param(12.0, "deg", "loose: ... its cell planes' median slope is at least this (at an angle of repose, not a flat top) ...")
    loose_grain_max_convexity: float = param(0.5, "1/m", "loose: ... the median curvature of its neighbour pairs (normals turned up; > 0 convex) is at most this (as many creases between grains as grain tops: no one convex body; also the loose sheet lying on the ground's limit, see loose_sheet_low_ratio: a 2 m dome's surface 1.07, a close-range gravel bed's 0.08-0.13) ...")
    loose_grain_min_turn_ratio: float = param(1.2, "", "loose: ... its median neighbour normal turn is at least this x the ground's (rough at the grains' scale; a smooth rock facet turns as the ground does) ...")
    loose_grain_min_points: int = param(100, "points", "loose: ... it has at least this many points and spreads to the ground (heap_max_base_ratio): dropped, reason loose")


@dataclass
class GravityConfig:
    """Where "up" comes from (DESIGN §6.2 item 7): from the frame whenever it is known, guessed only otherwise."""

    cloud_frame: str = param("auto", "", "the frame of clouds given to segment/run without a pose: world (gravity-aligned, z up: a map) or auto (estimate up from the data)")
    base_up: list = param([0.0, 0.0, 1.0], "", "gravity's up in the arm base frame (+z for a base level on the body); with --hand-eye, up in the camera frame is R_base_cam^T base_up")
    cloud_up: list = param([0.0, 0.0, 0.0], "", "gravity's up in the frame of clouds given to segment/run/pose without a pose or hand-eye, when it is known (a tilted or inverted sensor's own frame, e.g. from its IMU); [0, 0, 0] = not known (then cloud_frame decides)")


@dataclass
class BaselineConfig:
    """Classic region growing (PCL RegionGrowing semantics), table 1's baseline."""

    neighbours: int = param(30, "points", "K nearest neighbours for normals and growth")
    smoothness_angle: float = param(3.0, "deg", "normal angle between neighbours")
    curvature_threshold: float = param(1.0, "", "a point with curvature below this continues the growth")
    min_cluster_size: int = param(50, "points", "segments smaller than this are not rock")


@dataclass
class SamplingConfig:
    """Sampling-pose generation (paper §2.3, DESIGN §6.3)."""

    curvature_radius: float = param(0.03, "m", "neighbourhood radius for the PCA curvature kappa (2.15-2.16)")
    top_fraction: float = param(0.10, "", "share of a cluster's points, by curvature, kept as candidates")
    convex_only: bool = param(True, "", "keep only convex candidates (protrusions, edges), not grooves, when there are any")
    min_cluster_points: int = param(30, "points", "rock clusters with fewer points are skipped")
    footprint_radius: float = param(0.015, "m", "sampler contact footprint: radius of the RANSAC ROI")
    min_roi_points: int = param(12, "points", "fewest ROI points for a plane; the ROI grows to reach it")
    max_roi_growth: float = param(4.0, "", "the ROI grows to at most this x footprint_radius in a sparse (LiDAR map) cloud")
    min_support_spread: float = param(0.05, "", "the footprint's support grows (up to max_roi_growth) until its points, seen along the view ray, spread in 2-D: least ratio of the minor to the major variance (one LiDAR ring is a line, ~0; 0 = off)")
    ransac_threshold: float = param(0.004, "m", "the sampler's flatness tolerance; the RANSAC inlier distance (2.18) adds 3 sigma of the measured noise to it in quadrature")
    ransac_iterations: int = param(200, "", "RANSAC hypotheses")
    min_inlier_ratio: float = param(0.6, "", "below this share of ROI inliers the surface is too rough for the sampler")
    max_view_angle: float = param(75.0, "deg", "candidates seen more obliquely than this (normal vs view ray) are rejected")
    min_on_rock: float = param(0.9, "", "least share of the cloud's points in the footprint that must belong to the rock")
    max_normal_uncertainty: float = param(1.0, "deg", "reject a footprint whose mean normal's standard error (POSE.json normal_se_deg; not normal_uncertainty_deg, which adds the bend and the scale spread and is reported only) exceeds this (0 = off; relaxed when no candidate passes)")
    max_footprint_bend: float = param(8.0, "deg", "reject a footprint whose plane and mean normal differ by more (an edge under the sampler; 0 = off; relaxed when no candidate passes)")
    standoff: float = param(0.10, "m", "stand-off pose distance back along the normal")
    candidate_spacing: float = param(0.03, "m", "candidates tried after the first are at least this far apart")
    max_candidates: int = param(10, "", "candidates tried per cluster before the next cluster")
    cluster_policy: str = param("nearest", "", "which cluster first: nearest (centroid to the arm base), largest, or input (cluster id order)")
    candidate_policy: str = param("seatable", "", "seatable: flat, interior, frontal spots on the rock's upper half first, the best-measured footprint struck; curvature: the paper's high-curvature candidates only")
    standing_only: bool = param(False, "", "with the seatable policy, a candidate lower above the support surface (a plane fitted to the ground round its cluster) than half the cluster's top is refused (low_on_cluster), in every search stage: the rock rises above the ground it rests on, a soil sheet or gravel grown with it does not. Off by default: tunable close range seeds 0-23 identical, seeds 24-47 stereo 21 -> 22/24 (1 of 4 soil/gravel strikes fixed); judged closerange_holdout2 stereo 7 -> 6/10 (a 0.47 m slab: 60 candidates refused, the rest unreachable), one gravel strike -> no_surface, one normal 3.6 -> 0.6 deg; segmenter RGB-D and LiDAR, closerange_holdout and pose_holdout identical; with the true labels RGB-D 1.21 -> 1.14 deg, stereo 1.29 -> 1.30")
    upper_from_ground: bool = param(False, "", "off by default: on, the demo's mapped crop (seed 0) strikes off the true rock, where off it strikes the rock (the rule measures from a lower envelope of a field crop, not of a close-range view). With the seatable policy, the seatable spots and seats lie above half the cluster's top measured from the ground it rests on (a plane fitted to the lower envelope of the view round the cluster, 4 cm cells), as well as along gravity: on sloping ground the uphill soil grown into a cluster is high along gravity but not above the ground. Tunable close range (cluttered ground: slope 0-12 deg, rock sunk 10-50 %, a gravel bed; 24 seeds): stereo 14 -> 23/24, RGB-D 23 -> 24/24 (the misses struck soil grown into a cluster of 70-95 % soil); plain presets: hits identical, normals RGB-D 1.17 -> 1.17, stereo 2.38 -> 2.41, LiDAR and rings identical. Judged closerange_holdout2: hits 23/30 both (its soil/gravel strikes not fixed: two now land on the second rock), normals RGB-D 1.55 -> 1.32, stereo 1.81 -> 1.38, LiDAR 8.53 -> 8.36 deg; with the true labels LiDAR 7.31 -> 8.45 (one slab view 5.1 -> 14.6), RGB-D and stereo identical")
    min_relief: float = param(0.04, "m", "a cluster whose points all lie within this of one plane (a soil patch, a slab's top) is tried after the clusters that stand out of their plane; nothing is dropped. Measured: rock clusters 6.8-34 cm, soil patches 0.6-3.8 cm (24 simulated close-range views per sensor)")
    filter_window: int = param(5, "frames", "N: sliding-mean window of the temporal filter (2.17)")
    filter_beta: float = param(0.8, "", "beta: EMA weight of the stable point (2.17)")
    filter_delta: float = param(0.05, "m", "delta: jump threshold of the temporal filter")
    filter_relock_frames: int = param(3, "frames", "a jump that persists this many frames re-locks the filter")
    seed: int = param(0, "", "seed of the RANSAC generator (deterministic plans)")


@dataclass
class ArmConfig:
    """The 7-DOF arm: its URDF, mounting, hand-eye calibration and sampler tool."""

    urdf: str = param("", "", "path to the arm URDF; empty = the bundled Franka Panda description")
    ee_frame: str = param("", "", "end-effector frame in the URDF; empty = the URDF's last frame (Panda: panda_link8, the flange)")
    T_robot_base: list = param([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]], "m", "arm base pose on the robot body (4x4)")
    T_base_cam: list = param([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]], "m", "hand-eye calibration used when --hand-eye is absent (4x4); identity = camera frame at the arm base")
    tool_offset: list = param([0.0, 0.0, 0.20], "m", "sampler tip in the end-effector frame (translation; tool z = flange z)")
    ik_restarts: int = param(12, "", "IK restarts after the first attempt, from the seed bank (the in-limit configurations whose tool pose is nearest the target first)")
    ik_seed: int = param(0, "", "seed of the IK restarts (deterministic)")
    ik_tolerance: float = param(1e-4, "m", "IK position tolerance (rotation tolerance: this / 0.1 m, in rad)")
    ik_max_iterations: int = param(150, "", "IK iterations of the first attempt at most (restarts: 40 each)")
    ik_budget: int = param(220, "", "IK iterations of one whole solve, every attempt and the joint-limit diagnosis included: bounds its time")


@dataclass
class MappingConfig:
    """LiDAR-inertial odometry and the voxel-plane map (paper §2.1, DESIGN §6.1)."""

    root_voxel_size: float = param(0.5, "m", "edge of the hashed root voxels of the plane map")
    max_levels: int = param(3, "", "octree levels including the root (3: size, size/2, size/4)")
    min_points: int = param(5, "points", "points a voxel needs before it fits a plane")
    max_points: int = param(100, "points", "points after which a voxel's plane is frozen and its points freed")
    max_thickness: float = param(0.01, "m", "a voxel holds a plane when its points' RMS distance to it exceeds what their own noise explains by at most this (and none is beyond this + 3 sigma)")
    max_normal_sigma: float = param(6.0, "deg", "and when its normal's standard deviation is at most this (thin slivers keep collecting)")
    map_radius: float = param(50.0, "m", "voxels farther than this from the robot are dropped (bounded memory)")
    map_max_voxels: int = param(200000, "voxels", "a cap on the plane map's voxels (~370 B each with their plane covariance; 0: none): beyond it the root voxels no scan touched for longest are dropped, down to 90 % of the cap, so memory stays bounded in any world (the traverse holds ~9k, a 10 minute soak 14k)")
    downsample: float = param(0.1, "m", "voxel edge of the scan's downsampling for the ESIKF update")
    map_downsample: float = param(0.05, "m", "voxel edge of the finer downsampling of the points inserted into the map")
    min_range: float = param(0.3, "m", "returns nearer than this are dropped (the robot's own body)")
    max_range: float = param(60.0, "m", "returns farther than this are dropped")
    bearing_noise: float = param(0.1, "deg", "1-sigma beam direction noise (the range noise is the calibration's lidar.range_noise)")
    gate_sigmas: float = param(3.0, "", "point-to-plane association gate in innovation sigmas")
    max_iterations: int = param(5, "", "ESIKF iterations (re-matching) per scan at most")
    rotation_tolerance: float = param(0.01, "deg", "ESIKF converged when a step rotates less than this ...")
    position_tolerance: float = param(1.5e-4, "m", "... and moves less than this")
    min_information: float = param(1000.0, "1/m^2", "pose directions with less LiDAR information keep their IMU prior (rotations as displacements at the scan's lever arm)")
    min_information_ratio: float = param(1e-5, "", "pose directions with less than this times the strongest direction's information keep their IMU prior (a single plane's in-plane directions get ~5e-6 from its normals' noise; a flat field with a few rocks ~1e-4, which is real)")
    min_matches: int = param(50, "points", "a scan with fewer matched points does not update the state (IMU-only frame)")
    init_duration: float = param(0.5, "s", "still IMU data needed before the first scan (gravity direction, gyro bias)")
    init_velocity_sigma: float = param(0.01, "m/s", "initial velocity standard deviation (the start is still)")
    init_gyro_bias_sigma: float = param(2e-4, "rad/s", "initial gyro bias standard deviation on top of the still mean's own noise (gyro_noise_density / sqrt(still time))")
    init_accel_bias_sigma: float = param(0.05, "m/s^2", "initial accelerometer bias standard deviation (gravity's direction is as uncertain: a still start cannot tell a bias from a tilt)")
    init_gravity_sigma: float = param(0.005, "m/s^2", "initial gravity standard deviation per axis beyond what the accelerometer bias explains (the still mean's noise)")
    camera_gamma: float = param(2.2, "", "camera response: linear intensity = (pixel / 255)^gamma (exposure scales linear intensity)")
    photometric_levels: int = param(3, "", "image pyramid levels of the photometric update, coarse to fine")
    photometric_iterations: int = param(1, "", "photometric ESIKF iterations per pyramid level at most (1 measured as accurate as 2-3 on the simulated presets, and faster)")
    pixel_sigma: float = param(0.02, "", "noise of one patch pixel in linear intensity (0..1), with the patch model's own error")
    photometric_huber: float = param(2.0, "", "patch pixel residuals beyond this many sigmas are down-weighted (Huber)")
    patch_outlier_factor: float = param(3.0, "", "a patch whose RMS residual exceeds this times the median patch's is an outlier")
    visual_grid: int = param(32, "px", "selection grid of new visual map points (one per cell)")
    visual_min_gradient: float = param(0.004, "1/px", "weakest linear-intensity gradient a new visual map point may have")
    visual_max_points: int = param(1500, "points", "visual map points kept at most (the longest unseen go first)")
    visual_max_view_angle: float = param(20.0, "deg", "a visual point's reference patch is renewed when the view turns more than this")
    exposure_walk: float = param(0.1, "", "relative standard deviation of the inverse exposure's change from image to image")
    min_visual_points: int = param(10, "points", "fewer visible (or inlier) visual points: no photometric update (and no new visual points from that image: its exposure is unknown)")
    colour_window: int = param(10, "scans", "colouring while mapping: the output map voxels of this many last scans are coloured from each keyframe image (the map near the camera)")
    colour_keyframe_motion: float = param(0.25, "m", "colouring: an image is a keyframe when the camera moved this far (or turned colour_keyframe_angle) since the last, or colour_window scans passed")
    colour_keyframe_angle: float = param(10.0, "deg", "colouring: the camera turn that makes a keyframe")
    colour_max_views: int = param(8, "views", "colouring: best samples (nearest, most frontal) kept per voxel; its colour is their per-channel median")
    lo_rotation_sigma: float = param(1.0, "deg", "LiDAR-only mode: 1-sigma rotation the body departs from constant velocity in one 0.1 s scan period (the prior's spread; scales with the period)")
    lo_position_sigma: float = param(0.03, "m", "LiDAR-only mode: 1-sigma displacement the body departs from constant velocity in one 0.1 s scan period")
    lo_downsample: float = param(0.1, "m", "LiDAR-only mode: voxel edge of the scan's downsampling for the update (measured: 0.05 helps on a structured scene, 1.3 against 2.2 cm ATE on the short preset, but diverges on the flat one)")
    lo_deskew_iterations: int = param(2, "", "LiDAR-only mode: times a sweep is deskewed again with its own estimated motion and re-registered (at most: a re-deskew that fits the map worse is dropped)")
    lo_noise_from_scan: bool = param(True, "", "LiDAR-only mode: the map's points take the noise measured on the first scan's flattest planes, the update's the scatter about all its flat patches (see LOdometry), in place of the calibration's range_noise and bearing_noise; a scan with fewer than 100 flat 0.5 m patches (the simulator's sweeps) keeps those. small_gicp's real pair: 0.244 -> 0.165 deg against its reference")
    lo_motion_time_constant: float = param(0.1, "s", "LiDAR-only mode: the remembered scan-to-scan motion decays as exp(-dt / this) in the prior (0: constant velocity). Measured, flat preset seeds 0 / 1, ATE: 0.1 s 0.25 / 0.78 m, 0.3 s 1.1 / 1.2 m; short seed 0 about 2 cm either way")
    lo_hold_matches: bool = param(True, "", "LiDAR-only mode: re-match points to planes only while an iterate moves them by more than their own noise, then hold the matches so Gauss-Newton converges on a fixed cost (re-matching every iteration cycled as points switched planes at voxel faces). Traverse seeds 0/1/2 ATE: 11.8/4.67/4.42 -> 6.31/4.34/3.53 cm")
    lost_frames: int = param(10, "scans", "this many consecutive scans the LiDAR does not constrain (too few matches, or NIS beyond lost_nis) is a lost track: the run stops and reports it")
    lost_nis: float = param(25.0, "", "a scan whose mean normalised squared point-to-plane residual is beyond this is not explained by the filter (counts towards lost_frames)")
    output_voxel: float = param(0.015, "m", "voxel edge of the output map (2.6): one averaged point per occupied voxel")
    output_radius: float = param(60.0, "m", "output map voxels farther than this from the robot are dropped (bounded memory over long runs; keep it >= the area you want in the map)")
    output_normal_radius: float = param(0.06, "m", "output map points whose voxel holds no plane get a PCA normal from their neighbours within this radius")
    output_tail_ratio: float = param(0.5, "", "output map: a voxel holding fewer returns than this fraction of the count a return typically finds in its neighbourhood (sum c^2 / sum c over the 3x3x3 cells of output_tail_cell) is the range noise's tail off the surface and is left out (0: keep every voxel). Chosen on the short preset seed 0 (segmentation of the mapped crop), judged on seed 2 and the traverse")
    output_tail_cell: float = param(3.0, "voxels", "output map: cell edge of that neighbourhood, in output voxels")


@dataclass
class RocksightConfig:
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    baseline: BaselineConfig = field(default_factory=BaselineConfig)
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    arm: ArmConfig = field(default_factory=ArmConfig)
    mapping: MappingConfig = field(default_factory=MappingConfig)
    gravity: GravityConfig = field(default_factory=GravityConfig)


def _overlay(obj: Any, values: dict, where: str, source: str) -> None:
    known = {f.name: f for f in dataclasses.fields(obj)}
    for key, value in values.items():
        if key not in known:
            raise InputError(f"unknown config key {where}{key}", source)
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current):
            if not isinstance(value, dict):
                raise InputError(f"config key {where}{key} must be a table", source)
            _overlay(current, value, f"{where}{key}.", source)
            continue
        setattr(obj, key, _coerce(current, value, f"{where}{key}", source))


def _coerce(current: Any, value: Any, name: str, source: str) -> Any:
    if isinstance(current, bool):
        ok = isinstance(value, bool)
    elif isinstance(current, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(current, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        value = float(value) if ok else value
    elif isinstance(current, str):
        ok = isinstance(value, str)
    elif isinstance(current, list):
        ok = isinstance(value, list)
    else:
        ok = True
    if not ok:
        raise InputError(f"config key {name} must be {type(current).__name__}, got {value!r}", source)
    return value


def load_config(path: str | Path | None = None) -> RocksightConfig:
    """The defaults, overlaid with the TOML file at ``path`` if given."""
    config = RocksightConfig()
    if path is None:
        return config
    import tomllib  # (here: only a config file needs it, and its import is a few ms of every process)

    path = Path(path)
    try:
        values = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError("config file not found", path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read config: {exc}", path) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML: {exc}", path) from None
    _overlay(config, values, "", str(path))
    return config


def config_to_dict(config: Any) -> dict:
    return dataclasses.asdict(config)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return str(value)


def to_toml(config: RocksightConfig) -> str:
    """The configuration as TOML, each key with its doc and unit as a comment."""
    lines = ["# rocksight configuration: every threshold, its unit and what it does.",
             "# Generated by `rocksight config`; load with --config FILE (any subset of keys).", ""]
    for section in dataclasses.fields(config):
        sub = getattr(config, section.name)
        lines.append(f"[{section.name}]")
        doc = (type(sub).__doc__ or "").strip().splitlines()
        if doc:
            lines.append(f"# {doc[0]}")
        for f in dataclasses.fields(sub):
            unit = f.metadata.get("unit", "")
            lines.append(f"# {f.metadata.get('doc', '')}" + (f" [{unit}]" if unit else ""))
            lines.append(f"{f.name} = {_toml_value(getattr(sub, f.name))}")
        lines.append("")
    return "\n".join(lines)
