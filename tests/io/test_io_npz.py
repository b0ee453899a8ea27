"""NPZ reading and writing."""

from __future__ import annotations

import numpy as np
import pytest

from rocksight.cloud import ColoredCloud
from rocksight.errors import InputError
from rocksight.io import read_cloud, write_cloud


@pytest.mark.parametrize("compress", [False, True])
def test_round_trip_is_exact_including_large_coordinates_and_nan(tmp_path, make_cloud, compress):
    cloud = make_cloud(offset=(600_000.123456789, 5_000_000.987654321, 0.0))
    xyz = cloud.xyz.copy()
    xyz[4] = np.nan
    extra = {"feat": np.arange(1000.0).reshape(500, 2), "file": np.ones(500)}
    cloud = ColoredCloud(xyz, cloud.rgb, cloud.normals, {**cloud.attributes, **extra})
    path = tmp_path / "cloud.npz"
    write_cloud(path, cloud, compress=compress)
    back = read_cloud(path)
    np.testing.assert_array_equal(back.xyz, cloud.xyz)  # bit-exact float64, NaN in place
    np.testing.assert_array_equal(back.rgb, cloud.rgb)
    np.testing.assert_array_equal(back.normals, cloud.normals)
    assert list(back.attributes) == ["label", "cluster", "roughness", "feat", "file"]
    for name, values in cloud.attributes.items():
        assert back.attributes[name].dtype == values.dtype
        np.testing.assert_array_equal(back.attributes[name], values)


def test_foreign_npz_float_colour_rgba_and_metadata_arrays(tmp_path):
    n = 4
    np.savez(
        tmp_path / "f.npz",
        xyz=np.arange(12, dtype=np.float32).reshape(n, 3),
        rgb=np.array([[0.0, 0.5, 1.0, 1.0]] * n),  # 0-1 floats with alpha
        intensity=np.arange(n, dtype=np.uint16),
        frame_id=np.array(7),  # scalar metadata: ignored
        K=np.eye(3),  # 3 rows but the cloud has 4 points: ignored
    )
    back = read_cloud(tmp_path / "f.npz")
    assert back.xyz.dtype == np.float64
    np.testing.assert_array_equal(back.rgb, [[0, 128, 255]] * n)
    assert list(back.attributes) == ["intensity"]


def test_colourless_npz(tmp_path):
    np.savez(tmp_path / "g.npz", xyz=np.ones((3, 3)))
    back = read_cloud(tmp_path / "g.npz")
    assert back.rgb is None and back.normals is None and back.attributes == {}


@pytest.mark.parametrize(
    ("arrays", "message"),
    [
        ({"points": np.ones((3, 3))}, r"no 'xyz' array \(arrays: points\)"),
        ({"xyz": np.ones((3, 2))}, r"'xyz' must be a numeric \(N, 3\) array"),
        ({"xyz": np.ones((3, 3)), "rgb": np.ones((2, 3))}, r"'rgb' must be a numeric \(3, 3\) array"),
        ({"xyz": np.ones((3, 3)), "normals": np.ones(3)}, r"'normals' must be a numeric \(3, 3\) array"),
        ({"xyz": np.empty((0, 3))}, "contains no points"),
        ({"xyz": np.full((5, 3), np.inf)}, "all 5 points have non-finite coordinates"),
        ({"xyz": np.array([[1, 2, 3]], dtype=object)}, "cannot read NPZ file"),
    ],
)
def test_bad_npz(tmp_path, arrays, message):
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    with pytest.raises(InputError, match=message):
        read_cloud(path)


def test_garbage_npz(tmp_path):
    (tmp_path / "bad.npz").write_bytes(b"PK\x03\x04" + bytes(100))
    with pytest.raises(InputError, match=r"bad\.npz: cannot read NPZ file"):
        read_cloud(tmp_path / "bad.npz")
    (tmp_path / "bad.npz").write_bytes(b"\x00garbage" * 20)
    with pytest.raises(InputError, match=r"bad\.npz: not an NPZ file \(not a zip archive\)"):
        read_cloud(tmp_path / "bad.npz")
