"""Outcrop walls and cliff bands: a long bedded rock face with ledges, moss, a
crest, a talus apron at its foot and, optionally, a dry-stone wall and a path
along the base (issue 9: a face that fills most of the view is rock).

Geometry only (pure numpy): :func:`cliff_face`, :func:`talus_apron` and
:func:`drystone_wall` return vertices, faces, a per-face class and per-vertex
albedo; ``scenes.build_scene`` adds them to the scene mesh and puts grass,
stones and fallen blocks on them.

The face runs along world x at ``y = y_foot`` and looks towards -y. It is a
vertical grid over (along ``u`` = x, height ``z``) whose depth into the hill,
the *setback* ``s(u, z)``, is the sum of

- the face's lean: ``z / tan(dip)`` (dip 70-88 deg: steep, not vertical);
- bedding: beds 0.25-1 m thick, each stepped back (or forward) from the one
  below; a step back of more than ~12 cm is a *ledge*, a near-horizontal
  shelf whose top carries soil and grass (class soil / vegetation);
- joints: vertical joints every 0.6-2.5 m cut the beds into blocks, each set
  back by its own few cm (blocky relief at the rock's scale);
- weathering relief: noise of 1-3 cm at 0.3 m and 3-8 cm at 2-3 m.

Above the face the grid bends back into a gently rounded crest of soil and
grass. Moss cushions (class vegetation, 1-4 cm proud of the rock) grow on one
end of the face and in damp bands under ledges; lichen only colours the rock.
Truth follows the field-scene convention: the face, fallen blocks and the
stones of a dry-stone wall are rock (label 1); the talus (scree finer than
0.15 m) is gravel; ledge and crest soil is soil; moss and grass are vegetation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rocksight.simulation import _random as rnd
from rocksight.simulation.materials import rock_albedo
from rocksight.simulation.noise import NoiseField, smoothstep

__all__ = ["CliffFace", "cliff_face", "drystone_wall", "talus_apron"]

ROCK, SOIL, VEGETATION, GRAVEL, HARD_SOIL = 1, 0, 3, 5, 2  # Semantic ids (scenes.Semantic)

_MOSS = np.array([[0.10, 0.17, 0.05], [0.16, 0.22, 0.07], [0.06, 0.09, 0.04], [0.20, 0.24, 0.10]])


def _grid_faces(ny: int, nx: int) -> np.ndarray:
    idx = np.arange(ny * nx).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    return np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])


def _face_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    t = v[f]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-20)


def _vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    t = v[f]
    fn = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    vn = np.zeros_like(v)
    for k in range(3):
        for c in range(3):
            vn[:, c] += np.bincount(f[:, k], weights=fn[:, c], minlength=len(v))
    return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-12)


@dataclass(frozen=True, eq=False)
class CliffFace:
    """A cliff band's mesh and what was drawn for it.

    Attributes
    ----------
    vertices : (V, 3) float64, metres, world
    faces : (F, 3) int64, outward normals (towards -y on the face)
    face_class : (F,) uint8, scenes.Semantic ids (rock, soil, vegetation)
    albedo : (V, 3) float64, linear
    u_range : (2,) metres, the face's extent along x
    y_foot : float, metres, the face's foot line
    base_z : float, metres, bedding datum (ground level at the foot)
    height : float, metres
    ledges : list of dict (height, step back)
    setback_at : callable (N,) u, (N,) z -> (N,) setback, metres
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_class: np.ndarray
    albedo: np.ndarray
    u_range: tuple[float, float]
    y_foot: float
    base_z: float
    height: float
    ledges: list
    setback_at: object
    info: dict


def cliff_face(rng: np.random.Generator, *, length: float, height: float, y_foot: float, base_z: float,
               dip_deg: float, bed_thickness: tuple[float, float], ledge_fraction: float,
               ledge_vegetation: float, moss_cover: float, lithology: str, base_albedo: np.ndarray,
               soil_color: np.ndarray, lichen_cover: float, resolution: float = 0.05,
               depth_below: float = 0.5) -> CliffFace:
    """A bedded, jointed cliff face with ledges, moss and a crest (see the module docstring).

    Parameters
    ----------
    rng : numpy.random.Generator
    length, height : metres, the face's extent along x and its height above ``base_z``
    y_foot : metres, world y of the face's foot line (the face looks towards -y)
    base_z : metres, world z of the ground at the foot (the mesh starts ``depth_below`` under it)
    dip_deg : degrees from horizontal of the face's mean plane (90: vertical)
    bed_thickness : (lo, hi) metres
    ledge_fraction : share of bedding planes that step back into a ledge
    ledge_vegetation : share of ledge area under soil and grass
    moss_cover : share of the face under moss
    lithology, base_albedo : rock colour model (``materials.rock_albedo``)
    soil_color : (3,) albedo of ledge and crest soil
    lichen_cover : share of the rock (up-facing parts first) coloured by lichen
    resolution : metres, grid spacing on the face

    Returns
    -------
    CliffFace
    """
    # bedding: bed tops, each bed's step back from the one below (ledge if > 0.12 m)
    tops, steps, z = [], [], 0.0
    while z < height:
        z += rnd.uniform(rng, bed_thickness)
        tops.append(min(z, height))
        ledge = rng.uniform() < ledge_fraction
        steps.append(rng.uniform(0.15, 0.6) if ledge else rng.uniform(-0.08, 0.08))
    tops = np.asarray(tops)
    steps = np.asarray(steps)
    steps[-1] = 0.0  # the top of the last bed is the crest
    setback_bed = np.concatenate([[0.0], np.cumsum(steps[:-1])])  # bed k's setback
    # vertical joints cut the beds into blocks, each set back by its own amount
    spacing = rng.uniform(0.6, 2.5)
    n_cols = int(np.ceil(length / spacing)) + 2
    joints_u = -0.5 * length + spacing * (np.arange(n_cols) - 0.5) + rng.uniform(-0.3, 0.3, n_cols) * spacing
    block_offset = rng.normal(0.0, rng.uniform(0.04, 0.12), (n_cols + 1, len(tops)))
    tan_dip = np.tan(np.deg2rad(dip_deg))
    relief_fine = NoiseField.random(rng, 0.3, dim=2, octaves=3)
    relief_coarse = NoiseField.random(rng, rng.uniform(2.0, 3.0), dim=2, octaves=2)
    a_fine, a_coarse = rng.uniform(0.01, 0.03), rng.uniform(0.03, 0.08)
    # ends: the face turns back into the hillside over its last 1.5 m
    turn = rng.uniform(2.0, 4.0)

    def setback_at(u: np.ndarray, zz: np.ndarray) -> np.ndarray:
        bed = np.clip(np.searchsorted(tops, zz), 0, len(tops) - 1)
        col = np.clip(np.searchsorted(joints_u, u), 0, n_cols)
        uz = np.column_stack([u, zz])
        s = np.clip(zz, 0.0, None) / tan_dip + setback_bed[bed] + block_offset[col, bed]
        s = s + a_fine * relief_fine(uz) + a_coarse * relief_coarse(uz)
        end = np.abs(u) - (0.5 * length - 1.5)
        return s + turn * smoothstep(0.0, 1.5, end) ** 1.5

    nu = int(np.ceil(length / resolution)) + 1
    u = np.linspace(-0.5 * length, 0.5 * length, nu)
    # rows: below ground to the crest; one extra row just under every bed top so ledges are sharp shelves
    rows = np.arange(-depth_below, height, resolution)
    rows = np.unique(np.concatenate([rows, tops[:-1] - 0.01, tops[:-1] + 0.01, [height]]))
    nz = len(rows)
    gu, gz = np.meshgrid(u, rows)
    s = setback_at(gu.ravel(), gz.ravel()).reshape(nz, nu)
    # crest: the grid bends back over 2 m into a rounded, soil-covered top
    back = np.linspace(0.1, 2.5, 12)
    crest_s = s[-1][None, :] + back[:, None] + 0.02 * rng.normal(size=(len(back), nu))
    crest_z = height + 0.25 * (1 - np.exp(-back / 0.4))[:, None] + 0.02 * rng.normal(size=(len(back), nu))
    su = np.vstack([s, crest_s])
    zz = np.vstack([gz, crest_z])
    uu = np.vstack([gu, np.broadcast_to(u, (len(back), nu))])
    vertices = np.column_stack([uu.ravel(), y_foot + su.ravel(), base_z + zz.ravel()])
    faces = _grid_faces(nz + len(back), nu)
    n_f = _face_normals(vertices, faces)
    local = np.column_stack([uu.ravel(), su.ravel(), zz.ravel()])  # face frame: along, into, up
    centre_z = local[faces, 2].mean(axis=1)

    # classes: rock; ledge tops under soil (and grass, added by the caller); crest soil; moss
    cls = np.full(len(faces), ROCK, np.uint8)
    up = n_f[:, 2]
    ledge_tops = tops[:-1][steps[:-1] > 0.12]
    near_ledge = (np.abs(centre_z[:, None] - ledge_tops[None, :]) < 0.03).any(axis=1) if len(ledge_tops) else False
    on_ledge = (up > 0.7) & near_ledge
    veg_field = NoiseField.random(rng, rng.uniform(0.8, 2.0), dim=2, octaves=2)(local[faces].mean(axis=1)[:, :2])
    cut = np.quantile(veg_field, 1.0 - ledge_vegetation) if ledge_vegetation < 1 else -np.inf
    cls[on_ledge & (veg_field >= cut)] = SOIL
    cls[centre_z >= height + 0.02] = SOIL
    # moss: one end of the face and damp bands under ledges, never on up-facing shelves
    side = rng.choice([-1.0, 1.0])
    damp = np.zeros(len(local))
    for top, step in zip(tops[:-1], steps[:-1]):
        if step > 0.12:
            damp += np.exp(-np.clip(top - local[:, 2], 0, None) / 0.4) * (local[:, 2] <= top)
    moss_score = (NoiseField.random(rng, rng.uniform(0.3, 0.8), dim=2, octaves=3)(local[:, [0, 2]])
                  + 1.2 * side * local[:, 0] / length + 0.8 * damp)
    rock_vertex = np.zeros(len(local), bool)
    rock_vertex[faces[cls == ROCK].ravel()] = True
    moss_vertex = np.zeros(len(local), bool)
    if moss_cover > 0:
        face_v = rock_vertex & (local[:, 2] > 0.0) & (local[:, 2] < height)
        cut = np.quantile(moss_score[face_v], 1.0 - moss_cover)
        moss_vertex = face_v & (moss_score >= cut)
    moss_face = moss_vertex[faces].all(axis=1) & (cls == ROCK) & (up < 0.7)
    cls[moss_face] = VEGETATION
    # moss cushions stand 1-4 cm proud of the rock
    vn = _vertex_normals(vertices, faces)
    in_moss = np.zeros(len(local), bool)
    in_moss[faces[moss_face].ravel()] = True
    thick = rng.uniform(0.01, 0.04) * (0.6 + 0.4 * smoothstep(-1, 1, moss_score))
    vertices = vertices + (in_moss * thick)[:, None] * vn

    # colour: rock model with a colour per bed, water stains under ledges; soil; moss greens
    albedo = rock_albedo(rng, local, vn, lithology, base_albedo, lichen_cover=lichen_cover,
                         height_above_ground=local[:, 2], soil_color=soil_color)
    bed_of = np.clip(np.searchsorted(tops, local[:, 2]), 0, len(tops) - 1)
    bed_tone = np.exp(rng.normal(0.0, 0.12, (len(tops), 1)) + rng.normal(0, 0.03, (len(tops), 3)))
    albedo = albedo * bed_tone[bed_of] * (1 - 0.35 * np.clip(damp, 0, 1))[:, None]
    soil_v = np.zeros(len(local), bool)
    soil_v[faces[cls == SOIL].ravel()] = True
    soil_tone = soil_color * np.exp(0.12 * NoiseField.random(rng, 0.4, dim=2, octaves=2)(local[:, [0, 1]]))[:, None]
    albedo = np.where(soil_v[:, None], soil_tone, albedo)
    moss_color = _MOSS[rng.integers(len(_MOSS), size=len(local))] * np.exp(rng.normal(0, 0.15, (len(local), 1)))
    albedo = np.where(in_moss[:, None], moss_color, albedo)

    ledges = [{"height": float(t), "step_back": float(st)} for t, st in zip(tops[:-1], steps[:-1]) if st > 0.12]
    info = {"length": float(length), "height": float(height), "dip_deg": float(dip_deg), "beds": len(tops),
            "joint_spacing": float(spacing), "ledges": ledges, "moss_side": float(side)}
    return CliffFace(vertices, faces, cls, albedo, (-0.5 * length, 0.5 * length), float(y_foot), float(base_z),
                     float(height), ledges, setback_at, info)


def talus_apron(rng: np.random.Generator, cliff: CliffFace, ground, *, talus_height: tuple[float, float],
                repose_deg: float = 33.0, resolution: float = 0.06):
    """Scree at the foot of the face: a ramp at the angle of repose, 0.2-1.2 m up the face.

    Parameters
    ----------
    rng : numpy.random.Generator
    cliff : CliffFace
    ground : callable (N, 2) xy -> (N,) terrain height, metres
    talus_height : (lo, hi) metres, the ramp's height against the face
    repose_deg : degrees, the ramp's slope

    Returns
    -------
    vertices (V, 3), faces (F, 3), toe (N_u,) metres: y of the ramp's toe along the face, u (N_u,)
    """
    u0, u1 = cliff.u_range
    nu = int(np.ceil((u1 - u0) / resolution)) + 1
    u = np.linspace(u0 + 0.5, u1 - 0.5, nu)
    lo, hi = talus_height
    h = lo + (hi - lo) * smoothstep(-1.2, 1.2, NoiseField.random(rng, rng.uniform(2.0, 5.0), dim=1, octaves=2)(u[:, None]))
    slope = np.tan(np.deg2rad(repose_deg + rng.uniform(-3, 3)))
    reach = hi / slope + 0.4
    w = np.arange(-1.5, reach, resolution)  # outward from the face's foot (-y); starts inside the face
    gu, gw = np.meshgrid(u, w)
    foot = cliff.y_foot + cliff.setback_at(gu.ravel(), np.zeros(gu.size)).reshape(gw.shape)
    y = foot - gw
    xy = np.column_stack([gu.ravel(), y.ravel()])
    g = ground(xy).reshape(gw.shape)
    rise = np.broadcast_to(h[None, :], gw.shape) - np.clip(gw, 0, None) * slope
    bumps = 0.015 * NoiseField.random(rng, 0.2, dim=2, octaves=2)(xy).reshape(gw.shape)
    z = np.maximum(g, cliff.base_z) + rise + bumps
    z = np.where(rise > 0, z, g - 0.03)
    vertices = np.column_stack([xy, z.ravel()])
    faces = _grid_faces(len(w), nu)[:, [0, 2, 1]]  # rows run towards -y: flip so the normals face up
    keep = (rise.ravel() > 0)[faces].any(axis=1)
    toe = foot[0] - np.clip(h / slope, 0, None)
    return vertices, faces[keep], toe, u, h


def drystone_wall(rng: np.random.Generator, *, u_range: tuple[float, float], y_front: float, ground,
                  height: float, thickness: float, base_albedo: np.ndarray, soil_color: np.ndarray):
    """Courses of roughly squared stones stacked without mortar, front face at ``y = y_front``.

    Each stone is a jittered box (8 vertices, 12 faces), 0.2-0.55 m long, its
    course 0.1-0.25 m high, with 1-3 cm gaps; joints are staggered from course
    to course. The wall's courses follow the ground along its length.

    Returns
    -------
    vertices (V, 3), faces (F, 3), per-vertex albedo (V, 3), number of stones
    """
    boxes = []
    u0, u1 = u_range
    z = 0.0
    while z < height - 0.05:
        hc = rng.uniform(0.1, 0.25)
        n = int(np.ceil((u1 - u0) / 0.2)) + 2
        lengths = rng.uniform(0.2, 0.55, n)
        gaps = rng.uniform(0.01, 0.03, n)
        start = u0 - rng.uniform(0, 0.3) + np.concatenate([[0.0], np.cumsum(lengths + gaps)[:-1]])
        keep = (start < u1) & (start + lengths > u0)
        for a, ln in zip(start[keep], lengths[keep]):
            b = min(a + ln, u1)
            a = max(a, u0)
            if b - a < 0.06:
                continue
            recess = rng.uniform(-0.02, 0.03)
            boxes.append((a, b, z, z + hc - rng.uniform(0.005, 0.02), y_front + recess, y_front + thickness))
        z += hc
    boxes = np.asarray(boxes)
    s = len(boxes)
    corner = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
    lo = boxes[:, [0, 4, 2]]
    hi = boxes[:, [1, 5, 3]]
    v = lo[:, None, :] + corner[None] * (hi - lo)[:, None, :]
    v += rng.uniform(-0.012, 0.012, v.shape)  # rough, not sawn
    mid_u = 0.5 * (boxes[:, 0] + boxes[:, 1])
    g = ground(np.column_stack([mid_u, np.full(s, y_front)]))
    v[:, :, 2] += g[:, None] - 0.02
    box_f = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                      [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])
    faces = (box_f[None] + 8 * np.arange(s)[:, None, None]).reshape(-1, 3)
    tone = base_albedo * np.exp(rng.normal(0, 0.12, (s, 1)) + rng.normal(0, 0.04, (s, 3)))
    dust = rng.uniform(0.0, 0.3, (s, 1))
    color = (1 - dust) * tone + dust * soil_color
    albedo = np.repeat(color, 8, axis=0) * np.exp(rng.normal(0, 0.05, (8 * s, 1)))
    return v.reshape(-1, 3), faces, albedo, s
