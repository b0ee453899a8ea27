import numpy as np
import pytest

from rocksight.cloud import ColoredCloud
from rocksight.errors import InputError
from rocksight.geometry.transforms import invert, look_at, transform_points
from rocksight.sampling import REASONS, SamplingPlanner, TemporalFilter
from rocksight.sampling.arm import Arm

# Camera 0.6 m up on the arm base, looking forward and down at the work area.
T_BASE_CAM = look_at([0.0, 0.0, 0.6], [0.6, 0.0, 0.05])


def _boulder(rng, centre_base, radius, n=20000, noise=0.001):
    """Visible cap of a bumpy sphere (base-frame centre), returned in the camera frame."""
    v = rng.normal(size=(4 * n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    eye = T_BASE_CAM[:3, 3]
    bumps = 1.0 + 0.04 * np.sin(9 * v[:, 0]) * np.cos(7 * v[:, 1])
    p = centre_base + radius * bumps[:, None] * v
    visible = np.einsum("ij,ij->i", v, eye - p) > 0
    p = p[visible][:n] + rng.normal(0, noise, (min(n, visible.sum()), 3))
    return transform_points(invert(T_BASE_CAM), p)


@pytest.fixture(scope="module")
def arm():
    return Arm()


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(0)
    near = _boulder(rng, np.array([0.55, 0.05, 0.05]), 0.12)
    far = _boulder(rng, np.array([2.5, 0.0, 0.2]), 0.25, n=30000)
    ground = transform_points(invert(T_BASE_CAM), np.column_stack(
        [rng.uniform(0.2, 1.2, 5000), rng.uniform(-0.5, 0.5, 5000), np.full(5000, -0.1)]))
    xyz = np.vstack([near, far, ground])
    ids = np.concatenate([np.zeros(len(near), int), np.ones(len(far), int), -np.ones(len(ground), int)])
    return xyz, ids


def test_plan_gives_a_reachable_consistent_pose(scene, arm):
    xyz, ids = scene
    planner = SamplingPlanner(arm)
    plan = planner.plan(ColoredCloud(xyz), ids, T_base_cam=T_BASE_CAM)
    assert plan.status == "ok" and plan.reachable and plan.cluster == 0
    T = plan.T_target
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert abs(np.linalg.det(R) - 1) < 1e-9
    np.testing.assert_allclose(T[:3, 2], plan.approach_base, atol=1e-9)
    np.testing.assert_allclose(T[:3, 3], plan.point_base, atol=1e-9)
    np.testing.assert_allclose(plan.approach_cam, -plan.normal_cam, atol=0)
    np.testing.assert_allclose(transform_points(T_BASE_CAM, plan.point_cam), plan.point_base, atol=1e-9)
    np.testing.assert_allclose(T_BASE_CAM[:3, :3] @ plan.normal_cam, plan.normal_base, atol=1e-9)
    # Outward: towards the camera.
    assert plan.normal_cam @ (-plan.point_cam) > 0
    # On the boulder: within its radius (+ bumps) of the centre, normal roughly radial.
    centre = np.array([0.55, 0.05, 0.05])
    radial = (plan.point_base - centre) / np.linalg.norm(plan.point_base - centre)
    assert 0.10 < np.linalg.norm(plan.point_base - centre) < 0.135
    assert np.degrees(np.arccos(radial @ plan.normal_base)) < 15
    # The joints put the tool on T_target, and the stand-off joints on T_standoff, within limits.
    assert arm.within_limits(plan.joints) and arm.within_limits(plan.joints_standoff)
    for q, target in ((plan.joints, plan.T_target), (plan.joints_standoff, plan.T_standoff)):
        dp, dr = arm.pose_error(q, target)
        assert dp < 1e-4 and dr < 1e-3
    np.testing.assert_allclose(plan.T_standoff[:3, 3], plan.point_base + 0.1 * plan.normal_base, atol=1e-12)
    d = plan.as_dict(config={"k": 1})
    for key in ("point_cam", "normal_cam", "approach_cam", "point_base", "normal_base", "T_target", "reachable",
                "joints", "cluster", "candidates_tried", "config"):
        assert key in d
    assert d["candidates_tried"][-1]["accepted"] is True
    # the struck footprint's support and its normal's standard error (the bumpy cap's 1 mm noise: a fraction of a
    # degree, and no more than the planner's own 1 deg gate)
    assert d["roi_radius"] >= planner.footprint_radius - 1e-12
    assert 0.0 < d["normal_se_deg"] <= 1.0


def test_same_answer_for_a_cloud_in_a_map_frame(scene, arm):
    xyz, ids = scene
    planner = SamplingPlanner(arm)
    cam = planner.plan(xyz, ids, T_base_cam=T_BASE_CAM)
    T_world_cam = look_at([3.0, -2.0, 1.5], [0.0, 0.0, 0.0])
    world = planner.plan(transform_points(T_world_cam, xyz), ids, T_base_cam=T_BASE_CAM, T_world_cam=T_world_cam)
    np.testing.assert_allclose(world.point_cam, cam.point_cam, atol=1e-6)
    np.testing.assert_allclose(world.normal_cam, cam.normal_cam, atol=1e-6)
    np.testing.assert_allclose(world.T_target, cam.T_target, atol=1e-6)


def test_unreachable_cluster_falls_back_to_the_next(scene, arm):
    xyz, ids = scene
    # "largest" tries the big far boulder (2.5 m away) first: every candidate is out of reach.
    plan = SamplingPlanner(arm, cluster_policy="largest", max_candidates=4,
                           max_normal_uncertainty=None).plan(xyz, ids, T_base_cam=T_BASE_CAM)
    assert plan.status == "ok" and plan.cluster == 0
    rejected = [c for c in plan.candidates_tried if c.cluster == 1]
    assert len(rejected) == 4
    assert all(c.reason == "out_of_work_radius" and not c.accepted for c in rejected)
    assert set(c.reason for c in plan.candidates_tried) <= set(REASONS) | {""}


def test_only_unreachable_rock_reports_geometry_without_joints(scene, arm):
    xyz, ids = scene
    far = ids == 1
    plan = SamplingPlanner(arm, max_candidates=3, max_normal_uncertainty=None, candidate_policy="curvature").plan(
        xyz[far], ids[far], T_base_cam=T_BASE_CAM)
    assert plan.status == "unreachable" and not plan.reachable and plan.joints is None
    assert plan.point_base is not None and plan.cluster == 1
    assert len(plan.candidates_tried) == 3
    np.testing.assert_allclose(plan.T_target[:3, 3], plan.point_base, atol=1e-9)


def test_ik_failure_falls_back_to_the_next_candidate(scene, arm):
    xyz, ids = scene
    # Identity hand-eye: the boulder is 0.5-0.7 m straight "above" the base, approached from above:
    # inside the work radius but not reachable with the tool pointing up.
    plan = SamplingPlanner(arm, max_candidates=3).plan(xyz[ids == 0], ids[ids == 0])
    assert plan.candidates_tried
    assert all(c.reason in REASONS for c in plan.candidates_tried if not c.accepted)
    kinematic = [c for c in plan.candidates_tried if c.reason in ("no_ik_solution", "joint_limit")]
    assert kinematic and all(c.pose in ("standoff", "strike") for c in kinematic)
    if not plan.reachable:
        assert plan.status == "unreachable" and len(plan.candidates_tried) == 3


def test_no_rock_and_too_rough():
    arm = Arm()
    rng = np.random.default_rng(3)
    xyz = rng.uniform(-0.05, 0.05, (20000, 3)) + [0, 0, 0.7]
    plan = SamplingPlanner(arm).plan(xyz, -np.ones(len(xyz), int))
    assert plan.status == "no_rock" and not plan.reachable and plan.point_cam is None
    assert plan.as_dict()["T_target"] is None
    # A volumetric blob has no surface: every candidate is too rough for the sampler.
    for policy in ("curvature", "seatable"):
        plan = SamplingPlanner(arm, max_candidates=3, candidate_policy=policy).plan(xyz, np.zeros(len(xyz), int))
        assert plan.status == "no_surface"
        assert plan.candidates_tried
    plan = SamplingPlanner(arm, max_candidates=3, candidate_policy="curvature").plan(xyz, np.zeros(len(xyz), int))
    assert [c.reason for c in plan.candidates_tried] == ["too_rough"] * len(plan.candidates_tried)
    assert plan.candidates_tried


def test_temporal_filter_in_the_loop(scene, arm):
    xyz, ids = scene
    planner = SamplingPlanner(arm)
    f = TemporalFilter()
    first = planner.plan(xyz, ids, T_base_cam=T_BASE_CAM, temporal=f)
    again = planner.plan(xyz, ids, T_base_cam=T_BASE_CAM, temporal=f)
    np.testing.assert_allclose(again.point_cam, first.point_cam, atol=1e-9)
    assert f.stable is not None


def test_input_validation(arm):
    with pytest.raises(InputError):
        SamplingPlanner(arm, cluster_policy="random")
    with pytest.raises(InputError):
        SamplingPlanner(arm, candidate_policy="random")
    with pytest.raises(InputError):
        SamplingPlanner(arm, up_base=(0.0, 0.0, 0.0))
    with pytest.raises(InputError):
        SamplingPlanner(arm).plan(np.zeros((5, 3)), np.zeros(4, int))
    with pytest.raises(InputError):
        SamplingPlanner(arm).plan(np.zeros((5, 3)), np.zeros(5, int), T_base_cam=2 * np.eye(4))


def test_config_and_keyword_defaults_agree(arm):
    from rocksight.config import RocksightConfig

    a = SamplingPlanner(arm)
    b = SamplingPlanner.from_config(RocksightConfig(), arm=arm)
    for name in ("curvature_radius", "top_fraction", "footprint_radius", "ransac_threshold", "ransac_iterations",
                 "min_inlier_ratio", "standoff", "max_candidates", "cluster_policy", "min_on_rock", "max_view_angle", "max_normal_se", "max_bend",
                 "convex_only", "candidate_spacing", "min_roi_points", "min_cluster_points", "seed",
                 "candidate_policy"):
        assert getattr(a, name) == getattr(b, name), name
    np.testing.assert_array_equal(a.up_base, b.up_base)


def test_normal_uncertainty_gate_is_relaxed_when_nothing_passes(scene, arm):
    xyz, ids = scene
    far = ids == 1  # 2.7 m from the camera: sparse, its footprint normals are uncertain
    strict = SamplingPlanner(arm, max_candidates=3, max_normal_uncertainty=0.01, max_footprint_bend=None)
    plan = strict.plan(xyz[far], ids[far], T_base_cam=T_BASE_CAM)
    first = plan.candidates_tried[:3]
    assert [c.reason for c in first] == ["normal_uncertain"] * 3
    assert plan.status == "unreachable" and "relaxed" in plan.message
    assert plan.point_base is not None


def test_a_rock_without_a_seatable_spot_is_struck_before_the_next_rock_is_tried(arm):
    # Two reachable boulders; the nearer (cluster 0, first in the "nearest" order) has no seatable spot (as on a
    # noisy map, where the normal gate rejects them all): its curvature candidates come before the other
    # rock's seatable spots, so the rock the cluster order chose is the one struck.
    from rocksight.sampling.candidates import Candidates

    rng = np.random.default_rng(4)
    near = _boulder(rng, np.array([0.55, 0.05, 0.05]), 0.12)
    other = _boulder(rng, np.array([0.75, -0.30, 0.05]), 0.12, n=15000)
    xyz = np.vstack([near, other])
    ids = np.concatenate([np.zeros(len(near), int), np.ones(len(other), int)])
    planner = SamplingPlanner(arm)
    seatable = planner._rank_seatable

    def none_on_the_near_rock(pts, up, support=None):
        if len(pts) == len(near):
            return Candidates(index=np.zeros(0, np.int64), kappa=np.zeros(0), centroid=pts.mean(axis=0),
                              threshold=float("nan"))
        return seatable(pts, up, support)

    planner._rank_seatable = none_on_the_near_rock
    plan = planner.plan(xyz, ids, T_base_cam=T_BASE_CAM)
    assert plan.status == "ok" and plan.cluster == 0
    assert "curvature" in plan.message
    assert all(c.cluster == 0 for c in plan.candidates_tried)
    # with its seatable spots, the near rock is struck at one of them
    plain = SamplingPlanner(arm).plan(xyz, ids, T_base_cam=T_BASE_CAM)
    assert plain.status == "ok" and plain.cluster == 0 and "curvature" not in plain.message


def test_relaxed_search_strikes_the_rock_not_the_soil_grown_into_its_cluster(arm):
    # One cluster: a boulder and the flat soil apron that grew into it (as on a noisy map). Nothing passes
    # the (here impossibly tight) normal gate, so the gates are relaxed; the least violating footprint of
    # the whole cluster would be the apron's flat soil, the seatable policy strikes the rock's upper half.
    rng = np.random.default_rng(7)
    rock = _boulder(rng, np.array([0.55, 0.05, -0.02]), 0.10, n=12000, noise=0.002)
    r = np.sqrt(rng.uniform(0.11**2, 0.22**2, 6000))
    a = rng.uniform(0, 2 * np.pi, 6000)
    apron_base = np.column_stack([0.55 + r * np.cos(a), 0.05 + r * np.sin(a), rng.normal(-0.05, 0.002, 6000)])
    apron = transform_points(invert(T_BASE_CAM), apron_base)
    xyz = np.vstack([rock, apron])
    ids = np.zeros(len(xyz), int)
    strict = SamplingPlanner(arm, max_normal_uncertainty=0.001, max_footprint_bend=None)
    plan = strict.plan(xyz, ids, T_base_cam=T_BASE_CAM)
    assert plan.status == "ok" and "relaxed" in plan.message
    struck = transform_points(T_BASE_CAM, xyz[plan.index])
    assert struck[2] > -0.05 + 0.04, struck        # on the boulder, well above the apron


def test_a_rock_is_struck_before_a_nearer_soil_patch_taken_for_rock(arm):
    # The segmenter's false rock at close range is a patch of soil (1-3 cm of relief about its plane), often
    # nearer the arm than the rock; the planner tries bodies (relief >= min_relief) first.
    from rocksight.sampling.planner import cluster_relief

    rng = np.random.default_rng(3)
    rock = _boulder(rng, np.array([0.62, 0.0, 0.0]), 0.10, n=15000)
    uv = rng.uniform(-0.12, 0.12, (15000, 2))
    patch_base = np.column_stack([0.40 + uv[:, 0], 0.25 + uv[:, 1],
                                  -0.08 + 0.006 * np.sin(40 * uv[:, 0]) + rng.normal(0, 0.001, len(uv))])
    patch = transform_points(invert(T_BASE_CAM), patch_base)
    assert cluster_relief(patch) < 0.03
    assert cluster_relief(rock) > 0.05
    xyz = np.vstack([patch, rock])
    ids = np.concatenate([np.zeros(len(patch), int), np.ones(len(rock), int)])
    centre, _ = arm.work_radius
    d = [np.linalg.norm(transform_points(T_BASE_CAM, xyz[ids == k].mean(axis=0)) - centre) for k in (0, 1)]
    assert d[0] < d[1]  # the patch is the nearer cluster
    plan = SamplingPlanner(arm).plan(xyz, ids, T_base_cam=T_BASE_CAM)
    assert plan.status == "ok" and plan.cluster == 1
    # Without the preference (min_relief 0) the nearer patch is struck, as before.
    assert SamplingPlanner(arm, min_relief=0.0).plan(xyz, ids, T_base_cam=T_BASE_CAM).cluster == 0
    # The patch alone is still struck: the order prefers, it does not drop.
    alone = SamplingPlanner(arm).plan(patch, np.zeros(len(patch), int), T_base_cam=T_BASE_CAM)
    assert alone.status == "ok" and alone.cluster == 0


def _rock_and_apron(seed=7, rock_noise=0.004):
    """One cluster: a noisy boulder (its footprint normals fail the 1 deg gate) and a clean, flat soil apron
    that grew into it (it passes every gate), as in a sparse close-range scan."""
    rng = np.random.default_rng(seed)
    rock = _boulder(rng, np.array([0.55, 0.05, -0.02]), 0.10, n=6000, noise=rock_noise)
    r = np.sqrt(rng.uniform(0.11**2, 0.22**2, 8000))
    a = rng.uniform(0, 2 * np.pi, 8000)
    apron_base = np.column_stack([0.55 + r * np.cos(a), 0.05 + r * np.sin(a), rng.normal(-0.05, 0.0002, 8000)])
    xyz = np.vstack([rock, transform_points(invert(T_BASE_CAM), apron_base)])
    return xyz, np.zeros(len(xyz), int), len(rock)


def test_a_seat_next_to_a_candidate_is_on_the_upper_part_of_a_cluster_grown_into_the_soil(arm):
    # Every footprint on the rock fails the normal gate; the curvature candidates at the rock's foot have
    # seats on the flat apron that pass. Seats are taken on the cluster's upper part only, as the seatable
    # spots are, so the relaxed search strikes the rock instead of a gated seat on the soil.
    xyz, ids, n_rock = _rock_and_apron()
    plan = SamplingPlanner(arm).plan(xyz, ids, T_base_cam=T_BASE_CAM)
    assert plan.status == "ok"
    assert plan.index < n_rock, plan.message          # on the boulder
    struck = transform_points(T_BASE_CAM, xyz[plan.index])
    assert struck[2] > -0.05 + 0.04, struck
