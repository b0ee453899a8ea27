"""Text point clouds: delimiters, headers, colour scales, extra columns."""

from __future__ import annotations

import numpy as np
import pytest

from rocksight.cloud import ColoredCloud
from rocksight.errors import InputError
from rocksight.io import read_cloud, write_cloud


@pytest.mark.parametrize("ext", [".xyz", ".txt", ".xyzrgb", ".csv"])
def test_round_trip_is_exact(tmp_path, make_cloud, ext):
    cloud = make_cloud(offset=(600_000.0, 0.0, 0.0))
    xyz = cloud.xyz.copy()
    xyz[2] = np.nan
    cloud = ColoredCloud(xyz, cloud.rgb, cloud.normals, cloud.attributes)
    path = tmp_path / f"cloud{ext}"
    write_cloud(path, cloud)
    back = read_cloud(path)
    np.testing.assert_array_equal(back.xyz, cloud.xyz)
    np.testing.assert_array_equal(back.rgb, cloud.rgb)
    np.testing.assert_array_equal(back.normals, cloud.normals)
    assert list(back.attributes) == ["label", "cluster", "roughness"]
    np.testing.assert_array_equal(back.attributes["label"], cloud.attributes["label"])
    np.testing.assert_array_equal(back.attributes["cluster"], cloud.attributes["cluster"])
    # text carries no dtype: float32 values are printed with 9 digits and come back exact as float32
    np.testing.assert_array_equal(back.attributes["roughness"].astype(np.float32), cloud.attributes["roughness"])


def test_headerless_0_255_colour_whitespace(tmp_path):
    (tmp_path / "a.xyz").write_text("1.5 2 3 255 0 10\n4 5 6 128 64 32\n  7\t8 9 0 0 0 \n")
    back = read_cloud(tmp_path / "a.xyz")
    np.testing.assert_array_equal(back.xyz, [[1.5, 2, 3], [4, 5, 6], [7, 8, 9]])
    np.testing.assert_array_equal(back.rgb, [[255, 0, 10], [128, 64, 32], [0, 0, 0]])
    assert back.attributes == {}


def test_headerless_0_1_colour_comma_and_extra_columns(tmp_path):
    (tmp_path / "b.csv").write_text("0,0,0, 1.0,0.5,0.0, 7, 0.25\n1,1,1, 0.2,0.4,0.6, 8, 0.5\n")
    back = read_cloud(tmp_path / "b.csv")
    np.testing.assert_array_equal(back.rgb, [[255, 128, 0], [51, 102, 153]])
    assert list(back.attributes) == ["col6", "col7"]
    assert back.attributes["col6"].dtype == np.int32
    np.testing.assert_array_equal(back.attributes["col7"], [0.25, 0.5])


def test_headerless_columns_that_are_not_colour_become_attributes(tmp_path):
    # negative values: cannot be colour; unit vectors: normals
    (tmp_path / "n.txt").write_text("0 0 0 0 0 1 -3.5\n1 0 0 0.6 0.8 0 2.25\n")
    back = read_cloud(tmp_path / "n.txt")
    assert back.rgb is None
    np.testing.assert_array_equal(back.normals, [[0, 0, 1], [0.6, 0.8, 0]])
    np.testing.assert_array_equal(back.attributes["col6"], [-3.5, 2.25])
    (tmp_path / "rn.txt").write_text("0 0 0 10 20 30 0 -0.6 0.8\n1 0 0 40 50 60 -1 0 0\n")
    back = read_cloud(tmp_path / "rn.txt")
    np.testing.assert_array_equal(back.rgb, [[10, 20, 30], [40, 50, 60]])
    np.testing.assert_array_equal(back.normals, [[0, -0.6, 0.8], [-1, 0, 0]])
    (tmp_path / "i.txt").write_text("0 0 0 -1 37.5 2\n1 0 0 4 5 6\n")
    back = read_cloud(tmp_path / "i.txt")
    assert back.rgb is None and back.normals is None
    assert list(back.attributes) == ["col3", "col4", "col5"]


def test_named_header_in_any_order_and_cloudcompare_style(tmp_path):
    text = "scan of pit 3\nintensity Z Y X B G R label\n5 3 2 1 0 0 255 1\n6 30 20 10 0 255 0 0\n"
    (tmp_path / "h.txt").write_text(text)
    back = read_cloud(tmp_path / "h.txt")
    np.testing.assert_array_equal(back.xyz, [[1, 2, 3], [10, 20, 30]])
    np.testing.assert_array_equal(back.rgb, [[255, 0, 0], [0, 255, 0]])
    assert list(back.attributes) == ["intensity", "label"]
    (tmp_path / "cc.txt").write_text("//X,Y,Z,R,G,B,Nx,Ny,Nz,scalar_label\n1,2,3,10,20,30,0,0,1,1\n")
    back = read_cloud(tmp_path / "cc.txt")
    np.testing.assert_array_equal(back.rgb, [[10, 20, 30]])
    np.testing.assert_array_equal(back.normals, [[0, 0, 1]])
    assert list(back.attributes) == ["scalar_label"]


def test_colourless_text_and_comments(tmp_path):
    (tmp_path / "c.xyz").write_text("# exported\n1 2 3\n# a comment in the middle\n4 5 6\n")
    back = read_cloud(tmp_path / "c.xyz")
    assert back.rgb is None
    np.testing.assert_array_equal(back.xyz, [[1, 2, 3], [4, 5, 6]])


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("1 2 3\n4 5\n", "malformed text data"),
        ("1 2\n3 4\n", "needs at least 3 columns"),
        ("x y z\n", "contains no points"),
        ("nan nan nan\nnan 1 2\n", "all 2 points have non-finite coordinates"),
        ("x y z\n" + "word\n" * 300, "no numeric data line"),
    ],
)
def test_bad_text(tmp_path, content, message):
    (tmp_path / "bad.txt").write_text(content)
    with pytest.raises(InputError, match=message) as info:
        read_cloud(tmp_path / "bad.txt")
    assert "\n" not in str(info.value)


def test_binary_garbage_with_text_extension(tmp_path):
    (tmp_path / "bad.xyz").write_bytes(bytes(range(256)) * 10)
    with pytest.raises(InputError, match=r"bad\.xyz: "):
        read_cloud(tmp_path / "bad.xyz")
