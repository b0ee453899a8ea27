"""PLY reading and writing: round trips, property variants, precision, bad files."""

from __future__ import annotations

import numpy as np
import plyfile
import pytest

from rocksight.cloud import ColoredCloud
from rocksight.errors import InputError
from rocksight.io import read_cloud, write_cloud


def _header(path) -> str:
    data = path.read_bytes()
    return data[: data.index(b"end_header")].decode("ascii")


def _write_plyfile(path, table: np.ndarray, *, text: bool = False, byte_order: str = "<", extra=()) -> None:
    """Write a PLY with plyfile directly (independent of rocksight's writer)."""
    elements = [plyfile.PlyElement.describe(table, "vertex"), *extra]
    plyfile.PlyData(elements, text=text, byte_order=byte_order).write(str(path))


@pytest.mark.parametrize("binary", [True, False])
def test_round_trip_keeps_colour_normals_and_typed_attributes(tmp_path, cloud, binary):
    path = tmp_path / "cloud.ply"
    write_cloud(path, cloud, binary=binary)
    back = read_cloud(path)
    assert len(back) == len(cloud)
    # small coordinates are written as float32: error below float32 resolution at 5 m
    assert np.abs(back.xyz - cloud.xyz).max() < 1e-6
    np.testing.assert_array_equal(back.rgb, cloud.rgb)
    assert np.abs(back.normals - cloud.normals).max() < 1e-7
    assert list(back.attributes) == ["label", "cluster", "roughness"]
    for name, values in cloud.attributes.items():
        assert back.attributes[name].dtype == values.dtype, name
        np.testing.assert_array_equal(back.attributes[name], values)
    header = _header(path)
    assert ("format binary_little_endian" in header) == binary
    assert "property float x" in header
    assert "property uchar red" in header and "property float nx" in header
    assert "property uchar label" in header and "property int cluster" in header


@pytest.mark.parametrize("binary", [True, False])
def test_large_coordinates_are_written_as_double_and_kept_to_a_micrometre(tmp_path, make_cloud, binary):
    cloud = make_cloud(offset=(612_345.678901, 4_987_654.321098, 123.456789))
    path = tmp_path / "utm.ply"
    write_cloud(path, cloud, binary=binary)
    assert "property double x" in _header(path)
    back = read_cloud(path)
    assert np.abs(back.xyz - cloud.xyz).max() < 1e-6


def test_coordinate_type_is_decided_by_the_finite_coordinates_only():
    from rocksight.io._common import coordinate_dtype

    rng = np.random.default_rng(6)
    assert coordinate_dtype(rng.normal(size=(50, 3))) == np.float32
    assert coordinate_dtype(rng.normal(size=(50, 3)) * 3e3) == np.float64  # float32 moves them > 0.1 mm
    assert coordinate_dtype(np.array([[-1.0e4 - 1e-3, 0.0, 0.0]])) == np.float64  # |x| > 1e4 m
    assert coordinate_dtype(np.array([[np.inf, 0.5, 0.25], [np.nan, 1.0, 2.0]])) == np.float32  # non-finite ignored
    assert coordinate_dtype(np.array([[np.nan, 2e4, 0.0]])) == np.float64
    assert coordinate_dtype(np.full((2, 3), np.nan)) == np.float32


def test_float32_rounding_above_tolerance_switches_to_double(tmp_path):
    # 9000 m: |coord| < 1e4 but float32 spacing there is ~1e-3 m > 1e-4 m
    xyz = np.array([[9000.00001, 1.0, 2.0], [9000.00051, 1.5, 2.5]])
    path = tmp_path / "mid.ply"
    write_cloud(path, ColoredCloud(xyz))
    assert "property double x" in _header(path)
    assert np.abs(read_cloud(path).xyz - xyz).max() < 1e-9


def test_colourless_cloud_writes_no_colour_and_reads_rgb_none(tmp_path, make_cloud):
    cloud = make_cloud(color=False, normals=False)
    path = tmp_path / "grey.ply"
    write_cloud(path, cloud)
    assert "red" not in _header(path) and "nx" not in _header(path)
    back = read_cloud(path)
    assert back.rgb is None and back.normals is None
    np.testing.assert_array_equal(back.attributes["cluster"], cloud.attributes["cluster"])


@pytest.mark.parametrize("binary", [True, False])
def test_non_finite_points_are_kept_in_place(tmp_path, cloud, binary):
    xyz = cloud.xyz.copy()
    xyz[[3, 10, 11]] = np.nan
    xyz[20, 1] = np.inf
    nan_cloud = ColoredCloud(xyz, cloud.rgb, cloud.normals, cloud.attributes)
    path = tmp_path / "nan.ply"
    write_cloud(path, nan_cloud, binary=binary)
    back = read_cloud(path)
    assert len(back) == len(cloud)
    np.testing.assert_array_equal(np.flatnonzero(~back.finite), [3, 10, 11, 20])
    assert np.isinf(back.xyz[20, 1])
    np.testing.assert_array_equal(back.rgb, cloud.rgb)


def test_binary_writer_writes_plyfiles_bytes_without_importing_it(tmp_path):
    import subprocess
    import sys

    from rocksight.io.ply import write_ply

    n = 7
    rng = np.random.default_rng(4)
    cloud = ColoredCloud(rng.normal(size=(n, 3)) * 1e5, rng.integers(0, 256, (n, 3)).astype(np.uint8),
                         rng.normal(size=(n, 3)),
                         attributes={"i8": np.arange(n, dtype=np.int8) - 3, "u2": np.arange(n, dtype=np.uint16),
                                     "i2": -np.arange(n, dtype=np.int16), "u4": np.arange(n, dtype=np.uint32),
                                     "f4": np.linspace(0, 1, n, dtype=np.float32), "label": np.ones(n, np.uint8)})
    types = {"char": "i1", "uchar": "u1", "short": "<i2", "ushort": "<u2", "int": "<i4", "uint": "<u4",
             "float": "<f4", "double": "<f8"}
    for case in (cloud, ColoredCloud(cloud.xyz[:0])):  # every property type (double coordinates); no points
        ours, theirs = tmp_path / "ours.ply", tmp_path / "theirs.ply"
        write_ply(ours, case)
        header = _header(ours)
        dtype = [(line.split()[2], types[line.split()[1]]) for line in header.splitlines() if line.startswith("property")]
        table = np.frombuffer(ours.read_bytes()[len(header) + len("end_header\n"):], dtype=dtype)
        plyfile.PlyData([plyfile.PlyElement.describe(table, "vertex")], byte_order="<",
                        comments=["written by rocksight"]).write(str(theirs))
        assert ours.read_bytes() == theirs.read_bytes()
        if len(case):  # large coordinates: doubles
            assert "property double x" in header and "property char i8" in header
    code = "import sys, rocksight.pipeline, rocksight.io.ply, rocksight.cli.direct; print('plyfile' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"


def test_wide_integers_bool_and_matrix_attributes_are_narrowed(tmp_path):
    n = 6
    cloud = ColoredCloud(
        np.arange(n * 3, dtype=float).reshape(n, 3),
        attributes={
            "ids": np.arange(n, dtype=np.int64) - 2,  # fits int32
            "big": np.arange(n, dtype=np.uint64) + 3_000_000_000,  # fits uint32 only
            "huge": np.arange(n, dtype=np.int64) + 2**40,  # fits neither: double
            "flag": np.array([True, False] * 3),
            "feat": np.arange(n * 2, dtype=np.float32).reshape(n, 2),
            "half": np.linspace(0, 1, n).astype(np.float16),
        },
    )
    path = tmp_path / "types.ply"
    write_cloud(path, cloud)
    header = _header(path)
    for line in (
        "property int ids",
        "property uint big",
        "property double huge",
        "property uchar flag",
        "property float feat_0",
        "property float feat_1",
        "property float half",
    ):
        assert line in header, line
    back = read_cloud(path).attributes
    assert list(back) == ["ids", "big", "huge", "flag", "feat_0", "feat_1", "half"]
    np.testing.assert_array_equal(back["ids"], np.arange(n) - 2)
    np.testing.assert_array_equal(back["big"], np.arange(n) + 3_000_000_000)
    np.testing.assert_array_equal(back["huge"], np.arange(n) + 2.0**40)
    np.testing.assert_array_equal(back["flag"], [1, 0, 1, 0, 1, 0])
    np.testing.assert_array_equal(back["feat_1"], np.arange(n * 2)[1::2])


def test_attribute_named_like_a_core_property_is_refused(tmp_path, cloud):
    bad = cloud.with_attributes(red=np.zeros(len(cloud)))
    with pytest.raises(InputError, match="'red'"):
        write_cloud(tmp_path / "bad.ply", bad)
    assert list(tmp_path.iterdir()) == []


def test_string_attribute_is_refused_with_its_name(tmp_path, cloud):
    bad = cloud.with_attributes(name=np.array(["a"] * len(cloud)))
    with pytest.raises(InputError, match="'name'.*PLY"):
        write_cloud(tmp_path / "bad.ply", bad)


# --- reading files written by other tools -------------------------------------------------------


def _table(n, spec):
    table = np.empty(n, dtype=spec)
    return table


@pytest.mark.parametrize(
    "names", [("red", "green", "blue"), ("r", "g", "b"), ("diffuse_red", "diffuse_green", "diffuse_blue")]
)
def test_colour_property_names(tmp_path, names):
    t = _table(3, [("x", "f4"), ("y", "f4"), ("z", "f4")] + [(c, "u1") for c in names])
    t["x"], t["y"], t["z"] = [0, 1, 2], [0, 0, 0], [1, 1, 1]
    for j, c in enumerate(names):
        t[c] = [10 + j, 100 + j, 250 + j]
    _write_plyfile(tmp_path / "c.ply", t)
    back = read_cloud(tmp_path / "c.ply")
    np.testing.assert_array_equal(back.rgb, [[10, 11, 12], [100, 101, 102], [250, 251, 252]])
    assert back.attributes == {}


def test_ushort_and_float_colours_are_scaled_to_8_bit(tmp_path):
    t16 = _table(3, [("x", "f4"), ("y", "f4"), ("z", "f4"), ("red", "u2"), ("green", "u2"), ("blue", "u2")])
    t16["x"] = t16["y"] = t16["z"] = [0, 1, 2]
    t16["red"], t16["green"], t16["blue"] = [0, 257 * 128, 65535], [257, 514, 771], [65535, 0, 257 * 200]
    _write_plyfile(tmp_path / "u16.ply", t16)
    np.testing.assert_array_equal(read_cloud(tmp_path / "u16.ply").rgb, [[0, 1, 255], [128, 2, 0], [255, 3, 200]])

    # 8-bit values stored in ushort fields are taken as they are
    t16["red"], t16["green"], t16["blue"] = [0, 128, 255], [1, 2, 3], [255, 0, 200]
    _write_plyfile(tmp_path / "u8in16.ply", t16)
    np.testing.assert_array_equal(read_cloud(tmp_path / "u8in16.ply").rgb, [[0, 1, 255], [128, 2, 0], [255, 3, 200]])

    tf = _table(3, [("x", "f4"), ("y", "f4"), ("z", "f4"), ("red", "f4"), ("green", "f4"), ("blue", "f4")])
    tf["x"] = tf["y"] = tf["z"] = [0, 1, 2]
    tf["red"], tf["green"], tf["blue"] = [0.0, 0.5, 1.0], [np.nan, 0.2, 1.5], [-0.1, 1.0, 0.0]
    _write_plyfile(tmp_path / "f.ply", tf)
    # max 1.5 > 1: values are taken as 0-255 floats (rounded, clipped; NaN -> 0)
    np.testing.assert_array_equal(read_cloud(tmp_path / "f.ply").rgb, [[0, 0, 0], [0, 0, 1], [1, 2, 0]])
    tf["green"] = [np.nan, 0.2, 1.0]
    _write_plyfile(tmp_path / "f01.ply", tf)
    # max <= 1: 0-1 colour scaled by 255, negative clipped
    np.testing.assert_array_equal(read_cloud(tmp_path / "f01.ply").rgb, [[0, 0, 0], [128, 51, 255], [255, 255, 0]])


def test_all_nan_colour_is_treated_as_missing(tmp_path):
    t = _table(2, [("x", "f4"), ("y", "f4"), ("z", "f4"), ("red", "f4"), ("green", "f4"), ("blue", "f4")])
    t["x"] = t["y"] = t["z"] = [0, 1]
    t["red"] = t["green"] = t["blue"] = np.nan
    _write_plyfile(tmp_path / "nancol.ply", t)
    assert read_cloud(tmp_path / "nancol.ply").rgb is None


def test_double_coordinates_big_endian_and_every_extra_property_kept(tmp_path):
    spec = [("x", "f8"), ("y", "f8"), ("z", "f8"), ("nx", "f4"), ("ny", "f4"), ("nz", "f4"),
            ("alpha", "u1"), ("intensity", "u2"), ("t", "f8"), ("ring", "i2"), ("seg", "i1")]  # fmt: skip
    t = _table(4, spec)
    t["x"], t["y"], t["z"] = [600000.000001, 600000.5, 1, 2], [5e6, 5e6 + 1e-6, 3, 4], [0, 1, 2, 3]
    t["nx"], t["ny"], t["nz"] = 0, 0, 1
    t["alpha"], t["intensity"], t["t"], t["ring"], t["seg"] = 255, [1, 2, 60000, 4], 1.5e9, [-3, 0, 3, 31000], -1
    _write_plyfile(tmp_path / "be.ply", t, byte_order=">")
    back = read_cloud(tmp_path / "be.ply")
    np.testing.assert_array_equal(back.xyz[:, 0], t["x"])
    np.testing.assert_array_equal(back.xyz[:, 1], t["y"])
    np.testing.assert_array_equal(back.normals, [[0, 0, 1]] * 4)
    assert back.rgb is None
    assert list(back.attributes) == ["alpha", "intensity", "t", "ring", "seg"]
    assert back.attributes["intensity"].dtype == np.uint16 and back.attributes["intensity"].dtype.isnative
    np.testing.assert_array_equal(back.attributes["ring"], [-3, 0, 3, 31000])


@pytest.mark.parametrize("text", [False, True])
def test_mesh_faces_are_ignored(tmp_path, text):
    t = _table(4, [("x", "f4"), ("y", "f4"), ("z", "f4"), ("label", "u1")])
    t["x"], t["y"], t["z"], t["label"] = [0, 1, 0, 1], [0, 0, 1, 1], [0, 0, 0, 1], [0, 1, 1, 0]
    faces = np.array([([0, 1, 2], 7), ([1, 3, 2], 8)], dtype=[("vertex_indices", "i4", (3,)), ("part", "u1")])
    face_el = plyfile.PlyElement.describe(faces, "face")
    _write_plyfile(tmp_path / "mesh.ply", t, text=text, extra=[face_el])
    back = read_cloud(tmp_path / "mesh.ply")
    np.testing.assert_array_equal(back.xyz, np.column_stack([t["x"], t["y"], t["z"]]))
    np.testing.assert_array_equal(back.attributes["label"], [0, 1, 1, 0])
    assert list(back.attributes) == ["label"]


@pytest.mark.parametrize("text", [False, True])
def test_element_stored_before_the_vertices(tmp_path, text):
    t = _table(3, [("x", "f4"), ("y", "f4"), ("z", "f4")])
    t["x"], t["y"], t["z"] = [1, 2, 3], [4, 5, 6], [7, 8, 9]
    cams = np.array([(1.0, 2.0), (3.0, 4.0)], dtype=[("fx", "f4"), ("fy", "f4")])
    lists = np.array([([1, 2],), ([3],)], dtype=[("ids", "O")])
    elements = [
        plyfile.PlyElement.describe(cams, "camera"),
        plyfile.PlyElement.describe(lists, "group", len_types={"ids": "u1"}, val_types={"ids": "i4"}),
        plyfile.PlyElement.describe(t, "vertex"),
    ]
    plyfile.PlyData(elements, text=text).write(str(tmp_path / "pre.ply"))
    back = read_cloud(tmp_path / "pre.ply")
    np.testing.assert_array_equal(back.xyz, [[1, 4, 7], [2, 5, 8], [3, 6, 9]])


# --- bad files ----------------------------------------------------------------------------------


def test_truncated_binary_ply(tmp_path, cloud):
    path = tmp_path / "cut.ply"
    write_cloud(path, cloud)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 100])
    expected = r"cut\.ply: truncated PLY file: header declares 500 vertices, the file holds 4\d\d"
    with pytest.raises(InputError, match=expected):
        read_cloud(path)


def test_truncated_ascii_ply(tmp_path, cloud):
    path = tmp_path / "cut.ply"
    write_cloud(path, cloud, binary=False)
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:-10]) + "\n")
    with pytest.raises(InputError, match="truncated PLY file: header declares 500 vertices, the file holds 490"):
        read_cloud(path)


def test_empty_ply(tmp_path):
    path = tmp_path / "empty.ply"
    _write_plyfile(path, np.empty(0, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")]))
    with pytest.raises(InputError, match=r"empty\.ply: contains no points"):
        read_cloud(path)


def test_all_nan_ply(tmp_path):
    path = tmp_path / "nan.ply"
    write_cloud(path, ColoredCloud(np.full((7, 3), np.nan)))
    with pytest.raises(InputError, match="all 7 points have non-finite coordinates"):
        read_cloud(path)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (bytes(range(256)) * 8, "not a PLY file"),
        (b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n", "no 'end_header'"),
        (b"ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n3 0 1 2\n",
         "no 'vertex' element"),
        (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float a\nproperty float b\nend_header\n1 2\n",
         "no x, y, z properties"),
        (b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n"
         b"end_header\n1 2 3\n1 2 oops\n", "malformed PLY vertex data"),
        (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n", "bad property"),
        (b"ply\nformat binary_little_endian 1.0\nelement vertex many\nend_header\n", "bad element count"),
    ],
)  # fmt: skip
def test_corrupt_ply_gives_one_line_input_error(tmp_path, content, message):
    path = tmp_path / "bad.ply"
    path.write_bytes(content)
    with pytest.raises(InputError, match=message) as info:
        read_cloud(path)
    assert "\n" not in str(info.value)
    assert str(info.value).startswith(str(path))
