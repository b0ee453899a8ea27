"""Where "up" comes from: camera pose > hand-eye > a gravity-aligned cloud frame > estimated."""

import numpy as np
import pytest

from rocksight.config import GravityConfig
from rocksight.geometry.transforms import look_at
from rocksight.segmentation import RockSegmenter
from rocksight.segmentation.gravity import GravityFrame

from .synthetic import field_scene


def test_each_source_and_its_precedence():
    T_base_cam = look_at([0.0, 0.0, 0.6], [0.6, 0.0, 0.0])  # camera 0.6 m up looking down 45 deg
    g = GravityFrame()
    up, source = g.resolve(T_base_cam=T_base_cam)
    # base +z in the camera frame: R^T z; the optical axis (+z cam) points 45 deg below the horizon
    assert source == "hand_eye"
    np.testing.assert_allclose(up, T_base_cam[:3, :3].T @ [0, 0, 1], atol=1e-12)
    assert up @ [0, 0, 1] == pytest.approx(np.cos(np.radians(135.0)))
    assert g.resolve(T_base_cam=T_base_cam, T_world_cam=np.eye(4)) == (pytest.approx([0, 0, 1]), "camera_pose")
    assert g.resolve() == (None, "estimated")
    up, source = g.resolve(world=True)
    assert source == "cloud_frame" and up.tolist() == [0, 0, 1]
    assert GravityFrame(cloud_frame="world").resolve()[1] == "cloud_frame"
    # a base tilted on the body: its up is the config's base_up
    tilted = GravityFrame.from_config(GravityConfig(base_up=[0.0, 0.1, 1.0]))
    np.testing.assert_allclose(tilted.resolve(T_base_cam=np.eye(4))[0], np.array([0, 0.1, 1.0]) / np.sqrt(1.01))
    with pytest.raises(ValueError):
        GravityFrame(cloud_frame="camera")


def test_segment_uses_the_given_up_and_reports_its_source():
    rng = np.random.default_rng(4)
    cloud, truth, _ = field_scene(rng, size=3.0, n_rocks=3, grass_tufts=0, trunk=False)
    est = RockSegmenter().segment(cloud)
    given = RockSegmenter().segment(cloud, up=(0, 0, 2.0), up_source="cloud_frame")
    assert est.up_source == "estimated" and given.up_source == "cloud_frame"
    np.testing.assert_allclose(given.up, [0, 0, 1])
    assert given.summary()["up_source"] == "cloud_frame" and given.thresholds["up"] == [0.0, 0.0, 1.0]
    np.testing.assert_array_equal(est.label, given.label)  # the estimate finds +z on a level field
    # told a wrong up (the field seen as a wall), the same cloud gives another answer: up is really used
    wrong = RockSegmenter().segment(cloud, up=(1.0, 0.0, 0.0))
    assert wrong.up_source == "given" and np.mean(wrong.label == est.label) < 0.99
    with pytest.raises(ValueError):
        RockSegmenter().segment(cloud, up=(0, 0, 0))


def test_estimated_up_stays_z_when_a_face_dominates_but_the_ground_shows():
    """A rock face filling most of a gravity-aligned scene: its normal dominates, the ground's still shows."""
    from rocksight.segmentation.ground import up_direction

    rng = np.random.default_rng(3)
    face = rng.normal([0.0, -1.0, 0.25], 0.15, size=(700, 3))  # a steep face seen from -y, most of the cloud
    ground = rng.normal([0.0, 0.0, 1.0], 0.08, size=(250, 3))  # the ground at its foot
    n = np.vstack([face, ground])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    m = n.T @ n / len(n)
    assert abs(np.linalg.eigh(m)[1][2, -1]) < np.cos(np.radians(45.0))  # the face is the dominant axis
    assert np.allclose(up_direction(n, centroid=np.array([0.0, 5.0, 1.0])), [0, 0, 1])
    # without the ground there is nothing horizontal: the dominant axis wins (oriented towards the origin)
    up = up_direction(n[:700], centroid=np.array([0.0, 5.0, 1.0]))
    assert up[1] < -0.9
    # an isotropic scatter (foliage) is no horizontal surface
    iso = rng.normal(size=(4000, 3))
    iso /= np.linalg.norm(iso, axis=1, keepdims=True)
    mixed = np.vstack([n[:700], iso[:300]])
    assert up_direction(mixed, centroid=np.array([0.0, 5.0, 1.0]))[1] < -0.9


def test_estimated_up_stays_z_on_a_slope_of_blocks_seen_side_on():
    """Talus: the blocks' steep faces outnumber every level normal, but the scene lies on its slope (z-up frame)."""
    from rocksight.segmentation.ground import up_direction

    rng = np.random.default_rng(5)
    slope = np.radians(16.0)
    n_pts = 4000
    u, v = rng.uniform(0.0, 9.0, n_pts), rng.uniform(0.0, 4.0, n_pts)
    # a strip of slope falling away from the sensor (z < 0 everywhere, as in a map whose origin is the robot)
    points = np.column_stack([2.0 + u, v, -0.5 - np.tan(slope) * u + rng.normal(0, 0.15, n_pts)])
    faces = rng.normal([0.93, -0.35, 0.08], 0.2, size=(n_pts, 3))  # block faces turned to the sensor
    level = rng.normal([np.sin(slope), 0.0, np.cos(slope)], 0.1, size=(n_pts, 3))
    normals = np.where((rng.uniform(size=n_pts) < 0.09)[:, None], level, faces)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    assert np.mean(np.abs(normals[:, 2]) >= np.cos(np.radians(30.0))) < 0.2  # the z-share rule does not see it
    assert up_direction(normals, centroid=points.mean(axis=0))[2] < 0.5  # from the normals alone: the faces win
    np.testing.assert_allclose(up_direction(normals, centroid=points.mean(axis=0), points=points), [0, 0, 1])
    # the same scene turned on its side about x (its sheet's thin axis near y, not z): the dominant axis decides
    R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    up = up_direction(normals @ R.T, centroid=(points @ R.T).mean(axis=0), points=points @ R.T)
    assert abs(up[2]) < 0.5


def test_an_inverted_sensor_frame_is_seen_from_below_and_a_world_frame_under_its_terrain_is_not():
    """A LiDAR mounted upside down 1 m above a field (its frame: the ground at z = +1 m, the rocks hanging below
    it): "up" is -z and the rocks are found as in the upright frame; the same field in a world frame whose origin
    lies 0.5 m under the terrain keeps +z (its rocks stand up)."""
    from rocksight.cloud import ColoredCloud
    from rocksight.evaluation.metrics import segmentation_scores

    rng = np.random.default_rng(8)
    cloud, truth, _ = field_scene(rng, size=4.0, n_rocks=4, grass_tufts=3, trunk=False)
    upright = RockSegmenter().segment(ColoredCloud(cloud.xyz - [0.0, 0.0, 1.0], cloud.rgb))
    flip = np.diag([1.0, -1.0, -1.0])  # 180 deg about x
    inverted = RockSegmenter().segment(ColoredCloud((cloud.xyz - [0.0, 0.0, 1.0]) @ flip.T, cloud.rgb))
    assert upright.up.tolist() == [0.0, 0.0, 1.0] and inverted.up.tolist() == [0.0, 0.0, -1.0]
    iou_up = segmentation_scores(upright.label, truth).rock_iou
    iou_inv = segmentation_scores(inverted.label, truth).rock_iou
    assert iou_up > 0.7 and abs(iou_inv - iou_up) < 0.02  # measured 0.999 both
    under = RockSegmenter().segment(ColoredCloud(cloud.xyz + [0.0, 0.0, 0.5], cloud.rgb))
    assert under.up.tolist() == [0.0, 0.0, 1.0]
    # there the level surfaces alone would pass for an inverted scan's: its rocks standing up decide
    from rocksight.geometry.features import covariance_features
    from rocksight.segmentation.ground import _seen_from_below

    xyz = cloud.xyz + [0.0, 0.0, 0.5]
    normals = covariance_features(xyz, 0.05).normals
    assert _seen_from_below(xyz, normals, np.array([0.0, 0.0, 1.0]), min_hanging_ratio=0.0)
    assert not _seen_from_below(xyz, normals, np.array([0.0, 0.0, 1.0]))


def test_a_known_up_in_the_clouds_own_frame_is_used(tmp_path):
    """gravity.cloud_up: a pitched sensor's frame, its up given (from its IMU); it ranks under the camera pose, the
    hand-eye and a caller's gravity-aligned world, above the config's cloud_frame and the estimate."""
    from rocksight.cli import main
    from rocksight.cloud import ColoredCloud
    from rocksight.io import write_cloud

    pitch = np.radians(30.0)
    R = np.array([[np.cos(pitch), 0.0, np.sin(pitch)], [0.0, 1.0, 0.0], [-np.sin(pitch), 0.0, np.cos(pitch)]])
    up = R @ [0.0, 0.0, 1.0]
    g = GravityFrame(cloud_up=2.0 * up, cloud_frame="world")
    np.testing.assert_allclose(g.resolve()[0], up)
    assert g.resolve()[1] == "cloud_up" and g.resolve(world=True)[1] == "cloud_frame"
    assert g.resolve(T_base_cam=np.eye(4))[1] == "hand_eye" and g.resolve(T_world_cam=np.eye(4))[1] == "camera_pose"
    assert GravityFrame().cloud_up is None and GravityFrame().resolve()[1] == "estimated"
    with pytest.raises(ValueError):
        GravityFrame(cloud_up=[0.0, 1.0])
    # through the CLI: the pitched frame segmented with its up given labels what the level frame labels
    rng = np.random.default_rng(6)
    cloud, truth, _ = field_scene(rng, size=3.0, n_rocks=3, grass_tufts=0, trunk=False)
    level = RockSegmenter().segment(cloud, up=(0, 0, 1.0))
    write_cloud(tmp_path / "pitched.ply", ColoredCloud(cloud.xyz @ R.T, cloud.rgb))
    cfg = tmp_path / "up.toml"
    cfg.write_text("[gravity]\ncloud_up = [%r, %r, %r]\n" % tuple(float(v) for v in up))
    out, summary = tmp_path / "out.ply", tmp_path / "out.json"
    assert main(["segment", str(tmp_path / "pitched.ply"), "-o", str(out), "--config", str(cfg),
                 "--summary", str(summary)]) == 0
    import json

    from rocksight.io import read_cloud

    s = json.loads(summary.read_text())
    assert s["up_source"] == "cloud_up"
    np.testing.assert_allclose(s["up"], up, atol=1e-9)
    label = np.asarray(read_cloud(out).attributes["label"])
    assert np.mean(label == level.label) >= 0.99
