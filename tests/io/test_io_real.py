"""The real sensor files in shared/data/real (skipped when the folder is absent)."""

from __future__ import annotations

import numpy as np
import pytest

from rocksight.io import read_cloud, write_cloud


def test_organised_stereo_pcd_with_nan_padding_and_rgba(real_dir):
    cloud = read_cloud(real_dir / "table_scene_mug_stereo_textured.pcd")
    assert len(cloud) == 640 * 480  # organised: every pixel kept, in row-major order
    assert int(cloud.finite.sum()) == 209_280
    assert cloud.rgb is not None and cloud.normals is None and cloud.attributes == {}
    finite = cloud.xyz[cloud.finite]
    assert 0.5 < finite[:, 2].min() and finite[:, 2].max() < 2.6  # stereo depth range, metres
    assert np.abs(finite[:, :2]).max() < 0.72
    assert cloud.rgb[cloud.finite].max() == 255 and cloud.rgb[cloud.finite].std() > 20  # real texture


def test_small_pcd_with_rgb_normals_and_curvature(real_dir):
    cloud = read_cloud(real_dir / "colored_cloud.pcd")
    assert len(cloud) == 1000 and cloud.finite.all()
    assert list(cloud.attributes) == ["curvature"]
    lengths = np.linalg.norm(cloud.normals, axis=1)
    assert np.abs(lengths - 1).max() < 1e-3
    assert cloud.rgb.min() == 4 and cloud.rgb.max() == 209
    assert cloud.attributes["curvature"].dtype == np.float32


def test_autzen_laz_state_plane_coordinates_and_colour(real_dir):
    cloud = read_cloud(real_dir / "autzen_trim.laz")
    assert len(cloud) == 110_000 and cloud.finite.all()
    lo, hi = cloud.xyz.min(axis=0), cloud.xyz.max(axis=0)
    np.testing.assert_allclose(lo, [636_001.76, 848_935.20, 406.26], atol=1e-9)
    np.testing.assert_allclose(hi, [637_179.22, 849_497.90, 520.51], atol=1e-9)
    # centimetre-quantised coordinates survive float64 exactly: value * 100 is an integer
    assert np.abs(cloud.xyz * 100 - np.rint(cloud.xyz * 100)).max() < 1e-6
    # the file stores 8-bit colour in its 16-bit fields: detected, not divided by 257
    np.testing.assert_array_equal(cloud.rgb.min(axis=0), [40, 55, 52])
    np.testing.assert_array_equal(cloud.rgb.max(axis=0), [236, 228, 219])
    assert set(np.unique(cloud.attributes["classification"])) == {1, 2}
    assert cloud.attributes["intensity"].max() == 254
    assert "edge_of_flight_line" not in cloud.attributes  # zero everywhere: not recorded


def test_simple_las(real_dir):
    cloud = read_cloud(real_dir / "simple.las")
    assert len(cloud) == 1065 and cloud.finite.all()
    assert 6.35e5 < cloud.xyz[:, 0].min() and cloud.xyz[:, 0].max() < 6.39e5
    assert cloud.rgb.max() == 249 and cloud.rgb.min() == 39
    assert {"intensity", "classification", "gps_time"} <= set(cloud.attributes)


@pytest.mark.parametrize("ext", [".ply", ".laz"])
def test_autzen_survives_a_round_trip(real_dir, tmp_path, ext):
    cloud = read_cloud(real_dir / "autzen_trim.laz")
    write_cloud(tmp_path / f"autzen{ext}", cloud)
    back = read_cloud(tmp_path / f"autzen{ext}")
    assert np.abs(back.xyz - cloud.xyz).max() < 1e-6
    np.testing.assert_array_equal(back.rgb, cloud.rgb)
    for name in ("classification", "intensity", "gps_time", "point_source_id"):
        np.testing.assert_array_equal(back.attributes[name], cloud.attributes[name])


def test_organised_pcd_survives_a_ply_round_trip_with_nan(real_dir, tmp_path):
    cloud = read_cloud(real_dir / "table_scene_mug_stereo_textured.pcd")
    write_cloud(tmp_path / "mug.ply", cloud)
    back = read_cloud(tmp_path / "mug.ply")
    np.testing.assert_array_equal(back.finite, cloud.finite)
    np.testing.assert_array_equal(back.xyz[back.finite], cloud.xyz[cloud.finite])  # float32 in, float32 out
    np.testing.assert_array_equal(back.rgb, cloud.rgb)
