"""Height above the support surface: the protrusion prior (beyond the paper, documented in DESIGN §6.2 notes).

Why: in a field scene the rocks' local density, roughness and even colour can
all match the soil's (range noise of 1-3 cm swamps weathering roughness;
soils, hard crusts and bark are often rock-coloured), so growth through
neighbour-to-neighbour criteria percolates from a rock into the ground along
gradual transitions (dirt-stained rock feet, blurred PCA normals at the
contact). What does not change with lithology, light or colour is that a rock
stands out of the ground surface. We estimate that surface robustly and use
the height above it (``h``) to cut the growth graph at the ground line.

The surface is fitted to the per-cell low (10th percentile) heights on a
regular grid -- a local plane three smoothing windows wide, so that sloping
ground is followed to the data's edges and across gaps, plus the normalised
Gaussian convolution of the departures from it (``_smooth``) -- repeatedly
leaving out the cells that stick out of the current fit by more than 3 noise sigmas: rocks,
shrubs and trunks are peeled off from their rims inwards until nothing
changes (an iterative robust lower-surface fit, in the family of
progressive-morphology and cloth filters). Cells far below the fit (stray
returns under the ground) are left out as well. On a rough bed (cobbles, pebbles) the
surface is then made to pass under the smooth tops standing out of it (``_pass_under_smooth_tops``): a wide low
boulder whose rim is buried in the cobbles rises too gently for the peel to strip it, but its top is smooth at the
cobble scale where the bed is not.
"Up" is given by the caller whenever the frame is known (DESIGN §6.2 item 7:
a mapped cloud's +z, the arm base's +z through the hand-eye, the world's +z
through a camera pose); only otherwise is it guessed from the data
(:func:`up_direction`: +z unless the cloud's dominant normal direction says
otherwise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rocksight import _kernels
# scipy.ndimage's filters through their compiled kernels, without scipy._lib's imports (same results; any other
# scipy.ndimage name is scipy's own): see geometry.image_filters
from rocksight.geometry import image_filters as _filters
from rocksight.geometry.order_stats import median, percentile


@dataclass(frozen=True, eq=False)
class GroundModel:
    """Support surface estimate.

    Attributes
    ----------
    up : (3,) float64, unit
    height : (N,) float64, metres: each point's height above the surface along ``up``
    noise : float, metres: robust spread of ground points about the surface (1 sigma)
    cell : float, metres: grid cell size
    rest_height : (N,) float64, metres, optional: height above the surface things rest on, raised
        islands (object tops the support surface passes under, see ``_drop_raised_islands``) included: what
        rests on a ledge or a slab rests (``height`` itself when there is none)
    smooth_top : (N,) bool, optional: points on a smooth object top the surface passes under (a wide low boulder on a
        rough bed, see ``_pass_under_smooth_tops``); None when there is none
    """

    up: np.ndarray
    height: np.ndarray
    noise: float
    cell: float
    rest_height: np.ndarray | None = None
    smooth_top: np.ndarray | None = None


def up_direction(normals: np.ndarray, weights: np.ndarray | None = None, *,
                 centroid: np.ndarray | None = None, points: np.ndarray | None = None) -> np.ndarray:
    """(3,) unit: +z, unless the dominant normal axis of the cloud is more than 45 deg away from it.

    The dominant axis is the top eigenvector of mean(n n^T) (the ground's
    normal in a scene that is mostly ground). When it is far from z the cloud
    is not gravity-aligned -- typically a camera-frame cloud, whose sensor
    sits at the origin above the ground -- so the sign is chosen to point from
    the cloud's ``centroid`` towards the origin (or towards +z if no centroid
    is given). With ``points`` (N, 3), a cloud that looks like a camera
    (optical: z forward, y down) frame -- every point in front of the
    origin -- takes "up" from the normals near the image vertical (see the
    code), oriented towards -y. A cloud that is no camera frame and whose points
    lie as a thin sheet on z (``_lies_flat_on_z``: a terrain patch, its steep
    block faces outnumbering its level ones) keeps +z. Where +z would be
    taken, a cloud seen from below (``_seen_from_below``: the origin under the
    level surfaces round it and the bodies on them hanging down, a LiDAR
    mounted inverted) takes -z.
    """
    if len(normals) == 0:
        return np.array([0.0, 0.0, 1.0])
    w = np.ones(len(normals)) if weights is None else weights
    in_front = False
    if points is not None and len(points) == len(normals):
        # A camera (optical) frame: every point in front of the origin (z > 0, inside a 60 deg cone), and
        # a good share of normals near the image's vertical (y down). There the dominant normal axis can be
        # the view axis (a rock filling a close-range frame faces the camera), so "up" is taken from the
        # normals near -y alone: the ground's (and rock tops') normal, tilted by the camera's pitch.
        p = np.asarray(points, dtype=np.float64)
        # (z >= 0 is needed for z >= cos 60 |p|: a world-frame scene, its ground below the origin, is decided
        # without the norms)
        if np.mean(p[:, 2] >= 0.0) >= 0.99:
            dist = np.linalg.norm(p, axis=1)
            in_front = np.mean(p[:, 2] >= np.cos(np.radians(60.0)) * dist) >= 0.99
        vertical = np.abs(normals[:, 1]) >= np.cos(np.radians(60.0))
        if in_front and np.mean(vertical) >= 0.2:
            wv = w * vertical
            mv = _scatter(wv, normals) / max(wv.sum(), 1e-12)
            axis = np.linalg.eigh(mv)[1][:, -1]
            return axis if axis[1] <= 0 else -axis
    m = _scatter(None if weights is None else w, normals) / max(w.sum(), 1e-12)
    _, vectors = np.linalg.eigh(m)
    axis = vectors[:, -1]
    # +z also when a horizontal surface shows, though something else dominates (a rock face filling most of a
    # scene): normals within 30 deg of z at least 1.5 x as common as in an isotropic scatter (1 - cos 30 = 0.134)
    z_share = float(np.sum(w * (np.abs(normals[:, 2]) >= np.cos(np.radians(30.0)))) / max(w.sum(), 1e-12))
    if abs(axis[2]) >= np.cos(np.radians(45.0)) or z_share >= 1.5 * (1.0 - np.cos(np.radians(30.0))):
        if points is not None and len(points) == len(normals) and _seen_from_below(points, normals, axis):
            return np.array([0.0, 0.0, -1.0])  # a sensor frame upside down (a LiDAR mounted inverted)
        return np.array([0.0, 0.0, 1.0])
    if points is not None and len(points) == len(normals) and not in_front and _lies_flat_on_z(points):
        return np.array([0.0, 0.0, 1.0])
    towards = -np.asarray(centroid, dtype=np.float64) if centroid is not None else np.array([0.0, 0.0, 1.0])
    return axis if axis @ towards >= 0 else -axis


def _scatter(w: np.ndarray | None, normals: np.ndarray) -> np.ndarray:
    """(3, 3) sum of w n n^T over the rows (w None: all 1), entry by entry (numpy's pairwise sums of the column
    products; einsum over all three at once was ~5x slower)."""
    m = np.empty((3, 3))
    for a in range(3):
        na = normals[:, a] if w is None else w * normals[:, a]
        for b in range(a, 3):
            m[a, b] = m[b, a] = np.sum(na * normals[:, b])
    return m


def _seen_from_below(points: np.ndarray, normals: np.ndarray, axis: np.ndarray, *, min_above: float = 0.9,
                     clearance: float = 2.0, margin: float = 0.05, min_hanging_ratio: float = 1.0,
                     cells: int = 16, sample: int = 20_000) -> bool:
    """True when a z-up-looking cloud is a sensor frame upside down: the origin, where the sensor sits, lies
    below the level surfaces it sees, and what stands on them hangs down.

    A sensor sits on the same side of the ground as what stands on it: above it. Heights are taken along
    ``axis`` (the dominant normal axis, turned towards +z; +z itself where the axis is more than 45 deg from
    z). The origin must lie inside the cloud's footprint (within its 5th-95th percentiles across that
    direction, less ``margin`` of that extent: a sensor's own scan surrounds it). At least ``min_above`` of
    the points on level surfaces (normals within 30 deg of that direction) round it -- the second-nearest
    fifth of them across: the nearest can be the robot's own body -- must lie above it, at a median height of
    at least ``clearance`` x their interquartile spread (a mount height: the origin is not on the ground
    itself, as a world frame's often is). And bodies stand up out of the ground (rocks, trunks, shrubs; pits
    and overhangs are rarer): in columns of the cloud the points reach further above the column's mean than
    below it, so an inverted frame shows the downward reach, summed over ``cells`` x ``cells`` columns, at
    least ``min_hanging_ratio`` x the upward one. Both cues are needed to override the z-up convention: a
    world frame whose origin lies under its terrain (a slope's mid-height above the origin: 8 of our 215
    cached field scenes pass the first cue) has its bodies standing up. Then the sensor is under the ground
    in this frame -- a LiDAR mounted inverted -- and up is -z.

    Fooled by an inverted scan of bare or sloping ground with few bodies on it, or from a low mount (kept
    z-up, as before: the real Ouster forest-path scan turned over keeps +z, its level surfaces round the
    sensor 2-10 cm from it), and by a z-up scan from under an overhang whose ceiling outnumbers the ground
    round it (taken as inverted). All on an even subsample of at most about ``sample`` points.
    """
    step = max(1, len(points) // sample)  # an even subsample: these are statistics of the whole scene
    p = np.asarray(points[::step], dtype=np.float64)
    n = np.asarray(normals[::step], dtype=np.float64)
    fin = np.all(np.isfinite(p), axis=1)
    p, n = p[fin], n[fin]
    ref = axis if abs(axis[2]) >= np.cos(np.radians(45.0)) else np.array([0.0, 0.0, 1.0])
    ref = ref if ref[2] >= 0 else -ref
    level = np.abs(n @ ref) >= np.cos(np.radians(30.0))
    if level.sum() < 50:
        return False
    a, b = horizontal_axes(ref)
    u, v, w = p @ a, p @ b, p @ ref  # across (two axes) and along the reference direction
    for c in (u, v):  # the origin inside the footprint
        lo, hi = percentile(c, 5.0), percentile(c, 95.0)
        pad = margin * (hi - lo)
        if not (lo + pad < 0.0 < hi - pad):
            return False
    # the level surfaces round the sensor: the second-nearest fifth across (the nearest can be the robot's own
    # body, under a sensor mounted on it; farther, a slope or a valley moves them)
    across = np.hypot(u[level], v[level])
    lo_r, hi_r = percentile(across, 20.0), percentile(across, 40.0)
    h = w[level][(across >= lo_r) & (across <= hi_r)]
    q25, q50, q75 = (percentile(h, q) for q in (25.0, 50.0, 75.0))
    # most of the level surfaces above the origin, and clear of it: a mount height several times their own
    # spread (a scene whose frame has its origin on the ground has litter and rock tops just above it)
    if not (np.mean(h > 0.0) >= min_above and q50 > clearance * (q75 - q25)):
        return False
    # and what stands on the ground hangs down from it: in columns across (a cells x cells grid over the
    # footprint) the points reach further below the column's mean than above it
    width = max(float(max(np.ptp(u), np.ptp(v))) / cells, 1e-12)
    col = (np.minimum(((u - u.min()) / width).astype(np.int64), cells - 1) * cells
           + np.minimum(((v - v.min()) / width).astype(np.int64), cells - 1))
    count = np.bincount(col, minlength=cells * cells)
    mean = np.bincount(col, w, minlength=cells * cells) / np.maximum(count, 1)
    top = np.full(cells * cells, -np.inf)
    bottom = np.full(cells * cells, np.inf)
    np.maximum.at(top, col, w)
    np.minimum.at(bottom, col, w)
    used = count >= 10
    return bool(np.sum((mean - bottom)[used]) >= min_hanging_ratio * np.sum((top - mean)[used]))


def _lies_flat_on_z(points: np.ndarray, max_ratio: float = 0.5) -> bool:
    """True when the points spread as a terrain patch lying on z: their least-spread axis within 45 deg of z
    and their spread along it at most ``max_ratio`` x that along the middle axis.

    The steep faces of blocks lying on a slope can outnumber every other normal (a talus slope seen side-on:
    the dominant normal axis horizontal, few normals near z), yet the scene itself lies on the slope: its
    points are a thin sheet whose thin axis is the slope's normal. A cloud whose frame is unknown and that
    is not a camera frame is z-up by convention (REP-103 sensor and map frames, LAS); that the scene also lies
    flat on z confirms it, where a dominant wall normal would make the scene a wall of that thin extent.
    Fooled by a rock face filling a gravity-aligned scene seen with little ground in front (the face is the
    thin sheet, its normal the dominant axis: up follows the face, as before) and by a cloud in an unknown
    frame that is neither z-up nor a camera's, lying on z by chance.
    """
    p = np.asarray(points, dtype=np.float64)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) < 10:
        return False
    values, vectors = np.linalg.eigh(np.cov((p - p.mean(axis=0)).T))
    values = np.maximum(values, 0.0)
    return bool(abs(vectors[2, 0]) >= np.cos(np.radians(45.0)) and np.sqrt(values[0]) <= max_ratio * np.sqrt(values[1]))


def horizontal_axes(up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two (3,) unit vectors e1, e2 such that (e1, e2, up) is a right-handed orthonormal frame."""
    e1 = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(up, e1)


# The support surface's slope is followed at TREND_SCALE smoothing windows (see _smooth): a local plane that wide
TREND_SCALE = 3.0
# and its slope at most this: loose ground stands at most at its angle of repose (30-40 deg); where the ground cells
# rise more steeply (ledges stepping up a cliff), the rise is not carried on beyond them (see _local_plane)
MAX_GROUND_SLOPE_DEG = 40.0


def _smooth(values: np.ndarray, valid: np.ndarray, sigma_cells: float, fill: bool = True,
            max_rise: float = np.inf) -> np.ndarray:
    """The ground surface through the ``valid`` cells' ``values``: a local plane ``TREND_SCALE`` windows wide
    (:func:`_local_plane`) plus the normalised Gaussian convolution (sigma ``sigma_cells``) of what departs from it.

    The physical property: ground slopes -- a hillside, a talus apron, a close-range view of a sloping bed --
    and a plain normalised convolution (a weighted mean) gives the surface's value only where the valid cells lie
    symmetrically round a cell. At the edge of the data, beside a gap (a rock peeled out of the ground, its scan
    shadow) it is the mean of the cells to one side: on ground sloping by s, biased by about s x the offset of
    their centroid (0.8 sigma at an edge). The peel then strips sloping ground from its upslope edge down (a
    close-range view on a 7.6 deg slope kept 4 % of its soil as ground) and the soil left above the surface grows
    into the rock. The local plane follows the slope exactly, the mean only the relief about it; being three
    windows wide it does not follow a rock's flank the way a plane at the window's own scale would (that lost
    a dome: domes_0 IoU 0.80 -> 0.49).
    Cells beyond the mean's reach take the local plane's value; cells beyond the plane's as well (no valid cell
    within about 7 windows) get the nearest value when ``fill``, NaN otherwise.
    """
    trend = _local_plane(values, valid, TREND_SCALE * sigma_cells, max_rise)
    w = _filters.gaussian_filter(valid.astype(np.float64), sigma_cells, mode="nearest")
    v = _filters.gaussian_filter(np.where(valid, values - trend, 0.0), sigma_cells, mode="nearest")
    # beyond the mean's reach (under an object wider than a few windows) the local plane alone
    out = np.divide(v, w, out=np.zeros(values.shape), where=w > 1e-6) + trend
    if fill and np.isnan(out).any():  # far from any valid cell: nearest valid value
        idx = _filters.distance_transform_edt(np.isnan(out), return_distances=False, return_indices=True)
        out = out[tuple(idx)]
    return out


def _local_plane(values: np.ndarray, valid: np.ndarray, scale_cells: float, max_rise: float = np.inf) -> np.ndarray:
    """(nv, nu): at every cell the value of the plane fitted by least squares to the ``valid`` cells' values round
    it, weighted by a tent (two box windows) of standard deviation ``scale_cells``; NaN where no valid cell is in
    reach, the weighted mean where the cells in reach do not span a plane (their spread under a cell across).

    The sums are taken over blocks of about a third of the scale (a cell's weight is its block's): the moments of
    c, c u, c v, c u^2, c v^2, c u v and of f, f u, f v (c the valid mask, f the values on it, u and v the cell's
    column and row) summed per block, then box sums over the blocks, so a plane is still fitted exactly. Each
    cell takes the planes of the four blocks round it, evaluated at the cell and blended bilinearly.
    A plane's slope is held to ``max_rise`` (metres per cell) about its cells' weighted centroid: ground cells
    rising more steeply than loose ground can stand (soil ledges stepping up a cliff face, 1-3 m apart in height)
    would carry the plane up through the face beside them, and the face's foot would become "ground" (the
    outcrop preset: IoU 0.85 held at 90 deg, 0.87 at 40 deg). The mean of the departures (``_smooth``) still
    follows such cells where they are.
    """
    nv, nu = values.shape
    b = max(int(round(scale_cells / 3.0)), 1)  # block side, cells
    nbv, nbu = -(-nv // b), -(-nu // b)
    u = np.arange(nu) - 0.5 * (nu - 1)
    v = (np.arange(nv) - 0.5 * (nv - 1))[:, None]
    c = valid.astype(np.float64)
    f = np.where(valid, values, 0.0)
    cu, cv, fu, fv = c * u, c * v, f * u, f * v
    stack = np.zeros((9, nbv * b, nbu * b))
    for k, m in enumerate((c, cu, cv, cu * u, cv * v, cu * v, f, fu, fv)):
        stack[k, :nv, :nu] = m
    if b > 1:  # the sums per block: b rows, then b columns added in turn
        rows = stack.reshape(9, nbv, b, nbu * b)
        stack = rows[:, :, 0]
        for k in range(1, b):
            stack = stack + rows[:, :, k]
        cols = stack.reshape(9, nbv, nbu, b)
        stack = cols[..., 0]
        for k in range(1, b):
            stack = stack + cols[..., k]
    half = max(int(round(scale_cells / b * np.sqrt(1.5))), 1)  # two boxes of 2 half + 1: variance 2 half^2 / 3
    for axis in (1, 2):  # two box windows along each axis (means: the normalisation cancels below)
        for _ in range(2):
            stack = _filters.uniform_filter1d(stack, 2 * half + 1, axis=axis, mode="constant")
    s0, su, sv, suu, svv, suv, f0, fu, fv = stack
    near = s0 > 0.5 / (2 * half + 1) ** 4  # a valid cell in reach (the window means of c)
    s0 = np.where(near, s0, 1.0)
    mu, mv, mf = su / s0, sv / s0, f0 / s0
    cuu, cvv, cuv = suu / s0 - mu * mu, svv / s0 - mv * mv, suv / s0 - mu * mv
    cfu, cfv = fu / s0 - mf * mu, fv / s0 - mf * mv
    det = cuu * cvv - cuv * cuv
    trace = cuu + cvv
    planar = near & (0.5 * (trace - np.sqrt(np.maximum(trace * trace - 4.0 * det, 0.0))) >= 1.0)
    det = np.where(planar, det, 1.0)
    bu = np.where(planar, (cfu * cvv - cfv * cuv) / det, 0.0)
    bv = np.where(planar, (cfv * cuu - cfu * cuv) / det, 0.0)
    steep = np.hypot(bu, bv) / max_rise  # no support surface slopes more than MAX_GROUND_SLOPE_DEG
    over = steep > 1.0
    bu[over] /= steep[over]
    bv[over] /= steep[over]
    a0 = np.where(near, mf - bu * mu - bv * mv, 0.0)  # each block's plane: a0 + bu u + bv v
    if b > 1:  # blended bilinearly between the four blocks round each cell (block centres at (k + 0.5) b - 0.5),
        # over those in reach
        (j0, j1, av), (i0, i1, au) = _block_blend(nv, b), _block_blend(nu, b)
        coef = np.stack([near.astype(np.float64), a0, bu, bv])
        coef[1:] *= coef[0]
        coef = coef[:, j0] * (1.0 - av)[:, None] + coef[:, j1] * av[:, None]
        reach, a0, bu, bv = coef[:, :, i0] * (1.0 - au) + coef[:, :, i1] * au
        near = reach > 1e-9
        reach = np.where(near, reach, 1.0)
        a0, bu, bv = a0 / reach, bu / reach, bv / reach
    return np.where(near, a0 + bu * u + bv * v, np.nan)


def _block_blend(n: int, b: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each of ``n`` cells in blocks of ``b``: the two blocks whose centres bracket it and the second one's
    linear weight (clamped at the ends)."""
    nb = -(-n // b)
    x = np.clip((np.arange(n) + 0.5) / b - 0.5, 0.0, nb - 1.0)
    k0 = np.minimum(np.floor(x).astype(np.int64), max(nb - 2, 0))
    return k0, np.minimum(k0 + 1, nb - 1), x - k0


def _cell_major_order(cell: np.ndarray, z: np.ndarray, n_cells: int) -> np.ndarray:
    """(N,) int: an order that sorts by ``cell``, and by ``z`` within a cell (``np.lexsort((z, cell))``'s sorted values).

    A sort of ``z`` and then a stable sort of the cells in that order, the
    cell ids cast to the narrowest integer type that holds them (numpy's
    stable sort of 8- and 16-bit integers is a radix sort): several times
    faster than ``lexsort``. Points of equal ``z`` in a cell may come in
    another order than ``lexsort``'s, which no sorted value depends on.
    """
    by_z = np.argsort(z)
    keys = cell[by_z]
    for dtype in (np.int16, np.int32):
        if n_cells <= np.iinfo(dtype).max:
            keys = keys.astype(dtype)
            break
    return by_z[np.argsort(keys, kind="stable")]


def _relief_tolerance(grid_low: np.ndarray, surface: np.ndarray, valid: np.ndarray, noise_tol: float,
                      relief_sigmas: float, cap: float) -> float:
    """How far a cell's low may stick out of the fit and still be ground (metres), from the ground's own relief.

    The physical property: ground is rough at scales finer than the
    surface's smoothing window -- clods, pebbles, a soil collar heaped round a
    rock, tussocks -- and a rock stands out of the ground by more than that
    roughness. The in-cell noise (``noise_tol``, 3 sigmas of the spread inside
    a cell) is the right tolerance only when the cells are wide enough to hold
    the relief (a field scan at 10-14 cm cells); with cells of a centimetre (a
    close-range view) 1 cm pebbles and a collar stick out of a noise-only band
    by several noise sigmas, the fit is peeled down under them and the
    ground's relief becomes "protruding" soil that grows into the rock. The
    relief is measured on the side no object contaminates: the ground cells
    *below* the fit (half-normal: sigma = median depth / 0.6745); the tolerance
    is ``relief_sigmas`` x that, at least ``noise_tol`` and at most ``cap``.
    What fools it: terrain rough at the cell scale with no object on it looks
    the same as a ground of pebbles, so a low object below the cap (one
    neighbourhood radius) is taken into the ground; the cap bounds that.
    """
    if relief_sigmas <= 0:
        return noise_tol
    dev = (surface - grid_low)[valid & np.isfinite(surface)]
    dev = dev[dev > 0]
    if dev.size < 10:
        return noise_tol
    return max(noise_tol, min(relief_sigmas * median(dev) / 0.6745, cap))


def _label_medians(lab: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """(n + 1,) the median of ``values`` over each label 1..n in ``lab`` (NaN where a label has none): one sort by
    (label, value), then each run's middle element (the mean of the middle two for an even run)."""
    order = np.lexsort((values, lab))
    lab, values = lab[order], values[order]
    starts = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]]) if lab.size else np.zeros(0, dtype=np.int64)
    counts = np.diff(np.r_[starts, len(lab)])
    out = np.full(n + 1, np.nan)
    out[lab[starts]] = 0.5 * (values[starts + (counts - 1) // 2] + values[starts + counts // 2])
    return out


def _drop_raised_islands(grid_low: np.ndarray, valid: np.ndarray, sigma: float, rise: float, *,
                         max_rise: float) -> np.ndarray:
    """``valid`` without the raised islands: the flat tops of objects wider than the smoothing window.

    The physical property: the support surface is the lowest surface under
    everything, and it is continuous. Peeling (``_peel``) strips an object
    from its rim inwards only while the fit at the rim is held down by the
    ground next to it; a flat top many windows wide (a slab, a tabular block,
    a big boulder's crown) holds its own fit up, the peel stalls at its
    rim, and the top is left as ground: the rock's whole top is then "in the
    band". Such a top is an island of ground cells (8-connected) separated
    from the main ground (the largest component) by the peeled ring of its
    flanks, and standing above the main ground's surface, continued under
    it, by more than ``rise``. Islands not touching the grid border and
    higher than that (median over their cells) are left out of the ground.
    A pocket of ground between rocks is an island at the ground's level and
    stays. What fools it: a soil mesa or mound top wider than the window cut
    off by steep flanks (then taken for an object top like a rock's); a
    raised top connected to the main ground through a gentle side (it stays
    ground: no change); a terrace ending on all sides inside the scene.
    """
    labels, n = _filters.label(valid, structure=np.ones((3, 3), dtype=int))
    if n < 2:
        return valid
    size = np.bincount(labels.ravel(), minlength=n + 1)
    size[0] = 0
    main = int(np.argmax(size))
    ground = labels == main
    below = _smooth(grid_low, ground, 3.0 * sigma, max_rise=max_rise)  # the main ground continued under the islands
    island = valid & ~ground
    border = np.zeros(n + 1, dtype=bool)
    for edge in (labels[0], labels[-1], labels[:, 0], labels[:, -1]):
        border[edge] = True
    raised = _label_medians(labels[island], (grid_low - below)[island], n) > rise  # (NaN: no cell, not raised)
    raised &= ~border
    raised[0] = False
    return valid & ~raised[labels]


# Smooth tops on a rough bed (see _pass_under_smooth_tops): a cell is "smooth" when its points lie closer to their
# own plane than SMOOTH_TOP_RATIO x the bed's median (the ground cells'); a patch of at least SMOOTH_TOP_MIN_WIDTH^2
# (metres^2) of such cells standing more than the peel tolerance above the bed continued under it is an object's top
SMOOTH_TOP_RATIO = 0.5
SMOOTH_TOP_MIN_WIDTH = 0.5  # m
SMOOTH_TOP_MIN_POINTS = 8  # points in a cell for its plane residual to count


def _cell_plane_residual(u: np.ndarray, v: np.ndarray, z: np.ndarray, flat: np.ndarray, n_cells: int,
                         min_points: int) -> np.ndarray:
    """(n_cells,) float64, metres: RMS distance of each cell's points from their own best-fit plane (the smallest
    eigenvalue of the cell's 3 x 3 covariance, square-rooted); NaN where a cell has fewer than ``min_points``.

    Sums by ``np.bincount`` (one pass per moment), the coordinates taken about each cell's first point so the
    moments do not lose precision to the scene's offset.
    """
    count = np.bincount(flat, minlength=n_cells).astype(np.float64)
    first = np.full(n_cells, -1, dtype=np.int64)
    first[flat[::-1]] = np.arange(len(flat) - 1, -1, -1)  # the first point of each cell (the last write wins)
    ref = np.maximum(first, 0)
    c = np.column_stack([u - u[ref[flat]], v - v[ref[flat]], z - z[ref[flat]]])
    safe = np.maximum(count, 1.0)
    mean = np.column_stack([np.bincount(flat, c[:, i], minlength=n_cells) for i in range(3)]) / safe[:, None]
    cov = np.empty((n_cells, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            cov[:, i, j] = cov[:, j, i] = (np.bincount(flat, c[:, i] * c[:, j], minlength=n_cells) / safe
                                           - mean[:, i] * mean[:, j])
    out = np.full(n_cells, np.nan)
    enough = count >= min_points
    out[enough] = np.sqrt(np.maximum(np.linalg.eigvalsh(cov[enough])[:, 0], 0.0))
    return out


def _pass_under_smooth_tops(grid_low: np.ndarray, occupied: np.ndarray, valid: np.ndarray, residual: np.ndarray,
                            sigma: float, tol: float, ratio: float, min_cells: int, *, max_rise: float) -> np.ndarray:
    """(nv, nu) bool: the smooth object tops on a rough bed, which the support surface must pass under.

    The physical property: a bed of cobbles or pebbles is rough at the cobble scale -- within one cell its points
    scatter about their own plane by the cobbles' relief -- while a boulder's top is smooth at that scale (one
    rigid, water-worn surface: its points lie on their plane to the range noise), however gently it rises. A wide
    low boulder whose rim is buried in the bed rises slowly enough for the smooth fit (``window``) to follow its top,
    and the peel (3 in-cell noise sigmas, the bed's own relief) never strips it: the rock is then "in the band".
    Here a cell is smooth when its plane residual is under ``ratio`` x the ground cells' median; a connected
    (8-neighbour) patch of at least ``min_cells`` smooth cells whose median low stands more than ``tol`` above the
    ground continued under it (the ground cells off the patches, smoothed at 3 windows) is an object top, not
    ground. On a smooth bed (soil, sand, a crust: its residual is the range noise) next to nothing is twice as
    smooth as the bed and nothing changes, so a soil swell on smooth ground stays ground.
    What fools it: a smooth raised patch that is no rock on a rough bed -- a sand or silt lens draped over a
    cobble bar, a hard crust or a smooth swell of bare soil among rough clods or stubble, a barkless log or
    driftwood lying on gravel (taken for a rock's top: the band then passes under it and it may grow into a
    rock); and a boulder whose top is as rough as the bed (a cobble-sized weathering relief, lichen crusts, moss)
    or that shows under 0.25 m2 of smooth top: still ridden over. The rim's crease is not tested (measured on the
    tunable sets as the step from a patch's edge cells down to the ground within two cells: 1.4-1.9 cm on the false
    patches of soil and gravel, 1.5-7.5 cm on rock tops outside river_bed, so no threshold parts them; the crust
    and the soil mound that do cost precision step down 4-9 cm like a rock's rim).
    """
    ground_res = residual[valid & np.isfinite(residual)]
    if ground_res.size < 10:
        return np.zeros_like(valid)
    smooth = occupied & (np.nan_to_num(residual, nan=np.inf) < ratio * median(ground_res))
    labels, n = _filters.label(smooth, structure=np.ones((3, 3), dtype=int))
    if n == 0:
        return np.zeros_like(valid)
    size = np.bincount(labels.ravel(), minlength=n + 1)
    size[0] = 0
    big = size >= min_cells
    if not big.any():
        return np.zeros_like(valid)
    patches = big[labels]
    below = _smooth(grid_low, valid & ~patches, 3.0 * sigma, max_rise=max_rise)  # the ground continued under them
    raised = _label_medians(labels[patches], (grid_low - below)[patches], n) > tol
    return raised[labels]


def _peel(grid_low: np.ndarray, occupied: np.ndarray, sigma: float, tol: float, iterations: int, *,
          max_rise: float) -> np.ndarray:
    """(nv, nu) bool: the ground cells, peeling off cells whose low sticks out of the fit by more than ``tol``."""
    valid = occupied.copy()
    surface = _smooth(grid_low, valid, sigma, fill=False, max_rise=max_rise)
    n_occupied, stalled = int(occupied.sum()), 0
    for _ in range(iterations):
        # NaN (far from any ground) compares False; isolated cells far *below* the fit (a few returns
        # under the ground: multipath, misregistration) are left out too -- a real dip spans several cells
        below = grid_low < surface - 3.0 * tol
        lonely = below & (_filters.convolve(below.astype(np.int8), np.ones((3, 3), np.int8), mode="constant") <= 2)
        new_valid = occupied & (grid_low <= surface + tol) & ~lonely
        changed = int(np.count_nonzero(new_valid != valid))
        if changed == 0:
            break
        valid = new_valid
        # stalled: a few cells keep flipping in and out (e.g. along a terrain step) instead of
        # converging; ten iterations in a row changing under 2 % of the cells is as good as it gets
        stalled = stalled + 1 if changed <= 0.02 * n_occupied else 0
        if stalled >= 10:
            break
        surface = _smooth(grid_low, valid, sigma, fill=False, max_rise=max_rise)
    return valid


def ground_model(xyz: np.ndarray, normals: np.ndarray, *, cell: float, window: float, up: np.ndarray | None = None,
                 iterations: int = 200, max_cells: int = 4_000_000, relief_sigmas: float = 0.0,
                 max_relief_tolerance: float | None = None, island_height: float = 0.0,
                 smooth_top_ratio: float = SMOOTH_TOP_RATIO, smooth_top_min_width: float = SMOOTH_TOP_MIN_WIDTH
                 ) -> GroundModel:
    """Height of every point above a robust estimate of the support surface.

    Parameters
    ----------
    xyz : (N, 3) float64, metres
    normals : (N, 3) float64, unit (for the up direction)
    cell : float, metres: grid cell (about twice the neighbourhood radius)
    window : float, metres: smoothing scale (Gaussian sigma) of the surface;
        terrain relief shorter than this is cut, objects many times wider can
        be taken into the surface.
    up : (3,) float64, unit, optional: gravity's up when known; None = :func:`up_direction` (a guess)
    iterations : int, most peeling iterations (each peels about one cell off an object's rim;
        stops earlier when nothing changes)
    relief_sigmas : float
        A cell is peeled off when its low sticks out of the fit by more than
        this many sigmas of the ground cells' own scatter about the fit (their
        relief finer than ``window``: clods, pebbles, a soil collar), or 3
        in-cell noise sigmas if that is larger; 0 (the default) = the noise
        alone. See :func:`_relief_tolerance`; the band's noise is then at
        least the ground points' relief about the surface. Off by default:
        at close range (3) it keeps pebbles and a soil collar out of the rock
        cluster (view IoU 0.20-0.48 -> 0.43-0.69 on our stereo and LiDAR
        views), but the clean rounded rock left is then dropped by the
        decision's heap test, and held-out stereo normals got worse.
    max_relief_tolerance : float, metres, optional
        Cap of that tolerance; None = half a cell (the neighbourhood radius
        when ``cell`` is twice it).
    island_height : float, metres
        Islands of ground cells cut off from the main ground and standing
        more than this above it are object tops, not ground (see
        :func:`_drop_raised_islands`); 0 = off.
    smooth_top_ratio : float
        A patch of cells whose points lie closer to their own plane than
        this x the ground cells' median, at least ``smooth_top_min_width``
        squared in area and standing above the ground round it, is an object's
        top (a wide low boulder on a rough cobble bed) the surface passes
        under (see :func:`_pass_under_smooth_tops`); 0 = off.
    smooth_top_min_width : float, metres
    """
    if up is None:
        up = up_direction(normals, centroid=xyz.mean(axis=0), points=xyz)
    up = np.asarray(up, dtype=np.float64)
    e1, e2 = horizontal_axes(up)
    centred = xyz - xyz.mean(axis=0)
    u, v, z = centred @ e1, centred @ e2, centred @ up
    span = max(np.ptp(u), np.ptp(v), cell)
    cell = max(cell, span / np.sqrt(max_cells))
    max_rise = np.tan(np.radians(MAX_GROUND_SLOPE_DEG)) * cell  # metres per cell: the steepest support surface
    iu = np.floor((u - u.min()) / cell).astype(np.int64)
    iv = np.floor((v - v.min()) / cell).astype(np.int64)
    nu, nv = int(iu.max()) + 1, int(iv.max()) + 1
    flat = iv * nu + iu
    # per-cell low (10th percentile) and median height: the elements of rank floor(q (n - 1)) of each cell's sorted
    # heights, by selection in the compiled kernels when built (the same elements), else from one sort
    fast = _kernels.grouped_quantiles(z, flat, (0.1, 0.5), nu * nv)
    if fast is not None:
        per_cell = np.bincount(flat, minlength=nu * nv)
        cells = np.flatnonzero(per_cell)
        counts, low, mid = per_cell[cells], fast[0, cells], fast[1, cells]
    else:
        order = _cell_major_order(flat, z, nu * nv)
        fs, zs = flat[order], z[order]
        starts = np.flatnonzero(np.r_[True, fs[1:] != fs[:-1]])
        counts = np.diff(np.r_[starts, len(fs)])
        cells = fs[starts]
        low = zs[starts + np.floor(0.1 * (counts - 1)).astype(np.int64)]
        mid = zs[starts + np.floor(0.5 * (counts - 1)).astype(np.int64)]
    grid_low = np.full(nu * nv, np.nan)
    grid_low[cells] = low
    grid_low = grid_low.reshape(nv, nu)
    occupied = np.isfinite(grid_low)
    # noise scale: spread of heights inside a cell (median over cells, mostly ground ones)
    enough = counts >= 5
    spread = median((mid - low)[enough]) / 1.28 if enough.any() else 0.0
    tol = max(3.0 * spread, 1e-6 * cell)
    # robust smooth lower surface: smooth the cell lows, leave out cells sticking out of the fit
    # (rocks, shrubs, trunks are peeled off from their edges inwards), repeat
    sigma = max(window / cell, 1.0)
    valid = _peel(grid_low, occupied, sigma, tol, iterations, max_rise=max_rise)
    # the ground's own relief finer than the window (see _relief_tolerance): peel again at that tolerance
    cap = 0.5 * cell if max_relief_tolerance is None else float(max_relief_tolerance)
    relief_tol = tol if relief_sigmas <= 0 else _relief_tolerance(  # off (the default): no second fit to smooth
        grid_low, _smooth(grid_low, valid, sigma, fill=False, max_rise=max_rise), valid, tol, relief_sigmas, cap)
    if relief_tol > tol:
        valid = _peel(grid_low, occupied, sigma, relief_tol, iterations, max_rise=max_rise)
    tops = None
    if smooth_top_ratio > 0:
        # smooth object tops on a rough bed (see _pass_under_smooth_tops): out of the ground, then peel again
        # from the fit that now passes under them (their rims, buried in the bed, stick out of it)
        residual = _cell_plane_residual(u, v, z, flat, nu * nv, SMOOTH_TOP_MIN_POINTS).reshape(nv, nu)
        tops = _pass_under_smooth_tops(grid_low, occupied, valid, residual, sigma, tol, smooth_top_ratio,
                                       max(int(np.ceil((smooth_top_min_width / cell) ** 2)), 1), max_rise=max_rise)
        if tops.any():
            valid = _peel(grid_low, occupied & ~tops, sigma, max(relief_tol, tol), iterations, max_rise=max_rise)
    resting = valid  # the ground things rest on: raised islands included (see GroundModel.rest_height)
    if island_height > 0:
        valid = _drop_raised_islands(grid_low, valid, sigma, island_height, max_rise=max_rise)
    surface = _smooth(grid_low, valid, sigma, max_rise=max_rise)
    # bilinear interpolation of the surface at the points (cell centres at (i + 0.5) * cell)
    fu = (u - u.min()) / cell - 0.5
    fv = (v - v.min()) / cell - 0.5
    i0 = np.clip(np.floor(fu).astype(np.int64), 0, max(nu - 2, 0))
    j0 = np.clip(np.floor(fv).astype(np.int64), 0, max(nv - 2, 0))
    au = np.clip(fu - i0, 0, 1) if nu > 1 else np.zeros_like(fu)
    av = np.clip(fv - j0, 0, 1) if nv > 1 else np.zeros_like(fv)
    i1 = np.minimum(i0 + 1, nu - 1)
    j1 = np.minimum(j0 + 1, nv - 1)
    r0, r1, bu, bv = j0 * nu, j1 * nu, 1 - au, 1 - av

    def at_points(grid: np.ndarray) -> np.ndarray:
        # flat gathers (np.take of row * nu + column): half the time of 2-D fancy indexing, the same values
        flat_grid = grid.ravel()
        return (np.take(flat_grid, r0 + i0) * bu * bv + np.take(flat_grid, r0 + i1) * au * bv
                + np.take(flat_grid, r1 + i0) * bu * av + np.take(flat_grid, r1 + i1) * au * av)

    s = at_points(surface)
    # the surface follows the cells' low percentile: shift it to the ground points' median
    height = z - s - 1.28 * spread
    # noise: the ground's spread below the surface, robustly (half-normal: median |h| = 0.674 sigma), so
    # points far under the surface (under canopies, behind trunks, multipath) do not inflate it
    below = -height[height < 0]
    noise = median(below) / 0.6745 if below.size else spread
    if relief_tol > tol:
        # the band holds the ground's relief too: the robust scatter of the ground cells' points about the
        # surface (pebbles, clods, a collar) when it exceeds the noise, within the same cap
        ground_pts = np.take(valid.ravel(), flat)
        r = height[ground_pts]
        if r.size:
            relief = 1.4826 * median(np.abs(r - median(r)))
            noise = max(noise, min(relief, cap))
    rest = height
    if resting is not valid and np.count_nonzero(resting != valid):
        rest = z - at_points(_smooth(grid_low, resting, sigma, max_rise=max_rise)) - 1.28 * spread
    on_top = np.take(tops.ravel(), flat) if tops is not None and tops.any() else None
    return GroundModel(up=up, height=height, noise=noise, cell=float(cell), rest_height=rest, smooth_top=on_top)

