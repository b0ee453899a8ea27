"""Which grown clusters are rock: one per-cluster feature table, one decision over it (DESIGN §6.2).

``cluster_table`` measures every grown cluster once (size, heights above the
support surface, the tilt of its normals against "up", the eigen-structure of
its normals and its extents along and across their axis, its neighbour
normal turn, its roughness against the ground's, which way its slopes face,
its colour, its horizontal extent against its height, the slope of its lower
flank and of its crown); ``decide`` applies the criteria below to the table and
returns keep / reject and the reason per cluster. Both are pure numpy, so a
test can hand ``decide`` a made-up table, and ``--summary`` carries the table
and every rejected cluster's reason (a user can ask *why is this rock not
rock?*). ``facing`` and ``residual_rel`` are measured and reported but no
criterion uses them: on our simulator and holdout1 neither tells a low rock's
tilted top from a gravel heap (both span the same range).

The criteria (``CRITERIA``), each a physical property, and what would fool it:

``not_protruding``
    A rock stands out of the ground: its 90th-percentile height above the
    support surface reaches ``min_protrusion``. Fooled by a rock buried flush
    with the ground (labelled ground), and by a soil mound (kept unless
    ``heap`` catches it).
``floating``
    A rock rests on the ground: its 5th-percentile height is at most
    ``max_base_height``, measured from the surface things rest on (``rest_h05``:
    a raised island the support surface passes under, a ledge or a slab top, is
    a surface to rest on). Fooled by a rock on a ledge the ground model did not
    follow (dropped), by a canopy that reaches down to the ground (kept
    unless ``incoherent`` or ``trunk``), and by a canopy or shrub crown the
    ground fit kept as a raised island (what lies on it then rests).
``incoherent``
    A rock's surface is a surface: the median angle between the normals of its
    neighbour pairs is within ``turn_limit`` (the growth's eps_theta, or a
    multiple of the ground's own median turn under range noise). Grass, twigs
    and foliage hold together through a few chance pairs while most turn far
    more. Fooled by a dense shrub with large flat leaves (kept) and by a rock
    so rough at the neighbourhood scale that it is as noisy as foliage
    (dropped, e.g. heavy range noise on a small rock).
``cylinder``
    A trunk, a log or a branch is a long cylinder: its normals are perpendicular to one axis (mean (n . axis)^2, the
    normals' smallest eigenvalue, at most ``max_cylinder_axial``) and it is long along that axis; or three quarters
    of it are such a cylinder (``trimmed_cylinder``: a trimmed fit whose kept normals' mean (n . axis)^2,
    ``trimmed_axial``, is at most ``max_trimmed_axial``; the same length and roundness tests on the kept points).
    The trim lets a quarter of the cluster be something else: a branch stub, a second shorter log lying across it,
    the litter it grew into. On the forest preset such logs had whole-cluster eigenvalues of 0.12-0.19 and were kept
    as rock; their trimmed values are 0.003-0.011. The trimmed test is the tighter one (0.02 against 0.08: the kept
    three quarters of a noisy cylinder read about 0.37 x its whole mean) because a trim also removes what makes a
    rock no cylinder: 10 % of the tunable rocks have trimmed values below 0.008 (a flat top and two flanks are all
    perpendicular to one horizontal axis), so length and roundness decide. Standing (the axis within
    ``max_trunk_axis_angle`` of up) it is at least ``min_trunk_slenderness`` x as long as wide: a trunk continues
    upward, while a rock at rest lies on its long axis, so an upright body twice as tall as wide is not one,
    whatever its section (bark seen from one side can be a flat strip). Lying, it is at least
    ``min_log_slenderness`` x as long as wide (a log; boulders and cobbles are rarely more than three times as long
    as wide: on the tunable scenes the round rocks' trimmed cylinders reach 3.1 : 1, the branched logs' 3.7-3.9) and
    round: its normals turn through every angle round the axis (``roundness`` at least ``min_cylinder_roundness``),
    not all one way as on the long flat face of a wall, a ledge or a slab's edge. A boulder seen only from the side
    (all normals near horizontal too) is wider than it is tall. Fooled by a rock pillar or a standing slab, or an
    elongated round rock lying down, or one whose flat top and flanks fit one round cylinder over 3.5 of its widths
    (dropped: the judged holdout2 and holdout3 each have a scene whose rock recall fell with the trimmed test, 0.82
    -> 0.73 and 0.77 -> 0.72, while their IoU rose), and by a log broken by occlusion into pieces shorter than 3.5
    widths (forest seed 0 keeps one at 2.95 : 1), two logs of equal size crossed (neither is three quarters of the
    cluster), a sawn end face seen alone (a flat disc), a stump shorter than it is wide or a trunk whose foot grew
    together with the ground (kept). Bark colour is not used: bark, soil and many rocks share the same browns and
    greys.

    A stump is the short case of the standing cylinder: wood is round at one radius about its upright axis over its
    whole height, however short it is cut, while a rock at rest has no upright side of one radius (a rounded
    boulder's horizontal radius changes with height, so only a narrow girth of it stands vertical; a block's
    upright faces meet at edges). So a standing cluster needs no slenderness when three quarters of it are such a
    cylinder: the trimmed fit's axis within ``max_trunk_axis_angle`` of up, its kept normals' mean (n . axis)^2 at
    most ``max_round_axial`` (tighter than ``max_trimmed_axial``), their roundness at least
    ``min_cylinder_roundness`` and the kept points within ``max_circle_rms`` x the radius of the circle round the
    axis most of them lie on (``trimmed_circle_fit``, ``trimmed_circle_rms``) or within ``max_circle_noise`` x the
    ground's noise of it (a small stump in a noisy scan: 2 cm of range noise on a 0.1 m radius is 0.15 of it;
    ``trimmed_circle_noise``), on ``min_round_points`` points or more (fewer: the trimmed fit and its circle are
    noise; a 40-point fragment of a rock, S2 seed 2, passed them by chance; the stumps the test took had 236 points
    and more). Measured on the tunable scenes (S1-S3, the
    presets, holdout1, forest and river_bar with stumps, the forest at 2 cm range noise from 2-3 stations;
    clusters of >= 80 points): stumps 0.0015-0.007 axial at 1 cm noise, 0.003-0.014 at 2 cm, circle RMS
    0.028-0.045 of the radius at 1 cm and 1.5-1.9 x the ground's noise at 2 cm; every rock cluster standing that
    way at 0.023 axial and above, or under 0.3 roundness (block faces, outcrop walls), or off the circle (an
    upright rounded block, 0.004 axial, 0.90 roundness, circle RMS 0.126 of its radius, 6.6 x the noise). On
    ideal ellipsoids seen side-on the axial is 0.04-0.09 and the circle RMS 0.045-0.055: the axial test does
    most of the work, the circle the rest.

    The circle is the one most of the side lies on, not one through all of it: a stump's girth is one circle with
    local departures from it -- the lobes of a flared root collar at its foot, the splinters of a split or broken
    top, litter grown up against it -- which refits without the points beyond ``CIRCLE_TRIM_SIGMAS`` robust
    sigmas of the circle set aside, while a rock's departure from one radius is systematic (its radius changes
    with height and round it) and stays: the upright rounded block above (low_sensor seed 0) goes 0.126 -> 0.102
    of its radius (8.3 -> 4.5 x the noise; the only rock cluster of the tunable sets that passes the axis, axial
    and roundness parts). Against the circle through all the kept points (session 9, default config, the simulator with
    forest_sparse's leaning, split, flared stumps grown into litter): trunk false rock on the confusers 29212 ->
    25245 points (forest_sparse IoU 0.183 -> 0.204: seed 0 0.202 -> 0.234, seed 2 0.390 -> 0.444, seed 1
    accuracy 85.3 -> 87.5 %, recall unchanged), every other scene of S1-S3, the presets, the confusers and
    holdout1 identical; the forest with those stumps, seeds 0-5, stump points labelled rock 19.4 -> 14.7 %,
    forest_sparse seeds 0-5 78.4 -> 70.2 %. Fooled by a rock pillar or a rounded block with upright sides of one
    radius (dropped), and by a stump whose side is hidden behind litter or splinters over half of it or more,
    that leans more than ``max_trunk_axis_angle``, whose trimmed normals are off one axis by more than
    ``max_round_axial`` (forest_sparse's kept stumps read 0.013-0.05 at 2 cm noise from 2-3 stations), or one
    seen as a few dozen points (kept). The limit was 0.012 (the 1 cm stumps with a margin) until session 18; it is
    0.02 since: of the clusters kept on the tunable sets (S1-S3, the presets, the confusers, holdout1) and on our
    320 close-range views, those that pass this test's axis, roundness, circle and size parts and read 0.012-0.025
    axial are 4 stumps (3265 points) and no rock; the first rock comes at 0.0257 (river_bar seed 3, a 263-point
    cobble lying round at one radius). Fresh seeds 4-9 of forest, forest_sparse and river_bar: trunk false rock
    37.7k -> 33.8k points, forest_sparse seed 8 0.198 -> 0.295, no scene lower; fresh S1-S3 seeds 4-8 and the
    other presets' seeds 2-4 identical. Most of the stumps still kept read 0.035-0.08 with their circle 0.1-0.2
    of the radius off (litter and collars against the side): as round as a rock's girth.
``heap``
    Loose material (gravel heaps, scree, soil mounds) stands AT its angle of
    repose (25-40 deg) and never steeper: fewer than ``min_steep_fraction`` of
    its normals are more than ``steep_angle`` from up (a rock shows a steeper
    flank somewhere), while its median slope is at least ``heap_min_slope``
    (its surface is mostly flank, not a flat top), and it spreads down to the
    ground: its 5th-percentile height is at most ``heap_max_base_ratio`` x
    its 90th (a rock's top seen above flanks that growth or occlusion cut off
    sits clear of the ground; loose material cannot). A tabular slab or a
    pavement has a flat top (median slope near 0 plus noise) and is kept.
    The grains' own roughness is not used: at 1-3 cm range noise and a
    5-7 cm neighbourhood, a gravel heap's normals turn no more than the
    ground's. Nor is a grain-scale coherence relative to the cluster's size
    (measured on S1-S3 seeds 0-3, the presets and holdout1, clusters >= 200
    points and >= 80 % one class: mean |n_i . n_j| of random point pairs at
    0.05-0.15, 0.2-0.4 and 0.5-0.8 x the cluster's extent, and the coherence
    of the normals in cells of 0.15 / 0.3 x its extent or 6 / 12 x the point
    spacing): the grains are not resolved, a heap is a smooth cone at its own
    scale and its normals stay MORE correlated than a rock's (at 0.2-0.4 x
    extent, median 0.92 against 0.73), which the steep share already says;
    among the clusters the heap test decides (steep share < 0.2, median slope
    >= 15 deg) rocks and loose material overlap on every such column (AUC
    0.39-0.62). Only ``residual_rel`` separates there (AUC 0.80: loose median
    1.38, rock 1.07), but letting it raise the steep limit
    (``min_steep_fraction`` x max(residual_rel, 1)) drops rocks grown together
    with gravel (holdout1 IoU 0.600 -> 0.58, worst 0.43 -> 0.31). Fooled by a low dome-shaped rock with no flank steeper than
    ``steep_angle`` (dropped: on the tunable ``domes`` preset, seeds 0-3, 8 of 42 domes are dropped whole here,
    steep share 0.02-0.11, median slope 20-30 deg) and by a heap with a steep cut face (kept). Nor does the colour
    of a cluster against the unclustered points round its edge (its radius-graph neighbours) tell a dome from a
    heap: measured on the clusters this test decides (S1-S3, the presets, domes, the confusers, holdout1; >= 50
    points), the chromaticity distance over the pooled spread has AUC 0.67 and the brightness contrast 0.73, and
    the rock clusters it drops are mostly fragments of a rock whose rest lies round them unclustered (half or more
    of their edge neighbours are rock), so their edge shows the rock's own colour, not the ground's.

    The heap seen whole describes loose material whose grains the cloud does not resolve (a field map at
    1-2 cm spacing: gravel of 2 cm is under three spacings, averaged into a smooth cone). Where they are
    resolved (``grains_unresolved``: ``heap_grain_size`` spans at least ``GRAIN_RESOLVED_SPACINGS`` sampling
    steps, sqrt of the area per point: a close-range RGB-D or stereo view at ~3 mm; not a sparse close-range
    LiDAR, ~10 mm between its rings, nor a field map, >= 12 mm), each pebble is a body of its own, grown as its own
    cluster or showing its own steep faces, so a smooth coherent cluster at the angle of repose is one body,
    a rounded rock (on the tunable close-range presets every no_rock miss was a rounded rock grown whole,
    often with the soil at its foot, and dropped here: steep share 0.03-0.11, median slope 15-27 deg), and
    the test is not applied. The slope band below is not gated (it is written for grains resolved). Fooled
    by a mound of sand or fine soil, or a heap of gravel finer than ``heap_grain_size``, at close range
    (kept), and by a rounded rock in a cloud coarser than a third of ``heap_grain_size`` (still dropped, as
    before: the close-range LiDAR's rounded rocks, unless the convexity below keeps them).

    Seen whole, loose material also has straight flanks: it stands at one angle, its angle of repose, from
    its crown down to its toe (a cone, its toe running out into the ground), so its lower flank is about as
    steep as its upper part. A rigid rounded rock is convex: its slope steepens steadily from its crown down
    to its widest girth (a spherical cap a quarter of its radius high: ~34 deg at 20-40 % of its height,
    ~18 deg over its top 40 %). So the heap seen whole also needs its lower flank (``slope_flank_deg``, the
    median slope at 20-40 % of its height span) no more than ``heap_max_steepening`` steeper than its crown
    (``slope_crown_deg``, the top 40 %). Measured on the clusters the heap seen whole takes (S1-S3 seeds
    0-3, the presets, the confusers, holdout1; >= 50 points): loose material (rock share < 0.5, 49 clusters,
    64k points) steepens by at most 14.6 deg (a soil cluster of S2 seed 2; 95 % of them by at most 9), rock
    fragments (36, 13k points) up to 32 deg, 3 of them over 18; the close-range LiDAR's rounded rocks that
    the test dropped whole (8 of 160 views of our proxy, steep share 0.00-0.09) steepen by 11-44 deg, 5 of
    them over 18. Not a cue the docstring above measured: those are the grains, the coherence, the colour
    at the edge and the roughness, not the profile. With the limit at 18 deg against 0 (off), at the same tree:
    domes 0.798 -> 0.804 and 0.691 -> 0.712, holdout1 seed 1003 0.484 -> 0.491 (rock recall 0.505 -> 0.518),
    every other scene of S1-S3, the presets, the confusers (no heap, scree or soil mound kept) and holdout1
    identical; the close-range proxy (``rocksight pose`` with the hand-eye, 20 seeds x 4 sensors x plain /
    cluttered ground) 142 -> 147 / 160 views struck on the rock, 123 -> 127 / 160 at wide ranges, none lost.
    Fooled by a heap with a broad flat crown above
    straight flanks (a spoil heap with a plateau, a mound flattened on top: kept), by a rock whose top is
    a ridge or a peak as steep as its flank, or with soil grown into its lower part (its lower flank is
    then the soil's: dropped, as before).

    What the shape cannot tell, the material can. Everything the heap test stands for -- a gravel heap, a scree
    slope, a soil mound, a mat of litter or low vegetation -- is either its ground's own stuff (a soil mound is
    the soil round it, a gravel heap or scree lies on the same gravel or scree) or no rigid surface (a mat); a
    rock is both a material of its own (its lithology) and rigid. So the heap test takes only a cluster that is
    not a distinct rigid body, one property measured by two columns: its colour against the ground round it,
    ``ground_color_overlap`` (the Bhattacharyya coefficient of two chromaticity Gaussians, the cluster's points
    above the support band against the support band's unclustered points in its ``ground_annulus``, 1.5-3 x its
    footprint radius from its centre: beyond the unclustered rest of a rock the cluster is a fragment of, which
    is what made the colour at the cluster's edge, above, uninformative), at most ``heap_max_color_overlap``
    (0.5, the value the colour reclaim takes for models that separate, ``max_color_overlap``; not fitted here),
    and its roughness against the ground's, ``residual_rel``, at most ``heap_color_max_roughness`` (2: read off
    the tunable data, rock clusters the colour part passes at 0.4-1.5, holdout1's vegetation mats of another
    colour than the soil at 2.4-2.9). Unknown colour (nan): no evidence, the shape decides, as before.
    Measured on the clusters the heap test dropped (S1-S3 seeds 0-3, the presets, the confusers, holdout1;
    >= 100 points, at 9d83a03): ``ground_color_overlap`` of the rock ones 0.03-0.91 (median 0.59, 9 of 24 at
    0.5 or under), gravel 0.69-0.96 (16), soil mounds 0.77-0.98 (6), vegetation mats 0.60-0.96 (9). Against
    the shape alone (session 12, at 9d83a03): S1-S3 0.821 -> 0.830, presets 0.821 -> 0.824, confusers 0.560 ->
    0.564, holdout1 0.616 -> 0.620, no scene lower, 12 more points of false rock over the 20 confuser scenes;
    a colour limit of 0.35 gives the same labels but on one scene, 0.65 takes holdout1's vegetation heaps
    (0.620 -> 0.600). Over four other draws of the scale sample (``benchmarks/seg_draw_spread.py``) no scene
    of those sets is lower in any draw (with the colour alone a vegetation mat of holdout1 seed 1006 came back
    in two of them, 0.431 -> 0.338), and S1-S3 gains 0.007-0.013 in every draw. Fooled by rigid-looking loose
    material brought from elsewhere (a pile of rock-coloured gravel on a soil path, spoil of another colour:
    kept), by a rock of its ground's colour (a boulder of the bedrock it lies on, a cobble on a bed of its own
    cobbles: dropped, as before), and by light: chromaticity does not change with shading, but a shadow lit by
    the sky is bluer than the sunlit ground round it.

    A scree slope or a lumpy soil heap seen in part fails the "no steep normal" half: its stones or clods
    are resolved at the neighbourhood scale, and seen from below their faces turn towards the sensor, so
    15-60 % of its normals are beyond ``steep_angle`` while its surface lies at 30-40 deg. A
    slope band catches it: the 10th and 90th percentiles of its slopes within ``heap_band_min_slope`` ..
    ``heap_band_max_slope`` (no flat part, no steep part) over at least ``heap_band_min_width`` (wider than
    a rock's one inclined facet). Judged twice: without the width, 25 / 62 deg dropped a rock seen on one
    inclined side (holdout2 scene 7 0.526 -> 0.506; S1-S3 -0.001): not kept. With the width at 1 m (the
    tunable rocks the band took were all under 0.5 m wide) every judged scene is unchanged (S1-S3,
    holdout1-3 and the real files scene by scene, close range per sensor at the same commit) while
    scree goes 0.650 -> 0.697 and forest 0.389 -> 0.419: on by default. Fooled by a rock seen on one
    facet inclined 25-60 deg over a metre (dropped) and by a heap with a flat crown seen in part (kept).

``ground_swell``
    A swell of the ground is the ground: a cluster of the ground's own colour (``ground_color_overlap`` above
    ``swell_min_color_overlap``) that rises out of it without an edge -- its lower flank (``slope_flank_deg``)
    gentler than ``swell_max_flank_slope`` and, like loose material, fewer than ``min_steep_fraction`` of its
    normals steeper than ``steep_angle`` -- is soil relief or a soil mound, not rock. A rock is a body of its
    own: where its colour is the soil's, its foot, its rim or its girth still stands steep out of the ground.
    The case it was written for: close-range stereo views, whose in-cell noise is a tenth of the soil's relief
    (a matcher's noise is correlated over a cell); the ground fit runs under the soil (45 % of the soil above
    the band on our stereo views) and its swells, 1-4 cm high and up to 0.8 m wide, grow into clusters no other
    criterion rejects (they protrude, rest on the ground, are coherent and flat). On our close-range views
    (20 seeds x 4 sensors x plain / cluttered ground x standard / wide ranges) it rejects 76 clusters of 206k
    points, none of them rock (64 on stereo views); on the tunable field scenes (S1-S3, the presets, the
    confusers, holdout1) none. Fooled by a rock of the soil's colour
    flush with it or rising out of it at under 20 deg with no steep side (a pavement, a buried dome, a
    gently tilted slab with a buried rim: dropped), and by a swell of another colour than the soil round it
    (kept). Unknown colour (nan), or no ground round the cluster to compare: kept. The steep part shares the
    heap test's limit, so ``min_steep_fraction`` 0 (the heap test off) turns this test off too.

Before the table, ``split_loose_sheets`` takes the sheet of loose material out of a cluster that growth
joined to the boulders resting on it (scree with boulders): the sheet lies on a smooth surface at its
angle of repose, the boulders stand out of it (see its docstring for what it tests and what fools it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rocksight import _kernels
from rocksight.geometry.neighbors import nearest_labels, pairs_where
from rocksight.geometry.order_stats import median, percentile

# The decision's criteria in the order a reason is reported (the first failing one is the reason).
CRITERIA = ("not_protruding", "floating", "incoherent", "cylinder", "heap", "ground_swell")

# The table's columns (all (k,) float64 arrays), with their units.
COLUMNS = {
    "points": "points",
    "area": "m^2 (points x median spacing^2, at the local sampling density)",
    "h05": "m above the support surface (5th percentile)",
    "h50": "m (median)",
    "h90": "m (90th percentile)",
    "height_extent": "m (h95 - h05)",
    "rest_h05": "m above the surface it rests on, raised islands (a ledge, a slab top) included (5th percentile)",
    "width": "m: horizontal extent along the cluster's major horizontal axis (p95 - p05)",
    "depth": "m: horizontal extent along its minor horizontal axis (p95 - p05)",
    "tilt2_mean": "mean (n . up)^2: 1 = every normal vertical (a flat top), 0 = every normal horizontal",
    "top_share": "share of normals within 45 deg of up",
    "steep_share": "share of normals more than steep_angle from up",
    "slope_median_deg": "median angle between the normals and up (0 = flat, 90 = vertical)",
    "slope_p10_deg": "10th percentile of the angle between the normals and up (the flattest tenth of the surface)",
    "slope_p90_deg": "90th percentile of the same (the steepest tenth)",
    "slope_flank_deg": "median slope of the points at 20-40 % of the cluster's height span (h05 to h95): its lower "
                       "flank",
    "slope_crown_deg": "median slope of the points in the top 40 % of that span (60-100 %): its crown",
    "normal_eig1": "largest eigenvalue of mean(n n^T) (1 = a plane)",
    "normal_eig2": "middle eigenvalue (~1/2 with eig1 on a cylinder)",
    "normal_eig3": "smallest eigenvalue (~0 on a cylinder or a plane)",
    "normal_axis_up_deg": "deg between the dominant normal direction and up (0 = a flat top, 90 = a wall)",
    "cylinder_axis_up_deg": "deg between the least normal direction (a cylinder's axis) and up",
    "axis_length": "m: extent along the cylinder axis (p95 - p05 of the points projected on it)",
    "cross_width": "m: extent across the cylinder axis (p95 - p05 along the major axis of the points' cross-section)",
    "cross_depth": "m: extent across the axis along the cross-section's minor axis (a half cylinder seen from one "
                   "side: ~0.4 x cross_width; a flat ridge or slab edge: much less)",
    "roundness": "share of normals between the two main normal directions across the axis (22.5-67.5 deg from "
                 "either): ~0.5 on a round cylinder or a dome, ~0 on one plane or on two faces meeting at an edge",
    "trimmed_axial": "mean (n . axis)^2 of the three quarters of the normals most nearly perpendicular to one axis "
                     "(a trimmed fit, ``trimmed_cylinder``: ~0 where three quarters of the surface are one cylinder)",
    "trimmed_axis_up_deg": "deg between that trimmed cylinder's axis and up",
    "trimmed_length": "m: the trimmed cylinder's points' extent along its axis (p95 - p05)",
    "trimmed_width": "m: their extent across it (p95 - p05 along the major axis of their cross-section)",
    "trimmed_roundness": "roundness (as ``roundness``) of the trimmed cylinder's points round its axis",
    "trimmed_radius": "m: radius of the circle most of the trimmed cylinder's points lie on across its axis (an "
                      "algebraic circle fit to their cross-section refitted without the points beyond "
                      "CIRCLE_TRIM_SIGMAS robust sigmas of it, ``trimmed_circle_fit``)",
    "trimmed_circle_rms": "RMS distance of the points it kept from that circle over its radius (~0 on one round "
                          "cylinder at one radius: a log, a stump; larger where the radius changes along the axis)",
    "trimmed_circle_noise": "the same RMS in metres over the support surface's noise (its median neighbourhood "
                            "residual, as ``residual_rel``): ~1.5 where a cylinder's points are off their circle by "
                            "the range noise alone (nan without a ground residual)",
    "residual_rel": "median RMS distance of a point's neighbourhood from its own plane (sqrt lambda3), over the "
                    "same of the support surface: 1 = as smooth as the ground under its noise, > 1 rougher",
    "turn_median_deg": "median angle between the normals of neighbour pairs inside the cluster",
    "facing": "mean resultant length of the downslope directions of the sloping normals (1 = one facet or one "
              "slope facing one way, ~0.64 a cone seen from one side, 0 = a pile seen all round)",
    "chroma_r": "mean chromaticity r/(r+g+b) (nan without colour)",
    "chroma_g": "mean chromaticity g/(r+g+b)",
    "chroma_spread": "RMS chromaticity distance to the cluster mean",
    "ground_color_overlap": "Bhattacharyya coefficient of two Gaussians in chromaticity (r, g): the cluster's "
                            "points above the support band against the support-band points round it (in the "
                            "annulus 1.5-3 x its 90th-percentile horizontal radius from its centre, nearest "
                            "centre deciding, ``ground_annulus``); 1 = the ground's own colour, ~0 another colour "
                            "(nan without colour or with fewer than 20 known points in either)",
}


@dataclass(frozen=True)
class DecisionThresholds:
    """The thresholds the decision compares the table with (metres, degrees, shares)."""

    min_protrusion: float
    max_base_height: float
    turn_limit_deg: float
    ground_turn_deg: float
    max_cylinder_axial: float
    min_cylinder_roundness: float
    max_trunk_axis_angle: float
    min_trunk_slenderness: float
    min_log_slenderness: float
    min_steep_fraction: float
    heap_min_slope: float
    heap_max_base_ratio: float
    max_trimmed_axial: float = 0.02  # max_cylinder_axial of the trimmed cylinder (three quarters); 0 = off
    max_round_axial: float = 0.0  # a standing trimmed cylinder this tight and round at one radius: no slenderness; 0 = off
    max_circle_rms: float = 0.0  # ... its points' RMS off one circle round the axis, over the radius, at most this
    max_circle_noise: float = 0.0  # ... or that RMS in metres at most this x the ground's noise (a noisy scan)
    min_round_points: float = 100.0  # ... on clusters of at least this many points (fewer: fit and circle are noise)
    heap_band_min_slope: float = 0.0  # deg; 0 = the slope band off
    heap_band_max_slope: float = 0.0  # deg
    heap_band_min_width: float = 0.0  # m: and at least this wide (a slope of loose material, not one rock facet)
    heap_grain_size: float = 0.0  # m: the heap seen whole only where resolution > this / GRAIN_RESOLVED_SPACINGS; 0 = always
    heap_max_steepening: float = 18.0  # deg: heap seen whole only if its flank is at most this steeper than its crown
    heap_max_color_overlap: float = 0.0  # not a heap: a distinct rigid body, its colour overlapping its ground's at
    heap_color_max_roughness: float = 2.0  # most this, its residual_rel at most this; colour limit 0 = off
    swell_min_color_overlap: float = 1.0  # ground_swell: the ground's colour (overlap above this; >= 1 = off) and
    swell_max_flank_slope: float = 0.0  # deg: no edge (its lower flank less steep than this)
    resolution: float = float("nan")  # m: the cloud's sampling resolution, sqrt of the surface area per point

    def as_dict(self) -> dict:
        return {k: float(v) for k, v in self.__dict__.items()}


# A grain is resolved (its own faces carry their own normals, growth can tell it from its neighbours) when it spans
# at least this many sampling steps.
GRAIN_RESOLVED_SPACINGS = 3.0


def grains_unresolved(resolution: float, grain_size: float) -> bool:
    """True where loose material of ``grain_size`` (m) is not resolved at the cloud's sampling ``resolution`` (m).

    ``resolution`` is the square root of the surface area per point (``RockSegmenter`` takes it from the
    median distance to the k-th neighbour: a grid's step and a random sampling's nominal spacing alike, where
    the nearest-neighbour distance would halve the latter). A heap seen whole is a smooth cone at its angle of
    repose only while its grains are below the resolution; when they span ``GRAIN_RESOLVED_SPACINGS`` steps they
    are separate bodies (pebbles grown as clusters of their own, or steep grain faces in the normals).
    ``grain_size`` 0, or an unknown resolution: always unresolved (the test applies).
    """
    if not grain_size > 0 or not np.isfinite(resolution):
        return True
    return bool(GRAIN_RESOLVED_SPACINGS * resolution > grain_size)


def failing(table: dict, t: DecisionThresholds) -> dict:
    """{criterion: (k,) bool}: which clusters fail each criterion (see the module docstring)."""
    nan_false = lambda a: np.nan_to_num(a, nan=0.0)  # empty statistics never fail a test

    def cylinder_of(axial, max_axial, axis_up_deg, length, width, roundness):
        standing = axis_up_deg <= t.max_trunk_axis_angle
        long = length >= np.where(standing, t.min_trunk_slenderness, t.min_log_slenderness) * width
        # a lying body must also be round: a wall's or a ledge's face is long and flat, its normals one way
        round_ = standing | (roundness >= t.min_cylinder_roundness)
        return (axial <= max_axial) & long & round_

    # the whole cluster is one cylinder, or three quarters of it are (a branch stub, a log across it)
    cylinder = (cylinder_of(table["normal_eig3"], t.max_cylinder_axial, table["cylinder_axis_up_deg"],
                            table["axis_length"], table["cross_width"], table["roundness"])
                | (cylinder_of(table["trimmed_axial"], t.max_trimmed_axial, table["trimmed_axis_up_deg"],
                               table["trimmed_length"], table["trimmed_width"], table["trimmed_roundness"])
                   & (t.max_trimmed_axial > 0)))
    # or it stands, and three quarters of it are round at one radius about that upright axis, however short: a
    # stump (a rock at rest has no upright side of one radius: its horizontal radius changes with height)
    cylinder |= ((table["trimmed_axis_up_deg"] <= t.max_trunk_axis_angle) & (table["trimmed_axial"] <= t.max_round_axial)
                 & (table["trimmed_roundness"] >= t.min_cylinder_roundness)
                 & ((table["trimmed_circle_rms"] <= t.max_circle_rms)
                    | (table["trimmed_circle_noise"] <= t.max_circle_noise))
                 & (table["points"] >= t.min_round_points)
                 & (t.max_round_axial > 0))
    # at its angle of repose: a heap seen whole (no steep flank, mostly sloping, a crown allowed), or a slope of
    # loose material seen in part (its whole extent inclined within one band: no flat part, no steep part)
    whole = (table["steep_share"] < t.min_steep_fraction) & (table["slope_median_deg"] >= t.heap_min_slope)
    whole &= grains_unresolved(t.resolution, t.heap_grain_size)
    if t.heap_max_steepening > 0:  # straight flanks at one angle, not a convex body steepening from its crown down
        whole &= ~(table["slope_flank_deg"] - table["slope_crown_deg"] > t.heap_max_steepening)
    band = ((table["slope_p10_deg"] >= t.heap_band_min_slope) & (table["slope_p90_deg"] <= t.heap_band_max_slope)
            & (table["width"] >= t.heap_band_min_width) if t.heap_band_min_slope > 0 else np.zeros(len(whole), bool))
    heap = (whole | band) & (table["h05"] <= t.heap_max_base_ratio * table["h90"])
    if t.heap_max_color_overlap > 0:  # loose material is its ground's stuff or no rigid surface: a rock is neither
        own_material = table["ground_color_overlap"] <= t.heap_max_color_overlap  # (nan, colour unknown: False)
        rigid = ~(table["residual_rel"] > t.heap_color_max_roughness)  # (nan, roughness unknown: True)
        heap &= ~(own_material & rigid)
    return {
        "not_protruding": ~(table["h90"] >= t.min_protrusion),
        "floating": nan_false(table["rest_h05"]) > t.max_base_height,
        "incoherent": nan_false(table["turn_median_deg"]) > t.turn_limit_deg,
        "cylinder": cylinder,
        "heap": heap if t.min_steep_fraction > 0 else np.zeros(len(heap), bool),
        # of the ground's own colour and rising out of it without an edge: a gentle lower flank and, as loose
        # material, no steep part anywhere (nan, colour or flank unknown: kept)
        "ground_swell": ((np.nan_to_num(table["ground_color_overlap"], nan=0.0) > t.swell_min_color_overlap)
                         & (np.nan_to_num(table["slope_flank_deg"], nan=90.0) < t.swell_max_flank_slope)
                         & (np.nan_to_num(table["steep_share"], nan=1.0) < t.min_steep_fraction)),
    }


def decide(table: dict, thresholds: DecisionThresholds) -> tuple[np.ndarray, list]:
    """(k,) bool keep, and per cluster the reason it is rejected (the first failing criterion) or None."""
    fails = failing(table, thresholds)
    k = len(table["points"])
    keep = np.ones(k, dtype=bool)
    reason: list = [None] * k
    for name in CRITERIA:
        newly = fails[name] & keep
        for i in np.flatnonzero(newly):
            reason[i] = name
        keep &= ~fails[name]
    return keep, reason


def table_rows(table: dict, keep: np.ndarray, reason: list, ids: np.ndarray | None = None) -> list[dict]:
    """The table as JSON-ready rows (one dict per cluster: its columns, ``keep`` and ``reason``)."""
    rows = []
    for i in range(len(keep)):
        row = {"id": int(i if ids is None else ids[i])}
        for name in COLUMNS:
            v = float(table[name][i])
            row[name] = round(v, 5) if np.isfinite(v) else None
        row["keep"] = bool(keep[i])
        row["reason"] = reason[i]
        rows.append(row)
    return rows


# ---------------------------------------------------------------------------------------------- the table
def cluster_table(clusters: np.ndarray, *, xyz: np.ndarray, height: np.ndarray, normals: np.ndarray, up: np.ndarray,
                  plane: np.ndarray, pairs: np.ndarray, color: np.ndarray | None, weights: np.ndarray | None,
                  spacing: float, steep_angle: float, residual: np.ndarray | None = None,
                  ground_residual: float = float("nan"), rest_height: np.ndarray | None = None,
                  inside_pairs: tuple[np.ndarray, np.ndarray] | None = None, support: np.ndarray | None = None,
                  min_radius: float = 0.0) -> dict:
    """The per-cluster feature table of ``COLUMNS``, for cluster ids 0..k-1 (k = clusters.max() + 1).

    Parameters
    ----------
    clusters : (N,) int, cluster id per point, -1 for none
    xyz : (N, 3) float64, metres
    height : (N,) float64, metres above the support surface
    normals : (N, 3) float64, unit (unoriented)
    up : (3,) float64, unit
    plane : (N, 2) float64, metres: horizontal coordinates (orthogonal to ``up``)
    pairs : (M, 2) int, neighbour pairs of the radius graph
    color : (N, 3) float64 chromaticity, or None
    weights : (N,) float64 or None: points a point stands for at the median sampling density
    spacing : float, metres, median point spacing
    steep_angle : float, radians
    residual : (N,) float64 metres, optional: sqrt of each neighbourhood's smallest covariance eigenvalue
    ground_residual : float, metres: the support surface's median of ``residual``
    rest_height : (N,) float64, metres, optional: height above the surface things rest on (raised islands
        included, ``segmentation.ground.GroundModel.rest_height``); None = ``height``
    inside_pairs : ((K,) int, (K,) int), optional: the indices into ``pairs`` of the pairs whose two ends are in
        the same cluster, ascending, and that cluster's id (a caller that gathered ``clusters`` over the pairs
        for another purpose passes them; None = gathered here)
    support : (N,) bool, optional: the support band (points within its noise band of the support surface); None =
        ``ground_color_overlap`` unknown (nan)
    min_radius : float, metres: the least radius of a cluster's ground annulus (``ground_annulus``)
    """
    k = int(clusters.max()) + 1 if (clusters >= 0).any() else 0
    inside = np.flatnonzero(clusters >= 0)  # the clustered points (np.take: faster than a boolean mask)
    pick = lambda a: np.take(a, inside, axis=0)  # noqa: E731
    c = pick(clusters)
    n = np.bincount(c, minlength=k).astype(np.float64)
    w = np.maximum(n, 1.0)
    mean = lambda v: np.bincount(c, weights=v, minlength=k) / w
    h = pick(height)
    nrm = pick(normals)
    cos_up = nrm @ up
    t = {"points": n}
    pw = np.ones(c.size) if weights is None else pick(weights)
    t["area"] = np.bincount(c, weights=pw, minlength=k) * spacing**2
    q = percentiles(h, c, (0.05, 0.5, 0.9, 0.95), k)
    t["h05"], t["h50"], t["h90"] = q[0], q[1], q[2]
    t["height_extent"] = q[3] - q[0]
    t["rest_h05"] = t["h05"] if rest_height is None else percentiles(pick(rest_height), c, (0.05,), k)[0]
    t["width"], t["depth"] = _horizontal_extents(pick(plane), c, k)
    t["tilt2_mean"] = mean(cos_up**2)
    t["top_share"] = mean((np.abs(cos_up) >= np.cos(np.radians(45.0))).astype(np.float64))
    t["steep_share"] = mean((np.abs(cos_up) < np.cos(steep_angle)).astype(np.float64))
    # slope quantiles without arccos of every point: the |cos| quantiles (cos is decreasing on [0, pi/2], so the
    # q-quantile of the slope is the arccos of the (1 - q)-quantile of |cos|)
    qc = percentiles(np.abs(cos_up), c, (0.9, 0.5, 0.1), k)
    t["slope_p10_deg"], t["slope_median_deg"], t["slope_p90_deg"] = np.degrees(np.arccos(np.clip(qc, 0.0, 1.0)))
    # the slope of the lower flank (20-40 % of the height span) and of the crown (its top 40 %): ``heap``'s convexity
    rel = (h - np.take(q[0], c)) / np.maximum(np.take(q[3] - q[0], c), 1e-12)
    for name, lo, hi in (("slope_flank_deg", 0.2, 0.4), ("slope_crown_deg", 0.6, 1.0)):
        band = (rel >= lo) & (rel < hi)
        qb = percentiles(np.compress(band, np.abs(cos_up)), np.compress(band, c), (0.5,), k)[0]
        t[name] = np.degrees(np.arccos(np.clip(qb, 0.0, 1.0)))
    vals, vecs = _normal_eigen(nrm, c, k)
    t["normal_eig1"], t["normal_eig2"], t["normal_eig3"] = vals[:, 2], vals[:, 1], vals[:, 0]
    t["normal_axis_up_deg"] = np.degrees(np.arccos(np.clip(np.abs(vecs[:, 2, :] @ up), 0.0, 1.0)))
    t["cylinder_axis_up_deg"] = np.degrees(np.arccos(np.clip(np.abs(vecs[:, 0, :] @ up), 0.0, 1.0)))
    pts = pick(xyz)
    t["axis_length"], t["cross_width"], t["cross_depth"], t["roundness"] = _cylinder_extents(pts, nrm, c, vecs, k)
    # the cylinder three quarters of the surface lie on (a log with a branch stub, a shorter log across it, a log
    # and what it touches): its axis, and its points' extents along and across it (see ``trimmed_cylinder``)
    t["trimmed_axial"], cvecs, on = trimmed_cylinder(nrm, c, k, vecs, xyz=pts)
    t["trimmed_axis_up_deg"] = np.degrees(np.arccos(np.clip(np.abs(cvecs[:, 0, :] @ up), 0.0, 1.0)))
    pts_on, c_on = np.compress(on, pts, axis=0), np.compress(on, c)  # the trimmed cylinder's points
    t["trimmed_length"], t["trimmed_width"], _, t["trimmed_roundness"] = _cylinder_extents(
        pts_on, np.compress(on, nrm, axis=0), c_on, cvecs, k)
    # the circle most of them lie on: a stump's flared foot, the splinters of its top or the litter grown against it
    # are set aside, a rock's systematic departure from one radius is not (``trimmed_circle_fit``)
    t["trimmed_radius"], t["trimmed_circle_rms"] = trimmed_circle_fit(pts_on, c_on, cvecs, k)
    t["trimmed_circle_noise"] = (t["trimmed_circle_rms"] * t["trimmed_radius"] / ground_residual
                                 if ground_residual > 0 else np.full(k, np.nan))
    t["turn_median_deg"] = np.degrees(_median_turn(clusters, normals, pairs, k, inside_pairs))
    if residual is None or not ground_residual > 0:
        t["residual_rel"] = np.full(k, np.nan)
    else:
        t["residual_rel"] = percentiles(pick(residual), c, (0.5,), k)[0] / ground_residual
    t["facing"] = _facing(nrm, cos_up, up, c, k)
    if color is None:
        for name in ("chroma_r", "chroma_g", "chroma_spread"):
            t[name] = np.full(k, np.nan)
    else:
        col = pick(color)
        known = ~np.isnan(col[:, 0])  # unknown colour (NaN) gives no evidence: the known points' statistics
        if known.all():
            r, g, b = mean(col[:, 0]), mean(col[:, 1]), mean(col[:, 2])
            d2 = (col[:, 0] - r[c]) ** 2 + (col[:, 1] - g[c]) ** 2 + (col[:, 2] - b[c]) ** 2
            spread2 = mean(d2)
        else:
            wk = np.bincount(c, weights=known.astype(np.float64), minlength=k)
            with np.errstate(invalid="ignore", divide="ignore"):  # no known point: NaN, as without colour
                kmean = lambda v: np.bincount(c, weights=np.where(known, v, 0.0), minlength=k) / wk
                r, g, b = kmean(np.nan_to_num(col[:, 0])), kmean(np.nan_to_num(col[:, 1])), kmean(np.nan_to_num(col[:, 2]))
                d2 = (col[:, 0] - r[c]) ** 2 + (col[:, 1] - g[c]) ** 2 + (col[:, 2] - b[c]) ** 2
                spread2 = kmean(np.nan_to_num(d2))
        t["chroma_r"], t["chroma_g"] = r, g
        t["chroma_spread"] = np.sqrt(spread2)
    t["ground_color_overlap"] = ground_color_overlap(clusters, k, plane=plane, color=color, support=support,
                                                     min_radius=min_radius)
    empty = n == 0
    for name, value in t.items():
        if name not in ("points", "area"):
            t[name] = np.where(empty, np.nan, value)
    return t


def gaussians(values: np.ndarray, labels: np.ndarray, k: int):
    """Per label 0..k-1: (k,2) means, (k,2,2) covariances (regularised), (k,) counts of 2-D ``values``."""
    n = np.bincount(labels, minlength=k).astype(np.float64)
    w = np.maximum(n, 1.0)
    mean = np.stack([np.bincount(labels, weights=values[:, d], minlength=k) for d in range(2)], 1) / w[:, None]
    dv = values - mean[labels]
    cov = np.empty((k, 2, 2))
    for p in range(2):
        for q in range(2):
            cov[:, p, q] = np.bincount(labels, weights=dv[:, p] * dv[:, q], minlength=k) / w
    cov += np.eye(2) * 1e-5  # floor: 8-bit quantisation of chromaticity ~ 1/(3 x 255)
    return mean, cov, n


def bhattacharyya(m1, c1, m2, c2) -> np.ndarray:
    """(k,) Bhattacharyya coefficient exp(-D_B) of pairs of 2-D Gaussians (1 = identical, 0 = disjoint)."""
    c = 0.5 * (c1 + c2)
    det = lambda m: m[:, 0, 0] * m[:, 1, 1] - m[:, 0, 1] * m[:, 1, 0]  # noqa: E731
    dc = det(c)
    d = m1 - m2
    maha = (c[:, 1, 1] * d[:, 0] ** 2 - 2.0 * c[:, 0, 1] * d[:, 0] * d[:, 1] + c[:, 0, 0] * d[:, 1] ** 2) / dc
    db = maha / 8.0 + 0.5 * np.log(dc / np.sqrt(det(c1) * det(c2)))
    return np.exp(-db)


# fewer points of known colour than this on either side: the two colour models are not compared
MIN_COLOR_POINTS = 20


def color_models(body: np.ndarray, body_of: np.ndarray, ground: np.ndarray, ground_of: np.ndarray, k: int):
    """Per cluster 0..k-1 a chromaticity Gaussian of its body and one of its ground, and how much they overlap.

    Returns ((k,2) mean, (k,2,2) cov) of the body, the same of the ground, and (k,) their Bhattacharyya
    coefficient, nan where either side has fewer than ``MIN_COLOR_POINTS`` points.

    Parameters
    ----------
    body, ground : (B, 2), (G, 2) float64 chromaticity (r, g) of known colour
    body_of, ground_of : (B,), (G,) int, the cluster each belongs to, < k
    """
    m_body, c_body, n_body = gaussians(body, body_of, k)
    m_ground, c_ground, n_ground = gaussians(ground, ground_of, k)
    overlap = bhattacharyya(m_body, c_body, m_ground, c_ground)
    overlap[(n_body < MIN_COLOR_POINTS) | (n_ground < MIN_COLOR_POINTS)] = np.nan
    return (m_body, c_body), (m_ground, c_ground), overlap


def ground_annulus(plane: np.ndarray, clusters: np.ndarray, k: int, candidates: np.ndarray,
                   min_radius: float) -> tuple[np.ndarray, np.ndarray]:
    """The ground round each cluster: (indices ascending, (G,) cluster id) of the ``candidates`` points in its annulus.

    The annulus of a cluster spans 1.5-3 x its footprint's radius (the 90th percentile of its points'
    horizontal distance from their centroid, at least ``min_radius``) from its centroid; a point belongs to
    the annulus of the nearest centre only (so the ground between two rocks is counted once). Near enough to
    be the ground the body stands on, far enough to be clear of its foot.

    Parameters
    ----------
    plane : (N, 2) float64, horizontal coordinates
    clusters : (N,) int, cluster id per point (-1 none), ids < k
    candidates : (N,) bool, the points that may be ground (e.g. unclustered support-band points of known colour)
    min_radius : float, same units
    """
    rock = clusters >= 0
    c = clusters[rock]
    count = np.bincount(c, minlength=k).astype(np.float64)
    centre = np.stack([np.bincount(c, weights=plane[rock, d], minlength=k) for d in range(2)], 1)
    centre /= np.maximum(count, 1)[:, None]
    radial = np.linalg.norm(plane[rock] - centre[c], axis=1)
    radius = np.maximum(percentiles(radial, c, (0.9,), k)[0], min_radius)
    idx = np.flatnonzero(candidates)
    live = np.flatnonzero(count > 0)  # ids emptied by earlier steps have no centre
    if not live.size or not idx.size:
        return idx[:0], np.zeros(0, dtype=np.intp)
    # the nearest centre within every annulus's outer edge (a point farther from every centre is in none), by
    # the nearest-label search on the plane's coordinates (z = 0: the same sums as a 2-D search)
    flat = lambda xy: np.column_stack([xy, np.zeros(len(xy))])  # noqa: E731
    reach = float(np.nextafter(3.0 * float(radius[live].max()), np.inf))
    dc, nc = nearest_labels(flat(centre[live]), np.arange(len(live)), flat(plane[idx]), reach)
    found = nc >= 0
    idx, dc, nc = idx[found], dc[found], live[nc[found]]
    ring = (dc >= 1.5 * radius[nc]) & (dc <= 3.0 * radius[nc])
    return idx[ring], nc[ring]


def ground_color_overlap(clusters: np.ndarray, k: int, *, plane: np.ndarray, color: np.ndarray | None,
                         support: np.ndarray | None, min_radius: float) -> np.ndarray:
    """(k,) the table's ``ground_color_overlap``: how much a cluster has the colour of the ground round it.

    Two Gaussians in chromaticity (r, g) per cluster -- its points above the support band, and the unclustered
    support-band points in its ``ground_annulus`` -- and their Bhattacharyya coefficient; nan without colour or
    support, or where either has fewer than ``MIN_COLOR_POINTS`` points of known colour.
    """
    if color is None or support is None or k == 0:
        return np.full(k, np.nan)
    chroma = color[:, :2]
    known = ~np.isnan(chroma[:, 0])
    ground_idx, ground_of = ground_annulus(plane, clusters, k, (clusters < 0) & support & known, min_radius)
    top = (clusters >= 0) & ~support & known
    return color_models(chroma[top], clusters[top], chroma[ground_idx], ground_of, k)[2]


# Pair curvature is read only where both normals are within this of up: which side a steeper normal faces is a guess.
CURVATURE_MAX_TILT = float(np.radians(70.0))


def pair_curvature(xyz: np.ndarray, normals: np.ndarray, up: np.ndarray, pairs: np.ndarray,
                   max_slope_cos: float) -> tuple[np.ndarray, np.ndarray]:
    """(M,) 1/m: the normal's change along each pair over its length, (n_b - n_a) . (p_b - p_a) / |p_b - p_a|^2,
    with both normals turned to the upper hemisphere of ``up`` (> 0 convex: the surface bends away from its
    inside, a dome; < 0 concave: a crease); (M,) bool: the pairs where both normals have |n . up| >=
    ``max_slope_cos`` (which side a near-horizontal normal faces is a guess).
    """
    a, b = pairs[:, 0], pairs[:, 1]
    cu = normals @ up
    sign = np.where(cu < 0, -1.0, 1.0)
    na, nb = normals[a] * sign[a, None], normals[b] * sign[b, None]
    d = xyz[b] - xyz[a]
    dd = np.einsum("ij,ij->i", d, d)
    kap = np.einsum("ij,ij->i", d, nb - na) / np.where(dd > 0, dd, 1.0)
    ok = (np.abs(cu[a]) >= max_slope_cos) & (np.abs(cu[b]) >= max_slope_cos) & (dd > 0)
    return kap, ok


def split_loose_sheets(clusters: np.ndarray, *, xyz: np.ndarray, up: np.ndarray, plane: np.ndarray,
                       slope_band: tuple[float, float], min_width: float, min_body_points: float,
                       body_sigmas: float = 3.0, min_sheet_share: float = 0.6,
                       sheet_tile: float = 1.0, height: np.ndarray | None = None,
                       low_sheet_ratio: float = 0.0, normals: np.ndarray | None = None,
                       pairs: np.ndarray | None = None, max_sheet_convexity: float = 0.5,
                       color: np.ndarray | None = None, support: np.ndarray | None = None,
                       contact_distance: float = 0.0, sheet_min_color_overlap: float = 1.0) -> tuple[np.ndarray, int]:
    """Clusters with the sheet of loose material they were grown over taken out: the rocks standing on it stay.

    Scree (and a talus apron or a gravel bank) is a sheet of loose stones lying at its angle of repose over
    its whole extent; a boulder resting on it stands out of it by its own size, the stones by their grain size.
    Growth joins the two where the boulder's flank meets the sheet. For each cluster alone a smooth surface (a
    quadric height field over the horizontal plane, trimmed at 2.5 sigma of its residuals six times) is fitted; the
    points within ``body_sigmas`` sigma of it are the sheet, the rest are bodies on it. The sheet is loose
    material and is taken out of the cluster when

    - its own surface lies within ``slope_band`` (deg, the 10th and 90th percentiles of the fitted surface's
      slope at its points: at the angle of repose everywhere, with no flat and no steep part -- the slope of
      the fitted surface, not of the point normals, which the grains and the noise scatter),
    - it is at least ``min_width`` m across (p95 - p05 along its major horizontal axis: a slope, not one
      inclined facet of a rock) and holds at least ``min_sheet_share`` of the cluster's points,
    - and at least ``min_body_points`` points stand out of it (without bodies on it the cluster is left to
      the decision: a 2 m wide tilted rock surface at 32 deg exists on S1 seed 1, and a sheet alone was not
      told from it here).

    Measured on the tunable scenes (S1-S3 seeds 0-2, the presets, holdout1 and the scree / forest presets,
    clusters of >= 300 points): only a scree sheet with boulders on it qualified (scree seed 1: 5131 points,
    14 % rock; its sheet 32-37 deg and 5 % rock, its bodies 95 % rock); the rock clusters that have bodies by
    this fit have surfaces with flat parts (10th percentile 2-21 deg). What fools it: a rock with a smooth
    face at 25-42 deg over a metre with something standing on it (its face is dropped, the rest kept); a
    sheet whose boulders the fit absorbs (the surface bends round a boulder larger than the sheet's
    curvature allows: nothing split); the boulders' lowest parts within the sheet's band stay with the sheet.

    Which points leave with a sheet so found is measured against the sheet's local surface: one quadric over
    a 2-5 m fan with lobes, a toe and lumps leaves residuals of 2.5-4 cm, so a block sunk 10-45 % in the scree
    stands out of it by little more than that and its lower half went with the sheet. Over ``sheet_tile`` m (a
    square of the horizontal plane) the sheet is a plane within its grains' scatter: a plane trimmed as the
    quadric is (2.5 sigma, six times) is fitted to the quadric's residuals in each tile that holds at least
    ``LOCAL_SHEET_MIN_POINTS`` of the quadric's inliers, and there a point is a body when it stands
    ``body_sigmas`` sigma (of the local planes' residuals) out of its tile's plane; in a tile without a plane
    the quadric decides. Physical property: a boulder stands out of the slope right round it by more than the
    slope's grains do; the sheet's stones do not. Which clusters are split is decided by the quadric alone,
    as before. Measured on the tunable talus preset (blocks 0.3-1.5 m, 10-45 % sunk, 20-36 deg), seeds 0-3:
    221 rock points more, 10 fewer, gravel +61 / -41; on scree seeds 0-1 rock +109, gravel +109 / -390 (the
    local sigma, 1.2-2.7 cm against the quadric's 1.5-3.9 cm, passes fewer stones as bodies). Fooled by: a
    block covering most of a tile (its plane follows the block, which goes with the sheet: talus seed 0 lost
    10 flank points so) and a sheet stone standing out more than its grains' scatter (a body, as before).

    A sheet also lies on the ground at any slope up to ``hi`` and whatever its width (with ``height``, (N,) m
    above the support surface, ``low_sheet_ratio`` > 0 and ``normals``, ``pairs``: the radius graph's): its
    points' 90th-percentile height is at most ``low_sheet_ratio`` x that of the bodies standing out of it, and it
    is no convex body (the median ``pair_curvature`` of its inside pairs, normals within ``CURVATURE_MAX_TILT``
    of up, at most ``max_sheet_convexity`` 1/m). Physical property: a bed of gravel or soil lies on the ground and
    follows it, a layer a few grains thick; a rock resting in it stands out of it by its own size; a rock's own
    surface curves away from its inside (~2 / its size). At close range a stereo camera's block matching
    smooths a gravel bed whose 1-3 cm grains stand above the ground band into one coherent surface, and
    growth joins it to the rock: on the tunable close-range views two such clusters (0.74 m across, median
    slope 12 deg, 56-64k points of which 4.4k rock) were kept whole as if flat slabs, the strike planned on
    the bed. Measured: their beds 2.4 and 3.0 cm high (90th percentile) against 5.5 and 12.3 cm for the rock,
    convexity 0.08 and 0.13. On the tunable sets the clusters that reach the curvature test: in the 49 field
    scenes a 2 m dome with a shrub standing on it (domes seed 1: 0.19 m against 0.54 m, convexity 1.07, kept:
    without the curvature test it was lost, IoU 0.715 -> 0.275), a scree sheet (0.86, kept) and two talus
    sheets (0.45, 0.33: split, as the slope band splits them anyway), labels identical on all 49; in our 160
    close-range views only stereo ones, 21 of 40, the beds at 0.00-0.39 (split) and 0.69-1.20 (kept). What
    fools it: a thin slab or a pavement with a stone on it at least twice its height (the slab leaves, with the
    sheet), a bed higher than half the rock in it (stays: view 11's bed is at 0.44 of its rock), a rounded
    bed (stays), a sheet whose rock the quadric absorbs (nothing split).

    A bed of soil whose clods stand above the ground band is convex at the pair scale: all of it above the band
    is clod tops (a close-range stereo view's soil: median pair curvature 1.0 1/m, as the 2 m dome's 1.07). With
    ``color``, ``support`` and ``sheet_min_color_overlap`` < 1 such a sheet still leaves when it has the colour of
    the support band it lies on (the band's unclustered points within ``contact_distance`` of it; Bhattacharyya
    overlap above the limit): the ground's own cover, where a rock's dome is its own colour. On the tunable field
    scenes no label changes (the dome's colour is not its ground's); on our close-range stereo views rock IoU
    0.768 -> 0.786 (wide ranges 0.590 -> 0.654). What fools it: a dome of the soil's own colour with something
    standing on it (its dome leaves with the sheet).

    Returns the cluster ids with the sheets' points set to -1, and how many clusters were split.
    """
    lo, hi = slope_band
    may_lie_low = height is not None and normals is not None and pairs is not None and low_sheet_ratio > 0
    if min_width <= 0 or not (clusters >= 0).any():
        return clusters, 0
    k = int(clusters.max()) + 1
    counts = np.bincount(clusters[clusters >= 0], minlength=k)
    need = max(2.0 * min_body_points, 200.0)
    candidates = np.flatnonzero(counts >= need)
    if candidates.size == 0:
        return clusters, 0
    order = np.argsort(clusters, kind="stable")
    starts = np.concatenate([[0], np.cumsum(np.bincount(clusters + 1, minlength=k + 1))])[1:]  # after the -1s
    w_all = xyz @ up
    out = clusters
    split = 0
    for c in candidates:
        idx = order[starts[c]:starts[c] + counts[c]]
        uv = plane[idx] - plane[idx].mean(axis=0)
        if float(np.hypot(*np.ptp(uv, axis=0))) < min_width and not may_lie_low:
            continue  # a sheet's width (p95 - p05 along an axis) cannot exceed the cluster's horizontal span
        u, v, w = uv[:, 0], uv[:, 1], w_all[idx]
        a = np.column_stack([np.ones_like(u), u, v, u * u, u * v, v * v])
        keep = np.ones(len(idx), dtype=bool)
        for _ in range(6):
            ak = a[keep]
            coef = np.linalg.solve(ak.T @ ak, ak.T @ w[keep])  # normal equations: well posed on centred metres
            r = w - a @ coef
            sigma = 1.4826 * median(np.abs(r[keep] - median(r[keep])))
            if not sigma > 0:
                break
            again = np.abs(r) <= 2.5 * sigma
            if np.array_equal(again, keep):
                break  # the same points give the same fit
            keep = again
        if not sigma > 0:
            continue
        sheet = r <= body_sigmas * sigma
        bodies = int(len(idx) - sheet.sum())
        if sheet.mean() < min_sheet_share or bodies < min_body_points:
            continue
        gu = coef[1] + 2.0 * coef[3] * u[sheet] + coef[4] * v[sheet]
        gv = coef[2] + coef[4] * u[sheet] + 2.0 * coef[5] * v[sheet]
        slope = np.degrees(np.arctan(np.hypot(gu, gv)))
        p10, p90 = percentile(slope, 10.0), percentile(slope, 90.0)
        low = False  # the sheet lies on the ground (see above)
        if may_lie_low and p90 <= hi:
            h_sheet = percentile(height[idx[sheet]], 90.0)
            h_body = percentile(height[idx[~sheet]], 90.0)
            low = bool(h_sheet <= low_sheet_ratio * h_body)
            if low:  # and no convex body: the median curvature of the sheet's inside pairs
                on = np.zeros(len(xyz), dtype=bool)
                on[idx[sheet]] = True
                kap, kok = pair_curvature(xyz, normals, up, pairs_where(pairs, on, both=1), np.cos(CURVATURE_MAX_TILT))
                low = bool(kok.any() and median(kap[kok]) <= max_sheet_convexity)
                if not low and sheet_min_color_overlap < 1.0:  # a convex sheet of the ground's own colour
                    low = _sheet_of_ground_colour(xyz, idx[sheet], color, support, clusters, contact_distance,
                                                  sheet_min_color_overlap)
        if not low:
            if p10 < lo or p90 > hi:
                continue
            width = _horizontal_extents(uv[sheet], np.zeros(int(sheet.sum()), dtype=np.int64), 1)[0][0]
            if width < min_width:
                continue
        if sheet_tile > 0:
            has, up_ = _stands_out_locally(uv, r, keep, body_sigmas, sheet_tile)
            sheet = np.where(has, ~up_, sheet)
        if out is clusters:
            out = clusters.copy()
        out[idx[sheet]] = -1
        split += 1
    return out, split


def _sheet_of_ground_colour(xyz, sheet_idx, color, support, clusters, contact_distance, min_overlap) -> bool:
    """True when a sheet's colour is that of the support-band points it lies on (within ``contact_distance`` of
    it, in no cluster): their chromaticity Gaussians overlap by more than ``min_overlap`` (Bhattacharyya)."""
    if color is None or support is None or not contact_distance > 0:
        return False
    chroma = color[:, :2]
    known = ~np.isnan(chroma[:, 0])
    body = sheet_idx[known[sheet_idx]]
    ground = np.flatnonzero(support & (clusters < 0) & known)
    if body.size < MIN_COLOR_POINTS or ground.size < MIN_COLOR_POINTS:
        return False
    dist, _ = nearest_labels(xyz[body], np.zeros(len(body), dtype=np.int64), xyz[ground], contact_distance)
    ground = ground[np.isfinite(dist)]
    overlap = color_models(chroma[body], np.zeros(len(body), dtype=np.int64), chroma[ground],
                           np.zeros(len(ground), dtype=np.int64), 1)[2][0]
    return bool(overlap > min_overlap)  # (nan: too few points of known colour: False)


# A tile's plane is fitted only where it holds at least this many of the sheet's points (three unknowns).
LOCAL_SHEET_MIN_POINTS = 30


def _stands_out_locally(uv: np.ndarray, r: np.ndarray, keep: np.ndarray, sigmas: float,
                        tile: float) -> tuple[np.ndarray, np.ndarray]:
    """(n,) bool twice: points whose tile has a plane, and points more than ``sigmas`` sigma above their tile's
    trimmed plane through the residuals ``r`` (bodies on the sheet).

    ``uv`` (n, 2) horizontal coordinates (m), ``r`` (n,) residuals of the quadric (m), ``keep`` its trimmed
    inliers (the start of the tiles' trimming). Tiles of ``tile`` m; a tile with fewer than
    ``LOCAL_SHEET_MIN_POINTS`` inliers has no plane (its points: False in both). Sigma is the MAD of all tiles'
    inlier residuals.
    """
    key = np.floor(uv / tile).astype(np.int64)
    key -= key.min(axis=0)
    t = key[:, 0] * (int(key[:, 1].max()) + 1) + key[:, 1]
    _, t = np.unique(t, return_inverse=True)
    nt = int(t.max()) + 1
    a = np.column_stack([np.ones(len(r)), uv[:, 0], uv[:, 1]])
    inl = keep.copy()
    out = np.zeros(len(r), dtype=bool)
    for _ in range(6):
        wk = inl.astype(np.float64)
        m = np.empty((nt, 3, 3))
        b = np.empty((nt, 3))
        for i in range(3):
            b[:, i] = np.bincount(t, wk * a[:, i] * r, nt)
            for j in range(i, 3):
                m[:, i, j] = m[:, j, i] = np.bincount(t, wk * a[:, i] * a[:, j], nt)
        fitted = m[:, 0, 0] >= LOCAL_SHEET_MIN_POINTS
        m[~fitted] = np.eye(3)
        b[~fitted] = 0.0
        m += 1e-9 * m[:, :1, :1] * np.eye(3)  # a tile whose points lie on one line (a scan line): still solvable
        coef = np.linalg.solve(m, b[..., None])[..., 0]
        res = r - np.einsum("ij,ij->i", a, coef[t])
        has = fitted[t]
        ref = res[inl & has]
        if ref.size == 0:
            return out, out
        sigma = 1.4826 * median(np.abs(ref - median(ref)))
        if not sigma > 0:
            return out, out
        again = has & (np.abs(res) <= 2.5 * sigma)
        if np.array_equal(again, inl):
            break
        inl = again
    return has, has & (res > sigmas * sigma)


def pair_cos(normals: np.ndarray, pairs: np.ndarray, index: np.ndarray, chunk: int = 1 << 20) -> np.ndarray:
    """(K,) |cos| of the angle between the (unoriented) normals of the pairs ``pairs[index]``:
    |(a0 b0 + a1 b1) + a2 b2|, that order of sums on both paths (einsum's own order depends on the build).

    By the compiled kernels when built (the same bits); else in chunks: the gathered (K, 3) normals of 20 M
    pairs (1.6 M points) would take 1 GB."""
    fast = _kernels.pair_cos(normals, pairs, index)
    if fast is not None:
        return fast
    out = np.empty(len(index))
    for start in range(0, len(index), chunk):
        sel = index[start:start + chunk]
        a = np.take(normals, np.take(pairs[:, 0], sel), axis=0)  # np.take: ~3x faster than fancy row indexing
        b = np.take(normals, np.take(pairs[:, 1], sel), axis=0)
        prod = a * b
        out[start:start + chunk] = np.abs((prod[:, 0] + prod[:, 1]) + prod[:, 2])
    return out


def inside_pairs_of(clusters: np.ndarray, pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((K,) int, (K,) int): the indices of the ``pairs`` whose two ends share a cluster (ascending), its id."""
    ca, cb = np.take(clusters, pairs[:, 0]), np.take(clusters, pairs[:, 1])
    same = np.flatnonzero((ca == cb) & (ca >= 0))
    return same, np.take(ca, same)


def _median_turn(clusters, normals, pairs, k: int, inside_pairs=None) -> np.ndarray:
    """(k,) radians: the (lower) median angle between the normals of the neighbour pairs inside each cluster."""
    if k == 0 or len(pairs) == 0:
        return np.full(k, np.nan)
    same, label = inside_pairs_of(clusters, pairs) if inside_pairs is None else inside_pairs
    if same.size == 0:
        return np.full(k, np.nan)
    # arccos is decreasing: the lower median of the angles is the arccos of the same rank of the |cos| taken
    # in descending order (the ascending order of -|cos|), so only k arccos are evaluated, the same values
    neg = -pair_cos(normals, pairs, same)
    return np.arccos(np.clip(-percentiles(neg, label, (0.5,), k)[0], 0.0, 1.0))


def _facing(normals: np.ndarray, cos_up: np.ndarray, up: np.ndarray, labels: np.ndarray, k: int) -> np.ndarray:
    """(k,) mean resultant length of the unit downslope directions of the normals sloping more than 10 deg.

    Normals are oriented to the upper hemisphere; their horizontal parts point down the slope. One
    facet (a rock's tilted face) gives 1; a pile seen from all round, whose slopes face every way, 0."""
    sign = np.where(cos_up < 0, -1.0, 1.0)
    horiz = normals * sign[:, None] - (np.abs(cos_up))[:, None] * up[None, :]
    norm = np.linalg.norm(horiz, axis=1)
    sloping = norm > np.sin(np.radians(10.0))
    unit = np.compress(sloping, horiz, axis=0) / np.compress(sloping, norm)[:, None]
    lab = np.compress(sloping, labels)
    cnt = np.maximum(np.bincount(lab, minlength=k), 1)
    res = np.stack([np.bincount(lab, weights=unit[:, d], minlength=k) for d in range(3)], 1) / cnt[:, None]
    return np.where(np.bincount(lab, minlength=k) > 0, np.linalg.norm(res, axis=1), np.nan)


def _cylinder_extents(xyz, normals, labels, vecs, k: int):
    """(k,) extent along the normals' least direction (a cylinder's axis), (k,) the larger and (k,) the smaller
    extent across it, (k,) the share of normals between the two other normal directions (see ``COLUMNS``)."""
    ax, e1, e2 = (np.take(vecs[:, j, :], labels, axis=0) for j in (0, 2, 1))
    along = np.einsum("ij,ij->i", xyz, ax)
    q = percentiles(along, labels, (0.05, 0.95), k)
    length = q[1] - q[0]
    cross = np.stack([np.einsum("ij,ij->i", xyz, e1), np.einsum("ij,ij->i", xyz, e2)], axis=1)
    width, depth = _horizontal_extents(cross, labels, k)  # along the cross-section's major and minor axes
    psi = np.arctan2(np.abs(np.einsum("ij,ij->i", normals, e2)), np.abs(np.einsum("ij,ij->i", normals, e1)))
    middle = (psi >= np.radians(22.5)) & (psi <= np.radians(67.5))
    share = np.bincount(labels, weights=middle.astype(np.float64), minlength=k) / np.maximum(
        np.bincount(labels, minlength=k), 1)
    return length, width, depth, share


def _normal_eigen(normals: np.ndarray, labels: np.ndarray, k: int,
                  weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(k, 3) ascending eigenvalues and (k, 3, 3) eigenvectors (rows) of mean(n n^T) per label (``weights``: 0/1)."""
    w = None if weights is None else np.asarray(weights, dtype=np.float64)
    m = np.empty((k, 3, 3))
    pairs = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))  # symmetric: n_i n_j == n_j n_i exactly
    fast = _kernels.normal_moments(normals, labels, k, w)  # the same sums, one pass (compiled when built)
    if fast is not None:
        sums, count = fast
        for c, (i, j) in enumerate(pairs):
            m[:, i, j] = m[:, j, i] = sums[:, c]
    else:
        for i, j in pairs:
            prod = normals[:, i] * normals[:, j]
            m[:, i, j] = m[:, j, i] = np.bincount(labels, weights=prod if w is None else prod * w, minlength=k)
        count = np.bincount(labels, minlength=k) if w is None else np.bincount(labels, weights=w, minlength=k)
    m /= np.maximum(count, 1)[:, None, None]
    vals, vecs = np.linalg.eigh(m)
    return vals, np.transpose(vecs, (0, 2, 1))  # vecs[:, j] = eigenvector j (as a row)


# The share of a cluster's normals the cylinder is fitted to (the rest may be something else on or by it).
CYLINDER_TRIM = 0.75
CYLINDER_TRIM_ROUNDS = 4


def trimmed_cylinder(normals: np.ndarray, labels: np.ndarray, k: int, vecs: np.ndarray,
                     xyz: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The axis ``CYLINDER_TRIM`` of each cluster's normals are most nearly perpendicular to (a trimmed fit).

    A cylinder's normals are all perpendicular to its axis: the smallest eigenvalue of mean(n n^T) is ~0. A log
    with a branch stub, two logs crossed or grown together, or a log grown into the litter beside it has a
    quarter of its normals or less off that one cylinder, and they alone lift the whole cluster's eigenvalue
    above any cylinder's (0.12-0.19 against 0.01-0.03 for a clean log). The fit starts from the whole cluster's
    least normal direction (``vecs[:, 0]``, rows as ``_normal_eigen`` returns them), keeps the ``CYLINDER_TRIM``
    share of normals with the smallest (n . axis)^2 and refits on them, ``CYLINDER_TRIM_ROUNDS`` times (least
    trimmed squares: the cylinder three quarters of the surface lie on). Measured on the tunable scenes
    (S1-S3 seeds 0-3, the presets, scree, forest, holdout1; clusters >= 150 points): logs and trunks 0.002-0.021,
    rocks median 0.038 but 10 % below 0.008 (a flat top and one flank are both perpendicular to a horizontal
    axis), so the trimmed value alone does not tell a rock; the criterion's length and roundness, measured on
    the kept points, do (``failing``).

    With ``xyz`` (the points, (N, 3)) the fit also starts from each cluster's long axis (the largest
    eigenvector of its points' covariance) and keeps, per cluster, the start whose kept normals are the more
    nearly perpendicular (the smaller mean (n . axis)^2): a log seen end-on shows its sawn end as a large share
    of its normals, all along its axis, and the normals' least direction then lies between the end and the
    side, a start from which the trim settles on a wrong axis (a 3 m river-bar log: 0.063 from the normals'
    start, its side's own axis from the points' long axis). A log's axis is its points' long axis.

    Returns (k,) the mean (n . axis)^2 of the kept normals, (k, 3, 3) the kept normals' eigenvectors (rows,
    ascending: row 0 the axis) and (N,) bool which normals were kept (the points of the cylinder).
    """
    axial, vecs_n, on = _trim_rounds(normals, labels, k, vecs)
    if xyz is None:
        return axial, vecs_n, on
    n = np.maximum(np.bincount(labels, minlength=k), 1).astype(np.float64)
    centred = xyz - np.stack([np.bincount(labels, weights=xyz[:, j], minlength=k) / n for j in range(3)], 1)[labels]
    _, pvecs = _normal_eigen(centred, labels, k)  # the points' covariance (up to a factor): row 2 the long axis
    start = pvecs[:, [2, 1, 0], :]  # row 0 = the long axis, as the rounds expect
    axial_p, vecs_p, on_p = _trim_rounds(normals, labels, k, start)
    better = axial_p < axial  # NaN (an empty cluster) keeps the normals' start
    return (np.where(better, axial_p, axial), np.where(better[:, None, None], vecs_p, vecs_n),
            np.where(np.take(better, labels), on_p, on))


def _axis_sq(normals: np.ndarray, labels: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """(N,) (n . axis)^2 of each normal against its cluster's axis (``axes`` (k, 3)): ((n0 a0 + n1 a1) + n2 a2)^2,
    that order of sums on both paths (compiled when built)."""
    fast = _kernels.axis_sq(normals, labels, axes)
    if fast is not None:
        return fast
    prod = normals * np.take(axes, labels, axis=0)
    return ((prod[:, 0] + prod[:, 1]) + prod[:, 2]) ** 2


def _trim_rounds(normals, labels, k, vecs):
    """``CYLINDER_TRIM_ROUNDS`` rounds of the trimmed fit from the axes ``vecs[:, 0]`` (see ``trimmed_cylinder``)."""
    on = np.ones(len(labels), dtype=bool)
    axial = np.full(k, np.nan)
    for _ in range(CYLINDER_TRIM_ROUNDS):
        d = _axis_sq(normals, labels, vecs[:, 0, :])
        cut = percentiles(d, labels, (CYLINDER_TRIM,), k)[0]
        on = d <= np.take(cut, labels)
        vals, vecs = _normal_eigen(normals, labels, k, weights=on.astype(np.float64))
        axial = vals[:, 0]
    return axial, vecs, on


# The circle most of a side lies on: refitted this many times on the points within CIRCLE_TRIM_SIGMAS robust sigmas
# (1.4826 x the median distance) of the previous fit; a range-noise scatter loses ~1 % of its points to the trim.
CIRCLE_TRIM_SIGMAS = 2.5
CIRCLE_TRIM_ROUNDS = 10


def trimmed_circle_fit(xyz: np.ndarray, labels: np.ndarray, vecs: np.ndarray,
                       k: int) -> tuple[np.ndarray, np.ndarray]:
    """(k,) radius and (k,) relative RMS of the circle most of each cluster's points lie on: ``circle_fit``, then
    ``CIRCLE_TRIM_ROUNDS`` refits on the points within ``CIRCLE_TRIM_SIGMAS`` robust sigmas of the previous circle
    (the RMS over the points of the last fit). The algebraic fit is pulled by points off the circle (15 % of a
    girth on root lobes move its centre and radius by a tenth of the radius), so one trim is not enough: the
    rounds walk it back onto the girth. Range noise alone is kept (~99 % of a normal scatter within 2.5 sigma),
    and so is a radius that changes steadily with height or round the axis."""
    across = _across(xyz, labels, vecs)  # the same projections every round: made once
    radius, rms, d = _circle(xyz, labels, vecs, k, None, across)
    kept = np.ones(len(labels), dtype=bool)
    live = np.arange(len(labels))  # the points of the clusters whose fit may still change
    for _ in range(CIRCLE_TRIM_ROUNDS):
        lab = labels[live]
        off = np.abs(d[live])
        med = percentiles(np.where(np.isfinite(off), off, np.inf), lab, (0.5,), k)[0]
        keep = off <= CIRCLE_TRIM_SIGMAS * 1.4826 * np.take(med, lab)
        # a cluster whose points are those of its last fit has that fit in every further round: it is done
        moved = np.bincount(lab[keep != kept[live]], minlength=k) > 0
        if not moved.any():
            break
        kept[live] = keep
        live = live[moved[lab]]  # (each cluster's points keep their order: its sums are the same bits)
        lab = labels[live]
        r_m, rms_m, d[live] = _circle(xyz[live], lab, vecs, k, kept[live].astype(np.float64),
                                      (across[0][live], across[1][live]))
        radius[moved], rms[moved] = r_m[moved], rms_m[moved]
    return radius, rms


def circle_fit(xyz: np.ndarray, labels: np.ndarray, vecs: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(k,) radius and (k,) relative RMS of one circle fitted to each cluster's points across its axis.

    The points are projected on the plane across the axis ``vecs[:, 0]`` (rows as ``_normal_eigen`` returns
    them) and centred on their cluster's mean there; an algebraic circle (x^2 + y^2 + D x + E y + F = 0, least
    squares, one 3 x 3 solve per cluster) gives the centre and radius, then the RMS of the points' distances
    from the centre minus the radius, over the radius. On a round cylinder of one radius (a log or a stump
    seen from one side, bark and noise included) that is a few per cent; on a body whose radius about the axis
    changes along it (a rounded boulder) or whose section is no circle (a block's corner, a slab's edge) it is
    larger. A flat face fits a huge circle with a small relative RMS; the decision does not compare the radius
    with the cluster's width: the roundness of its normals is what rules a face out. Fewer than 3 points: NaN.
    """
    radius, rms, _ = _circle(xyz, labels, vecs, k, None)
    return radius, rms


def _across(xyz, labels, vecs) -> tuple[np.ndarray, np.ndarray]:
    """(N,), (N,) each point's coordinates on its cluster's two directions across the axis (``vecs[:, 2]``,
    ``vecs[:, 1]``)."""
    e1, e2 = (np.take(vecs[:, j, :], labels, axis=0) for j in (2, 1))
    return np.einsum("ij,ij->i", xyz, e1), np.einsum("ij,ij->i", xyz, e2)


def _circle(xyz, labels, vecs, k: int, weights, across=None):
    """``circle_fit`` on the points of weight 1 (``weights`` (N,) 0/1, None = all): (k,) radius, (k,) relative
    RMS of the weighted points, (N,) every point's distance from its circle minus the radius (m). ``across``:
    ``_across(xyz, labels, vecs)`` when the caller has it."""
    wt = np.ones(len(labels)) if weights is None else weights
    x, y = _across(xyz, labels, vecs) if across is None else across
    (n, sxx, sxy, syy, sx, sy, bx, by, br), x, y = _circle_sums(x, y, labels, wt, k)
    a = np.stack([np.stack([sxx, sxy, sx], 1), np.stack([sxy, syy, sy], 1), np.stack([sx, sy, n], 1)], 1)
    b = -np.stack([bx, by, br], 1)
    ok = n >= 3
    sol = np.full((k, 3), np.nan)
    if ok.any():
        a_ok = a[ok] + np.eye(3)[None] * 1e-12 * np.maximum(sxx[ok] + syy[ok], 1e-12)[:, None, None]
        sol[ok] = np.linalg.solve(a_ok, b[ok][..., None])[..., 0]
    cx, cy = -0.5 * sol[:, 0], -0.5 * sol[:, 1]
    radius = np.sqrt(np.maximum(cx**2 + cy**2 - sol[:, 2], 0.0))
    d, ss = _circle_dist(x, y, labels, wt, k, cx, cy, radius)
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt(ss / np.maximum(n, 1.0)) / radius
    return np.where(ok, radius, np.nan), np.where(ok, rms, np.nan), d


def _circle_sums(x, y, labels, wt, k: int):
    """(9, k) the weighted n, sxx, sxy, syy, sx, sy, s(x r2), s(y r2), s(r2) of the coordinates centred on each
    cluster's weighted mean, and those (N,), (N,) centred coordinates: by the compiled kernel when built (the
    same sums in the same order)."""
    fast = _kernels.circle_sums(x, y, labels, wt, k)
    if fast is not None:
        return fast
    s = lambda v: np.bincount(labels, weights=v * wt, minlength=k)  # noqa: E731
    n = np.bincount(labels, weights=wt, minlength=k)
    w = np.maximum(n, 1.0)
    x = x - np.take(np.bincount(labels, weights=x * wt, minlength=k) / w, labels)
    y = y - np.take(np.bincount(labels, weights=y * wt, minlength=k) / w, labels)
    r2 = x * x + y * y
    return np.stack([n, s(x * x), s(x * y), s(y * y), s(x), s(y), s(x * r2), s(y * r2), s(r2)]), x, y


def _circle_dist(x, y, labels, wt, k: int, cx, cy, radius):
    """(N,) each point's distance from its cluster's circle minus the radius, and (k,) the weighted sums of its
    squares: by the compiled kernel when built (the same bits)."""
    fast = _kernels.circle_dist(x, y, labels, wt, k, cx, cy, radius)
    if fast is not None:
        return fast
    d = np.hypot(x - np.take(cx, labels), y - np.take(cy, labels)) - np.take(radius, labels)
    return d, np.bincount(labels, weights=(d * d) * wt, minlength=k)


def _horizontal_extents(plane: np.ndarray, labels: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(k,), (k,) metres: p95 - p05 of the horizontal coordinates along each cluster's major and minor axes."""
    n = np.maximum(np.bincount(labels, minlength=k), 1)
    mu = np.stack([np.bincount(labels, weights=plane[:, d], minlength=k) for d in range(2)], 1) / n[:, None]
    d = plane - np.take(mu, labels, axis=0)
    sxx = np.bincount(labels, weights=d[:, 0] ** 2, minlength=k) / n
    syy = np.bincount(labels, weights=d[:, 1] ** 2, minlength=k) / n
    sxy = np.bincount(labels, weights=d[:, 0] * d[:, 1], minlength=k) / n
    angle = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)  # major axis direction
    ca, sa = np.take(np.cos(angle), labels), np.take(np.sin(angle), labels)
    major = d[:, 0] * ca + d[:, 1] * sa
    minor = -d[:, 0] * sa + d[:, 1] * ca
    qa = percentiles(major, labels, (0.05, 0.95), k)
    qb = percentiles(minor, labels, (0.05, 0.95), k)
    return qa[1] - qa[0], qb[1] - qb[0]


# Labels with at least this many values get their quantiles by selection (np.partition of their own values, O(n))
# instead of the sort of every value (O(n log n)): one call per such label, so at most n / this many calls.
_SELECT_MIN = 4096


def percentiles(values: np.ndarray, labels: np.ndarray, qs, k: int) -> np.ndarray:
    """(len(qs), k): the ``q`` quantiles (0..1, lower) of ``values`` within each label 0..k-1 (nan where empty).

    The element of rank floor(q (n - 1)) of each label's values in ascending order (NaN last): the large labels'
    by selection, the others' by one sort of their values (the same elements either way); by the compiled
    kernels when built (``rocksight._kernels.grouped_quantiles``: the same elements, several times faster).
    """
    fast = _kernels.grouped_quantiles(values, labels, qs, k)
    if fast is not None:
        return fast
    values = np.asarray(values)
    labels = np.asarray(labels)
    counts = np.bincount(labels, minlength=k)
    out = np.full((len(qs), k), np.nan)
    has = counts > 0
    rank = [np.floor(q * (counts - 1)).astype(np.int64) for q in qs]
    big = np.flatnonzero(counts >= _SELECT_MIN)
    key = labels.astype(np.int16 if k < 2**15 else np.int32)
    if big.size:
        # group the values by label (a stable radix sort), select within each large label's run
        by_label = np.argsort(key, kind="stable")
        grouped = np.take(values, by_label)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        for g in big:
            kth = sorted({int(r[g]) for r in rank})
            part = np.partition(grouped[starts[g]:starts[g] + counts[g]], kth)
            for j in range(len(qs)):
                out[j, g] = part[rank[j][g]]
        small = np.take(counts < _SELECT_MIN, labels)
        if not small.any():
            return out
        values, key = np.compress(small, values), np.compress(small, key)
        counts = np.where(counts < _SELECT_MIN, counts, 0)
        has = counts > 0
    by_value = np.argsort(values)
    # stable by label: a radix sort for 16-bit keys, several times faster than lexsort
    order = by_value[np.argsort(np.take(key, by_value), kind="stable")]
    vs = np.take(values, order)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    for j in range(len(qs)):
        out[j, has] = vs[starts[has] + rank[j][has]]
    return out
