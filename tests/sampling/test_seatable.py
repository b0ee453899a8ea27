"""Seatable candidates (``candidates.rank_seatable``) and the planner's seatable stage, against the true geometry."""

import numpy as np
import pytest

from rocksight.geometry.transforms import invert, look_at, rotate_vectors, transform_points
from rocksight.sampling import SamplingPlanner
from rocksight.sampling.arm import Arm
from rocksight.sampling.candidates import rank_candidates, rank_seatable

# Camera 0.6 m up on the arm base, looking forward and down at a block 0.55 m ahead.
T_BASE_CAM = look_at([0.0, 0.0, 0.6], [0.55, 0.0, 0.05])
CENTRE = np.array([0.55, 0.0, 0.0])
HALF = np.array([0.08, 0.10, 0.06])  # block half-sizes along base x, y, z (its base sunk 2 cm into the soil)


def _block_view(rng, n=60000, noise=0.0008):
    """An axis-aligned block on flat soil (base frame), the faces the camera sees, in the camera frame.

    Returns (xyz (N, 3) camera frame, ids (N,) 0 block / -1 soil, face_normal (N, 3) base frame, true points)."""
    eye = T_BASE_CAM[:3, 3]
    pts, normals = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            nrm = np.zeros(3)
            nrm[axis] = sign
            if nrm @ (eye - (CENTRE + sign * HALF * nrm)) <= 0 or (axis == 2 and sign < 0):
                continue
            uv = rng.uniform(-1, 1, (n, 3)) * HALF
            uv[:, axis] = sign * HALF[axis]
            p = CENTRE + uv
            p = p[p[:, 2] > -HALF[2] + 0.02]  # the lowest 2 cm are under the soil
            pts.append(p)
            normals.append(np.tile(nrm, (len(p), 1)))
    rock = np.vstack(pts)
    rock_n = np.vstack(normals)
    soil = np.column_stack([rng.uniform(0.25, 0.95, n), rng.uniform(-0.35, 0.35, n), np.full(n, -HALF[2] + 0.02)])
    inside = np.all(np.abs(soil[:, :2] - CENTRE[:2]) < HALF[:2], axis=1)
    soil = soil[~inside]
    # keep only what the camera sees: drop soil hidden behind the block (ray through the block's box)
    d = soil - eye
    t = np.linspace(0.05, 0.999, 60)
    along = eye + t[None, :, None] * d[:, None, :]
    hidden = np.any(np.all(np.abs(along - CENTRE) < HALF * 0.999, axis=2), axis=1)
    soil = soil[~hidden]
    true = np.vstack([rock, soil])
    ray = true - eye
    measured = true + rng.normal(0, noise, (len(true), 1)) * ray / np.linalg.norm(ray, axis=1, keepdims=True)
    ids = np.concatenate([np.zeros(len(rock), int), -np.ones(len(soil), int)])
    face = np.vstack([rock_n, np.tile([0.0, 0.0, 1.0], (len(soil), 1))])
    T_cam_base = invert(T_BASE_CAM)
    return transform_points(T_cam_base, measured), ids, face, true


@pytest.fixture(scope="module")
def block():
    return _block_view(np.random.default_rng(7))


def _edge_distance(p_base):
    """Distance (m) of base-frame points on the block's surface to its nearest edge of the faces seen."""
    q = np.abs(p_base - CENTRE)
    # on a face: the distance to its rim is the smallest margin along the face's two in-plane axes
    on = np.argmax(q / HALF, axis=1)
    margin = HALF - q
    margin[np.arange(len(q)), on] = np.inf
    return margin.min(axis=1)


def test_seatable_candidates_are_flat_interior_spots_on_the_upper_half(block):
    xyz, ids, _, _ = block
    pts = xyz[ids == 0]
    up_cam = rotate_vectors(invert(T_BASE_CAM), np.array([0.0, 0.0, 1.0]))
    seat = rank_seatable(pts, radius=0.03, spacing=0.03, max_candidates=10, up=up_cam)
    paper = rank_candidates(pts, radius=0.03, top_fraction=0.1, spacing=0.03, max_candidates=10)
    assert len(seat.index) >= 5
    base = transform_points(T_BASE_CAM, pts)
    # every seatable candidate is clear of the edges by more than a footprint (1.5 cm), in the upper half
    assert _edge_distance(base[seat.index]).min() > 0.015
    assert np.all(base[seat.index, 2] > CENTRE[2] - HALF[2] + 0.02 + 0.45 * (2 * HALF[2] - 0.02))
    # the paper's candidates are its edges (high curvature): what the seatable ranking avoids
    assert np.median(_edge_distance(base[paper.index])) < 0.01
    assert seat.kappa.max() < paper.kappa.min()


def test_seatable_plan_strikes_a_face_with_its_normal(block):
    xyz, ids, _, _ = block
    plan = SamplingPlanner(Arm()).plan(xyz, ids, T_base_cam=T_BASE_CAM)  # the default policy: seatable
    assert plan.status == "ok" and plan.cluster == 0
    base = plan.point_base
    # on a face, a footprint clear of its edges
    assert _edge_distance(base[None])[0] > 0.015
    q = np.abs(base - CENTRE)
    assert np.max(np.abs(q / HALF - 1.0)[np.argmax(q / HALF)]) < 0.02  # on the box surface (within 1-2 mm)
    on = np.argmax(q / HALF)
    truth = np.zeros(3)
    truth[on] = np.sign(base[on] - CENTRE[on])
    err = np.degrees(np.arccos(np.clip(plan.normal_base @ truth, -1, 1)))
    assert err < 0.5
    # chosen as the best-measured of the seatable footprints that passed: its report is the accepted one
    assert plan.candidates_tried[-1].accepted


def test_seatable_plan_stays_on_the_rock_when_soil_grew_into_its_cluster(block):
    """Growth let a 30 cm soil collar round the block into its cluster (more soil points than rock): the
    seatable candidates lie on the cluster's upper half, the block, and the strike is on a face."""
    xyz, ids, _, true = block
    keep = (ids == -1) | (np.arange(len(ids)) % 4 == 0)  # a sparser rock: the soil outnumbers it
    xyz, ids, true = xyz[keep], ids[keep], true[keep]
    ring = (ids == -1) & np.all(np.abs(true[:, :2] - CENTRE[:2]) < HALF[:2] + 0.3, axis=1)
    leaky = np.where(ring, 0, ids)
    assert ring.sum() > (ids == 0).sum()  # the soil is most of the cluster
    plan = SamplingPlanner(Arm()).plan(xyz, leaky, T_base_cam=T_BASE_CAM)
    assert plan.status == "ok"
    base = plan.point_base
    assert base[2] > CENTRE[2] - HALF[2] + 0.03  # on the block, well above the soil (at -0.04 m)
    assert np.all(np.abs(base - CENTRE) <= HALF + 0.002)
    curvature = SamplingPlanner(Arm(), candidate_policy="curvature").plan(xyz, leaky, T_base_cam=T_BASE_CAM)
    assert curvature.status == "ok"


SLOPE = np.radians(12.0)  # the ground rises away from the robot
ROCK_C = np.array([0.5, -0.12])  # the boulder's centre on the ground (base x, y)
ROCK_R = 0.07


def _ground_z(x):
    return np.tan(SLOPE) * (x - 0.5) - 0.05


def _sloped_view(rng, n=40000, noise=0.0008):
    """A low boulder on ground sloping up away from the camera, with the uphill soil sheet next to it grown into
    its cluster (the segmenter's failure at close range). Camera frame; ids 0 the cluster (boulder + sheet),
    -1 the rest of the ground; also the boulder mask and its centre (base frame)."""
    v = rng.normal(size=(4 * n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    centre = np.array([ROCK_C[0], ROCK_C[1], _ground_z(ROCK_C[0]) - 0.01])
    cap = centre + ROCK_R * v
    cap = cap[(cap[:, 2] > _ground_z(cap[:, 0])) & (np.einsum("ij,ij->i", v, T_BASE_CAM[:3, 3] - cap) > 0)][:n]
    g = np.column_stack([rng.uniform(0.2, 1.1, 3 * n), rng.uniform(-0.5, 0.5, 3 * n)])
    g = g[np.hypot(*(g - ROCK_C).T) > ROCK_R + 0.005]
    ground = np.column_stack([g, _ground_z(g[:, 0])])
    sheet = (g[:, 0] > 0.5) & (g[:, 0] < 0.9) & (g[:, 1] > -0.25) & (g[:, 1] < 0.25)
    true = np.vstack([cap, ground[sheet], ground[~sheet]])
    ids = np.concatenate([np.zeros(len(cap) + sheet.sum(), int), -np.ones((~sheet).sum(), int)])
    ray = true - T_BASE_CAM[:3, 3]
    measured = true + rng.normal(0, noise, (len(true), 1)) * ray / np.linalg.norm(ray, axis=1, keepdims=True)
    rock = np.zeros(len(true), bool)
    rock[:len(cap)] = True
    return transform_points(invert(T_BASE_CAM), measured), ids, rock, centre


def test_support_plane_follows_the_sloping_ground():
    from rocksight.sampling.candidates import support_floor, support_plane

    xyz, ids, rock, centre = _sloped_view(np.random.default_rng(3))
    up_cam = rotate_vectors(invert(T_BASE_CAM), np.array([0.0, 0.0, 1.0]))
    plane = support_plane(xyz[ids == 0], xyz[ids < 0], up_cam)
    assert plane is not None
    assert np.degrees(np.arctan(np.hypot(*plane.coef[1:]))) == pytest.approx(12.0, abs=0.5)
    h = plane.height(xyz[ids == 0])
    sheet = h[~rock[ids == 0]]
    assert np.abs(np.median(sheet)) < 0.002 and np.percentile(np.abs(sheet), 95) < 0.004  # the sheet lies on it
    # the boulder's top: its radius above its centre, 1 cm below the ground, 0.6 cm for the slope under it
    top = ROCK_R - 0.01
    assert np.percentile(h[rock[ids == 0]], 99) == pytest.approx(top, abs=0.008)
    assert support_floor(h) == pytest.approx(0.5 * top, abs=0.005)
    # along gravity alone, the uphill end of the sheet stands higher than the boulder's top
    along = transform_points(T_BASE_CAM, xyz[ids == 0])[:, 2]
    assert along[~rock[ids == 0]].max() > along[rock[ids == 0]].max()
    assert support_plane(xyz[ids == 0], xyz[ids < 0][:20], up_cam) is None  # too little ground: no support


def test_planner_strikes_the_part_standing_out_of_the_ground():
    xyz, ids, rock, centre = _sloped_view(np.random.default_rng(3))
    arm = Arm()
    plan = SamplingPlanner(arm, standing_only=True, upper_from_ground=False).plan(xyz, ids, T_base_cam=T_BASE_CAM)
    assert plan.status == "ok"
    p = transform_points(T_BASE_CAM, plan.point_cam)
    assert abs(np.linalg.norm(p - centre) - ROCK_R) < 0.004  # on the boulder's surface
    assert any(c.reason == "low_on_cluster" for c in plan.candidates_tried)
    # without either test, heights along gravity: the flat, frontal uphill sheet is the cluster's "upper half"
    old = SamplingPlanner(arm, upper_from_ground=False).plan(xyz, ids, T_base_cam=T_BASE_CAM)
    q = transform_points(T_BASE_CAM, old.point_cam)
    assert old.status == "ok" and np.linalg.norm(q - centre) > ROCK_R + 0.01
    assert all(c.reason != "low_on_cluster" for c in old.candidates_tried)
    # upper_from_ground: the seatable spots' upper part measured from the ground (the view's lower envelope)
    new = SamplingPlanner(arm, upper_from_ground=True).plan(xyz, ids, T_base_cam=T_BASE_CAM)
    q = transform_points(T_BASE_CAM, new.point_cam)
    assert new.status == "ok" and abs(np.linalg.norm(q - centre) - ROCK_R) < 0.004


def test_standing_only_reaches_the_planner_from_the_config():
    from dataclasses import replace

    from rocksight.config import RocksightConfig

    cfg = RocksightConfig()
    assert SamplingPlanner.from_config(cfg, arm=Arm()).standing_only is False
    on = replace(cfg, sampling=replace(cfg.sampling, standing_only=True))
    assert SamplingPlanner.from_config(on, arm=Arm()).standing_only is True
    assert SamplingPlanner.from_config(cfg, arm=Arm()).upper_from_ground is False
    on = replace(cfg, sampling=replace(cfg.sampling, upper_from_ground=True))
    assert SamplingPlanner.from_config(on, arm=Arm()).upper_from_ground is True
