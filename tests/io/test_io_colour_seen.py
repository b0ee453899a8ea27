"""The per-point colour-known mask (``colour_seen`` uchar property) survives PLY and PCD round trips."""

import numpy as np
import pytest

from rocksight.cloud import COLOUR_SEEN, ColoredCloud
from rocksight.io import read_cloud, write_cloud


@pytest.mark.parametrize("suffix", [".ply", ".pcd"])
def test_colour_seen_round_trip(tmp_path, suffix):
    rng = np.random.default_rng(5)
    n = 500
    seen = (rng.random(n) > 0.2).astype(np.uint8)
    rgb = rng.integers(0, 256, (n, 3)).astype(np.uint8)
    rgb[seen == 0] = 128  # the colourer's placeholder
    cloud = ColoredCloud(rng.normal(size=(n, 3)), rgb, attributes={COLOUR_SEEN: seen})
    path = tmp_path / f"map{suffix}"
    write_cloud(path, cloud)
    back = read_cloud(path)
    np.testing.assert_array_equal(back.attributes[COLOUR_SEEN], seen)
    np.testing.assert_array_equal(back.colour_known, seen == 1)
    np.testing.assert_array_equal(back.rgb, rgb)
    if suffix == ".ply":
        header = path.read_bytes()[:600].decode("ascii", "replace")
        assert "property uchar colour_seen" in header


def test_grey_without_the_property_is_colour(tmp_path):
    """No colour value alone means "unknown": grey 128 or black without ``colour_seen`` is known colour."""
    rgb = np.array([[128, 128, 128], [0, 0, 0], [10, 200, 30]], np.uint8)
    path = tmp_path / "plain.ply"
    write_cloud(path, ColoredCloud(np.eye(3), rgb))
    np.testing.assert_array_equal(read_cloud(path).colour_known, [True, True, True])


def test_nan_float_colour_marks_the_row_unknown(tmp_path):
    import plyfile

    v = np.zeros(3, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("red", "f4"), ("green", "f4"), ("blue", "f4")])
    v["x"] = [0, 1, 2]
    v["red"], v["green"], v["blue"] = [0.5, np.nan, 0.0], [0.25, np.nan, 0.0], [1.0, np.nan, 0.0]
    path = tmp_path / "float_colour.ply"
    plyfile.PlyData([plyfile.PlyElement.describe(v, "vertex")]).write(str(path))
    back = read_cloud(path)
    np.testing.assert_array_equal(back.colour_known, [True, False, True])  # black (row 2) is a colour
    np.testing.assert_array_equal(back.rgb[0], [128, 64, 255])
