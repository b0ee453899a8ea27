"""Segmentation of the mapped cloud against the same scene simulated directly (issue 8), on a 3.5 s clip."""

import numpy as np
import pytest

from rocksight.config import load_config
from rocksight.evaluation.mapped_segmentation import (
    compare_crops,
    direct_cloud,
    label_by_mesh,
)


@pytest.fixture(scope="module")
def clip():
    """The short preset cut to 3.5 s (1.5 s of walking), mapped with LiDAR+IMU+camera, and both crops scored."""
    from rocksight.mapping.pipeline import MappingPipeline
    from rocksight.simulation.sequence import SimulatedSequence
    from rocksight.simulation.sequence_spec import sequence_preset

    spec = sequence_preset("short").replace(duration=3.5)
    sequence = SimulatedSequence(spec, seed=0)
    config = load_config(None)
    mapper = MappingPipeline(sequence, config, mode="lvio")
    assert mapper.run()["status"] == "ok"
    comparison, clouds = compare_crops(sequence, mapper.cloud, mapper.trajectory, config, mode="lvio",
                                       crop_radius=2.0)
    return {"sequence": sequence, "mapper": mapper, "comparison": comparison, "clouds": clouds}


def test_mapped_crop_segments_within_three_points_of_the_direct_one(clip):
    c = clip["comparison"]
    mapped, direct = c.mapped, c.direct
    # both crops hold rock and the same place: the truth is not empty, the crops are of comparable size
    assert mapped["true_rock"] > 200 and direct["true_rock"] > 200
    assert direct["points"] == mapped["points"]          # the direct crop subsampled to the mapped count
    assert mapped["up_source"] == direct["up_source"] == "cloud_frame" and mapped["has_color"]
    # the map itself is close to the surface (median within 2 cm, the bound)
    assert c.mapping["crop_median_distance"] < 0.02 and c.mapping["ate_rmse"] < 0.01
    # issue 8: the mapped cloud's accuracy within 3 points of the directly simulated scene's
    # (measured on this clip: mapped 95.3 % / IoU 0.41, direct 90.7 % / IoU 0.22: the crop is mostly soil and hard soil)
    assert c.accuracy_gap < 3.0, c.as_dict()
    assert mapped["accuracy"] > 0.85 and direct["accuracy"] > 0.7


def test_direct_crop_is_the_sphere_and_its_truth_is_the_hit_face(clip):
    sequence = clip["sequence"]
    cloud, truth, _ = clip["clouds"]["direct"]
    final = sequence.groundtruth.interpolate(clip["mapper"].trajectory.stamps[-1])[0, :3, 3]
    # within the radius of the final body position (up to the estimate's error, mm, and the range noise)
    d = np.linalg.norm(cloud.xyz - final, axis=1)
    assert d.max() < 2.0 + 0.02 and d.max() > 1.9
    # the same truth from the nearest face: range noise moves few points across a class boundary
    scene = sequence.world.scene
    nearest, _ = label_by_mesh(cloud.xyz, np.eye(4), scene.vertices, scene.faces, scene.face_semantic, 1)
    assert np.mean(nearest == truth) > 0.97


def test_direct_cloud_is_deterministic_and_seeded(clip):
    sequence = clip["sequence"]
    centre = sequence.groundtruth.positions[-1]
    a, la = direct_cloud(sequence, centre, 1.0, n_points=20_000, seed=3)
    b, lb = direct_cloud(sequence, centre, 1.0, n_points=20_000, seed=3)
    c, _ = direct_cloud(sequence, centre, 1.0, n_points=20_000, seed=4)
    np.testing.assert_array_equal(a.xyz, b.xyz)
    np.testing.assert_array_equal(a.rgb, b.rgb)
    np.testing.assert_array_equal(la, lb)
    assert len(c) != len(a) or not np.array_equal(a.xyz, c.xyz)
