"""LAS/LAZ reading and writing: precision with large offsets, colour depth, dimensions."""

from __future__ import annotations

import laspy
import numpy as np
import pytest

from rocksight.cloud import ColoredCloud
from rocksight.errors import InputError
from rocksight.io import read_cloud, write_cloud


@pytest.mark.parametrize("ext", [".las", ".laz"])
def test_round_trip_with_state_plane_coordinates(tmp_path, make_cloud, ext):
    cloud = make_cloud(n=2000, offset=(636_000.123456, 849_000.654321, 412.5))
    cloud = cloud.with_attributes(
        intensity=np.arange(2000, dtype=np.uint16),
        classification=(np.arange(2000) % 7).astype(np.uint8),
    )
    path = tmp_path / f"cloud{ext}"
    write_cloud(path, cloud)
    with laspy.open(path) as f:
        assert f.header.are_points_compressed == (ext == ".laz")
        assert f.header.point_format.id == 7
    back = read_cloud(path)
    assert back.xyz.dtype == np.float64
    assert np.abs(back.xyz - cloud.xyz).max() <= 1e-6
    np.testing.assert_array_equal(back.rgb, cloud.rgb)
    assert np.abs(back.normals - cloud.normals).max() < 1e-7  # extra dims nx ny nz (float32)
    np.testing.assert_array_equal(back.attributes["intensity"], cloud.attributes["intensity"])
    np.testing.assert_array_equal(back.attributes["classification"], cloud.attributes["classification"])
    # rocksight attributes without a LAS dimension travel as extra bytes with their dtype
    for name in ("label", "cluster", "roughness"):
        assert back.attributes[name].dtype == cloud.attributes[name].dtype
        np.testing.assert_array_equal(back.attributes[name], cloud.attributes[name])


def test_colour_is_written_16_bit_and_colourless_uses_format_6(tmp_path, make_cloud):
    cloud = make_cloud(n=50)
    write_cloud(tmp_path / "c.las", cloud)
    las = laspy.read(tmp_path / "c.las")
    np.testing.assert_array_equal(np.asarray(las.red), cloud.rgb[:, 0].astype(np.uint16) * 257)
    grey = make_cloud(n=50, color=False, normals=False)
    write_cloud(tmp_path / "g.las", grey)
    assert laspy.read(tmp_path / "g.las").header.point_format.id == 6
    back = read_cloud(tmp_path / "g.las")
    assert back.rgb is None and back.normals is None
    # standard dimensions that were never set (all zero) are not turned into attributes
    assert list(back.attributes) == ["label", "cluster", "roughness"]


def _las_with_colour(path, red, green, blue, point_format=3):
    header = laspy.LasHeader(point_format=point_format, version="1.2")
    header.scales = [0.01, 0.01, 0.01]
    header.offsets = [500_000.0, 4_000_000.0, 0.0]
    las = laspy.LasData(header)
    n = len(red)
    las.x = 500_000.0 + np.arange(n)
    las.y = 4_000_000.0 + np.arange(n) * 0.01
    las.z = np.full(n, 12.34)
    las.red, las.green, las.blue = red, green, blue
    las.write(path)


def test_16_bit_colour_is_scaled_and_8_bit_in_16_bit_fields_is_detected(tmp_path):
    _las_with_colour(tmp_path / "c16.las", [0, 65535, 257 * 100], [257, 32896, 0], [65535, 0, 514])
    np.testing.assert_array_equal(read_cloud(tmp_path / "c16.las").rgb, [[0, 1, 255], [255, 128, 0], [100, 0, 2]])
    _las_with_colour(tmp_path / "c8.las", [0, 255, 100], [1, 128, 0], [255, 0, 2])
    back = read_cloud(tmp_path / "c8.las")
    np.testing.assert_array_equal(back.rgb, [[0, 1, 255], [255, 128, 0], [100, 0, 2]])
    # coordinates are the exact float64 of X * scale + offset
    np.testing.assert_array_equal(back.xyz[:, 1], 4_000_000.0 + np.array([0, 1, 2]) * 0.01)
    _las_with_colour(tmp_path / "c0.las", [0, 0], [0, 0], [0, 0])
    assert read_cloud(tmp_path / "c0.las").rgb is None


def test_extra_bytes_dimensions_are_read_as_attributes(tmp_path):
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.add_extra_dims([laspy.ExtraBytesParams("reflectance", np.float32), laspy.ExtraBytesParams("ring", np.uint8)])
    las = laspy.LasData(header)
    las.x, las.y, las.z = np.arange(4.0), np.zeros(4), np.ones(4)
    las.reflectance = np.array([0.1, 0.2, 0.3, 0.4], np.float32)
    las.ring = np.array([0, 0, 0, 0], np.uint8)  # all zero, still kept: extra dims always are
    las.write(tmp_path / "extra.las")
    back = read_cloud(tmp_path / "extra.las")
    assert list(back.attributes) == ["reflectance", "ring"]
    np.testing.assert_array_equal(back.attributes["reflectance"], np.array([0.1, 0.2, 0.3, 0.4], np.float32))


def test_wide_cloud_uses_a_coarser_scale(tmp_path):
    xyz = np.array([[0.0, 0.0, 0.0], [10_000.0, 1.0, 1.0], [5_000.123456, 0.5, 0.25]])
    write_cloud(tmp_path / "wide.las", ColoredCloud(xyz))
    header = laspy.read(tmp_path / "wide.las").header
    assert header.scales[0] == pytest.approx(1e-5) and header.scales[1] == pytest.approx(1e-6)
    assert np.abs(read_cloud(tmp_path / "wide.las").xyz - xyz).max() <= 5e-6


def test_non_finite_points_cannot_be_written_to_las(tmp_path, cloud):
    xyz = cloud.xyz.copy()
    xyz[5] = np.nan
    with pytest.raises(InputError, match=r"bad\.las: LAS cannot store non-finite coordinates \(1 of 500 points\)"):
        write_cloud(tmp_path / "bad.las", ColoredCloud(xyz))
    assert list(tmp_path.iterdir()) == []


def test_attribute_out_of_range_for_its_standard_dimension(tmp_path, cloud):
    bad = cloud.with_attributes(classification=np.full(len(cloud), 300, dtype=np.int32))
    with pytest.raises(InputError, match="'classification'.*0..255"):
        write_cloud(tmp_path / "bad.las", bad)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("ext", [".las", ".laz"])
def test_corrupt_and_truncated_las(tmp_path, cloud, ext):
    path = tmp_path / f"cut{ext}"
    write_cloud(path, cloud)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    expected = (
        "truncated LAS file: header declares 500 points, the file holds 2[0-9][0-9]"
        if ext == ".las"
        else "corrupt or truncated LAS/LAZ data"
    )
    with pytest.raises(InputError, match=rf"cut\{ext}: {expected}") as info:
        read_cloud(path)
    assert "\n" not in str(info.value)
    path.write_bytes(b"LASF" + bytes(300))
    with pytest.raises(InputError, match="not a valid LAS/LAZ file"):
        read_cloud(path)
    path.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(InputError, match="not a valid LAS/LAZ file: Invalid file signature"):
        read_cloud(path)
