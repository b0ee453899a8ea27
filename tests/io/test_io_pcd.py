"""PCD reading and writing: the three encodings, packed colour, normals, bad files."""

from __future__ import annotations

import numpy as np
import pytest
from pypcd4 import Encoding, PointCloud

from rocksight.cloud import ColoredCloud
from rocksight.errors import InputError
from rocksight.io import read_cloud, write_cloud

ENCODINGS = {"ascii": dict(binary=False), "binary": dict(binary=True), "binary_compressed": dict(compress=True)}


@pytest.mark.parametrize("encoding", list(ENCODINGS))
def test_round_trip_every_encoding(tmp_path, cloud, encoding):
    path = tmp_path / "cloud.pcd"
    write_cloud(path, cloud, **ENCODINGS[encoding])
    assert f"DATA {encoding}" in path.read_bytes()[:400].decode("ascii", "replace")
    back = read_cloud(path)
    assert np.abs(back.xyz - cloud.xyz).max() < 1e-6
    np.testing.assert_array_equal(back.rgb, cloud.rgb)
    assert np.abs(back.normals - cloud.normals).max() < 1e-7
    assert list(back.attributes) == ["label", "cluster", "roughness"]
    for name, values in cloud.attributes.items():
        assert back.attributes[name].dtype == values.dtype
        np.testing.assert_array_equal(back.attributes[name], values)


@pytest.mark.parametrize("encoding", list(ENCODINGS))
def test_large_coordinates_nan_points_and_no_colour(tmp_path, make_cloud, encoding):
    cloud = make_cloud(offset=(600_000.0, 5_000_000.0, 0.0), color=False)
    xyz = cloud.xyz.copy()
    xyz[[0, 7]] = np.nan
    cloud = ColoredCloud(xyz, None, cloud.normals, cloud.attributes)
    path = tmp_path / "utm.pcd"
    write_cloud(path, cloud, **ENCODINGS[encoding])
    assert b"SIZE 8 8 8" in path.read_bytes()[:300]
    back = read_cloud(path)
    assert back.rgb is None
    np.testing.assert_array_equal(np.flatnonzero(~back.finite), [0, 7])
    finite = back.finite
    assert np.abs(back.xyz[finite] - cloud.xyz[finite]).max() < 1e-6


def test_packed_uint32_rgba_and_count_fields(tmp_path):
    rgba = np.array([0xFF102030, 0x80FFFFFF, 0x00000000], dtype=np.uint32)
    hist = np.arange(6, dtype=np.float32).reshape(3, 2)
    pc = PointCloud.from_points(
        [np.array([0, 1, 2], np.float32), np.zeros(3, np.float32), np.ones(3, np.float32), rgba, hist[:, 0], hist[:, 1],
         np.array([5, 6, 7], np.uint16)],
        ["x", "y", "z", "rgba", "hist", "hist2", "label"],
        [np.float32, np.float32, np.float32, np.uint32, np.float32, np.float32, np.uint16],
    )  # fmt: skip
    path = tmp_path / "rgba.pcd"
    pc.save(path, encoding=Encoding.BINARY)
    back = read_cloud(path)
    np.testing.assert_array_equal(back.rgb, [[0x10, 0x20, 0x30], [255, 255, 255], [0, 0, 0]])
    assert list(back.attributes) == ["hist", "hist2", "label"]
    assert back.attributes["label"].dtype == np.uint16

    # a COUNT 2 field comes back as one (N, 2) attribute
    text = (
        "VERSION 0.7\nFIELDS x y z fpfh\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 2\nWIDTH 2\nHEIGHT 1\n"
        "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n1 2 3 0.5 0.25\n4 5 6 1.5 2.5\n"
    )
    (tmp_path / "count.pcd").write_text(text)
    back = read_cloud(tmp_path / "count.pcd")
    np.testing.assert_array_equal(back.attributes["fpfh"], [[0.5, 0.25], [1.5, 2.5]])


def test_ascii_with_runs_of_whitespace(tmp_path):
    text = (
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
        "WIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA ascii\n"
        "1   2  3 10\n4\t5 6  11\n  7 8 9 12  \n"
    )
    (tmp_path / "ws.pcd").write_text(text)
    back = read_cloud(tmp_path / "ws.pcd")
    np.testing.assert_array_equal(back.xyz, [[1, 2, 3], [4, 5, 6], [7, 8, 9]])
    np.testing.assert_array_equal(back.attributes["intensity"], [10, 11, 12])


@pytest.mark.parametrize("encoding", ["binary", "binary_compressed"])
def test_truncated_binary_pcd(tmp_path, cloud, encoding):
    path = tmp_path / "cut.pcd"
    write_cloud(path, cloud, **ENCODINGS[encoding])
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 1000])
    expected = r"cut\.pcd: (truncated PCD file: header declares 500 points, the file holds 4\d\d|corrupt or truncated)"
    with pytest.raises(InputError, match=expected) as info:
        read_cloud(path)
    assert "\n" not in str(info.value)


def test_truncated_at_a_record_boundary_is_detected(tmp_path, make_cloud):
    cloud = make_cloud(color=False, normals=False)
    cloud = ColoredCloud(cloud.xyz)
    path = tmp_path / "cut.pcd"
    write_cloud(path, cloud)  # 3 x float32 = 12 bytes per point
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 12 * 50])
    with pytest.raises(InputError, match="header declares 500 points, the file holds 450"):
        read_cloud(path)


@pytest.mark.parametrize(
    "content",
    [b"\x00\x01garbage" * 50, b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4\nTYPE F F F\nDATA binary\n", b""],
)
def test_corrupt_pcd(tmp_path, content):
    path = tmp_path / "bad.pcd"
    path.write_bytes(content)
    with pytest.raises(InputError, match=r"bad\.pcd: ") as info:
        read_cloud(path)
    assert "\n" not in str(info.value)


def test_empty_and_all_nan_pcd(tmp_path):
    empty = PointCloud.from_points(np.empty((0, 3), np.float32), ["x", "y", "z"], [np.float32] * 3)
    empty.save(tmp_path / "empty.pcd", encoding=Encoding.BINARY)
    with pytest.raises(InputError, match="contains no points"):
        read_cloud(tmp_path / "empty.pcd")
    write_cloud(tmp_path / "nan.pcd", ColoredCloud(np.full((4, 3), np.nan)))
    with pytest.raises(InputError, match="all 4 points have non-finite coordinates"):
        read_cloud(tmp_path / "nan.pcd")
