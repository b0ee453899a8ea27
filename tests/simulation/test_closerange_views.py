"""Close-range camera-frame views with the hand-eye (issue 9): geometry, frames, sensors, files."""

import numpy as np
import pytest

from rocksight.simulation.closerange import StereoModel, simulate_camera_view, write_camera_view

UP = np.array([0.0, 0.0, 1.0])


@pytest.fixture(scope="module", params=["rgbd", "stereo", "lidar"])
def view(request):
    return simulate_camera_view(np.random.default_rng(5), kind=request.param)


def test_rock_distance_and_tilt(view):
    # the ray from the camera to the rock's centre meets the rock 0.6-0.8 m away
    centre = view.rock.bounds.mean(axis=0)
    hit, face = view.cast((centre / np.linalg.norm(centre))[None, :])
    assert face[0] >= 0 and view.face_class[face[0]] in (1, 5)  # rock (or a pebble in front of it)
    near = view.rock.ray.intersects_location(np.zeros((1, 3)), (centre / np.linalg.norm(centre))[None, :],
                                             multiple_hits=False)[0]
    assert 0.6 - 1e-6 <= np.linalg.norm(near[0]) <= 0.8 + 1e-6
    assert 0.2 <= view.info["rock_size_m"] <= 0.6
    # the optical axis (camera +z) points 35-65 deg below the horizon, in the world and via the hand-eye
    axis_world = view.T_world_cam[:3, 2]
    tilt = np.degrees(np.arcsin(-axis_world[2]))
    assert 35 <= tilt <= 65 and tilt == pytest.approx(view.info["tilt_deg"], abs=1e-6)
    axis_base = view.T_base_cam[:3, 2]
    assert np.degrees(np.arcsin(-axis_base[2])) == pytest.approx(tilt, abs=1e-6)


def test_hand_eye_maps_the_true_up(view):
    up_from_hand_eye = view.T_base_cam[:3, :3].T @ UP  # base +z is up: the arm base is level
    np.testing.assert_allclose(up_from_hand_eye, view.up_cam, atol=1e-12)
    # and it is the soil's normal seen in the cloud (optical frame: up is not +z, nor -y exactly)
    soil = view.cloud.xyz[view.semantic == 0]
    soil = soil[np.linalg.norm(soil, axis=1) < 1.2]
    c = soil - soil.mean(axis=0)
    normal = np.linalg.svd(c, full_matrices=False)[2][-1]
    angle = np.degrees(np.arccos(abs(normal @ view.up_cam)))
    assert angle < 5
    assert abs(view.up_cam[2]) > 0.5  # the camera looks down: up has a large -z component
    assert view.up_cam[2] < 0 and view.up_cam[1] < 0


def test_points_in_optical_frame_with_truth(view):
    xyz = view.cloud.xyz
    assert (xyz[:, 2] > 0).all()  # in front of the camera
    label = view.cloud.attributes["label"]
    np.testing.assert_array_equal(label, view.semantic == 1)
    assert (view.semantic == 5).sum() > 50  # pebbles and small stones round the rock
    err = np.linalg.norm(xyz - view.true_points, axis=1)
    assert np.median(err[label == 1]) < 0.004  # mm-level noise on the rock
    # pebbles touch the rock in places (the rock grows together with them)
    from scipy.spatial import cKDTree

    d = cKDTree(view.true_points[label == 1]).query(view.true_points[view.semantic == 5])[0]
    assert (d < 0.015).sum() > 0  # within about one sparse-LiDAR spacing
    if view.kind == "lidar":
        assert 200 <= label.sum() <= 6000
    else:
        assert 0.02 < view.info["rock_share_of_rays"] < 0.4


def test_stereo_depth_is_disparity_quantised():
    view = simulate_camera_view(np.random.default_rng(2), kind="stereo")
    st = StereoModel()
    z = view.cloud.xyz[:, 2]
    steps = st.f_full * st.baseline / z * st.subpixel
    frac = np.abs(steps - np.round(steps))
    assert np.mean(frac < 1e-6) > 0.9  # all but the smeared edge pixels sit on disparity steps
    # depth noise grows with range (z^2 law): far half noisier than near half
    err = np.abs(np.linalg.norm(view.cloud.xyz, axis=1) - np.linalg.norm(view.true_points, axis=1))
    near = z < np.quantile(z, 0.3)
    far = z > np.quantile(z, 0.7)
    assert np.median(err[far]) > 1.5 * np.median(err[near])


def test_same_seed_same_view_and_write_round_trip(tmp_path):
    from rocksight.geometry.transforms import read_transform
    from rocksight.io import read_cloud

    a = simulate_camera_view(np.random.default_rng(9), kind="lidar")
    b = simulate_camera_view(np.random.default_rng(9), kind="lidar")
    np.testing.assert_array_equal(a.cloud.xyz, b.cloud.xyz)
    paths = write_camera_view(a, tmp_path / "v")
    back = read_cloud(paths["cloud"])
    np.testing.assert_allclose(back.xyz, a.cloud.xyz, atol=1e-6)
    np.testing.assert_allclose(read_transform(paths["hand_eye"]), a.T_base_cam, atol=1e-9)
    truth = np.load(paths["truth"])
    np.testing.assert_array_equal(truth["label"], a.cloud.attributes["label"])


def test_cli_writes_a_closerange_view(tmp_path, capsys):
    from rocksight.cli import main

    code = main(["simulate", "scene", "--preset", "closerange_lidar", "--seed", "3", "-o", str(tmp_path / "v")])
    assert code == 0
    assert {p.name for p in (tmp_path / "v").iterdir()} == {"cloud.ply", "truth.npz", "T_base_cam.txt", "view.json"}
    capsys.readouterr()
    code = main(["simulate", "scene", "--preset", "closerange_sonar", "-o", str(tmp_path / "w")])
    err = capsys.readouterr().err
    assert code == 2 and "unknown preset" in err and "closerange_rgbd" in err


def test_grain_roughness_roughens_the_rock_at_the_mesh_scale():
    smooth = simulate_camera_view(np.random.default_rng(4), kind="lidar", grain_roughness=0.0)
    rough = simulate_camera_view(np.random.default_rng(4), kind="lidar", grain_roughness=0.001)
    assert smooth.info["grain_roughness_m"] == 0.0 and rough.info["grain_roughness_m"] == 0.001
    turn = [float(np.median(v.rock.face_adjacency_angles)) for v in (smooth, rough)]
    assert turn[1] > 2 * turn[0]  # neighbouring facets turn more: relief at the 4-8 mm scale
    # the same view otherwise: the extents agree within the relief
    np.testing.assert_allclose(smooth.rock.extents, rough.rock.extents, atol=0.01)


def test_ring_lidar_draws_rings_across_the_view_of_the_same_scene():
    rings = simulate_camera_view(np.random.default_rng(6), kind="lidar_rings")
    rosette = simulate_camera_view(np.random.default_rng(6), kind="lidar")
    # the scene and the pose come before the sensor's draws: the same for both kinds
    np.testing.assert_array_equal(rings.rock.vertices, rosette.rock.vertices)
    np.testing.assert_array_equal(rings.T_base_cam, rosette.T_base_cam)
    info = rings.info["ring_lidar"]
    assert info["rings"] in (16, 32) and 0.003 <= info["sigma_m"] <= 0.010
    # every point lies on one of the rings: its elevation seen from the LiDAR (above the camera) is a ring's
    p = rings.true_points - np.array([0.0, -info["offset_m"], 0.0])
    elev = np.degrees(np.arcsin(-p[:, 1] / np.linalg.norm(p, axis=1)))
    step = info["ring_step_deg"]
    lines = np.unique(np.round((elev - elev.min()) / step))
    assert len(lines) <= info["rings"]
    # the aperture spreads each beam by a few mm only: elevations within 0.15 steps of a ring
    frac = (elev - elev.min()) / step
    assert np.percentile(np.abs(frac - np.round(frac)), 95) < 0.15
    # range noise: measured points off the true surface by the drawn sigma (plus ring bias, 1 mm units)
    err = np.linalg.norm(rings.cloud.xyz - rings.true_points, axis=1)
    assert 0.5 * info["sigma_m"] < np.median(err) < 2.0 * info["sigma_m"] + 0.003
    # points only inside the camera's image, rock on it
    assert np.all(rings.cloud.xyz[:, 2] > 0) and rings.info["n_rock_points"] > 100


def test_footprint_truths_agree_on_a_flat_face_and_follow_a_sphere():
    """The three truths of a footprint's normal (mean normal, least-squares plane, a rigid disc's seat) on surfaces
    whose normal is known: a box's flat face (all three are the face's normal), its rim (the seat is the top's),
    and a sphere (the radius)."""
    import trimesh

    from rocksight.simulation.closerange import CloseRangeView

    def truths(mesh, point, radius):
        v = CloseRangeView(None, None, mesh, mesh, None, np.eye(4), None)
        return [v.truth_normal(point, radius), v.truth_plane_normal(point, radius), v.truth_seat_normal(point, radius)]

    box = trimesh.creation.box(extents=(0.3, 0.3, 0.3)).subdivide().subdivide()
    for n in truths(box, np.array([0.02, -0.03, 0.15]), 0.02):
        assert np.degrees(np.arccos(min(1.0, n @ UP))) < 1e-6
    # a ball over the box's rim (1 cm in from it): the disc rests on the flat top, the mean and the plane tilt
    mean, plane, seat = truths(box, np.array([0.14, -0.03, 0.15]), 0.02)
    assert np.degrees(np.arccos(min(1.0, seat @ UP))) < 1e-6
    assert np.degrees(np.arccos(mean @ UP)) > 10.0 and np.degrees(np.arccos(plane @ UP)) > 10.0
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.15)
    d = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    for n in truths(sphere, 0.15 * d, 0.02):
        assert np.degrees(np.arccos(min(1.0, n @ d))) < 1.0  # the facets' own tilts (a 0.6 cm mesh on 15 cm)
