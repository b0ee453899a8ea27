"""read_cloud / write_cloud dispatch, shared error paths and atomic writing."""

from __future__ import annotations

import numpy as np
import pytest

import rocksight.io.ply
from rocksight.errors import InputError
from rocksight.io import read_cloud, supported_extensions, write_cloud


def test_supported_extensions():
    assert supported_extensions() == (".ply", ".pcd", ".las", ".laz", ".npz", ".xyz", ".txt", ".xyzrgb", ".csv")


@pytest.mark.parametrize("name", ["UPPER.PLY", "Mixed.Pcd", "x.LAZ", "x.NPZ", "x.XYZ"])
def test_extension_is_case_insensitive(tmp_path, cloud, name):
    write_cloud(tmp_path / name, cloud)
    back = read_cloud(tmp_path / name)
    assert len(back) == len(cloud)
    np.testing.assert_array_equal(back.rgb, cloud.rgb)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match=r"nope\.ply: file not found$"):
        read_cloud(tmp_path / "nope.ply")


@pytest.mark.parametrize("name", ["scan.obj", "scan"])
def test_unknown_extension_lists_the_supported_ones(tmp_path, name):
    (tmp_path / name).write_text("1 2 3\n")
    with pytest.raises(InputError, match=r"unsupported point-cloud file type .*; supported: \.ply, \.pcd, \.las"):
        read_cloud(tmp_path / name)
    with pytest.raises(InputError, match="unsupported point-cloud file type"):
        write_cloud(tmp_path / name, None)


def test_directory_and_zero_byte_file(tmp_path):
    (tmp_path / "d.ply").mkdir()
    with pytest.raises(InputError, match="is a directory"):
        read_cloud(tmp_path / "d.ply")
    (tmp_path / "zero.las").write_bytes(b"")
    with pytest.raises(InputError, match=r"zero\.las: file is empty \(0 bytes\)"):
        read_cloud(tmp_path / "zero.las")


@pytest.mark.parametrize("ext", supported_extensions())
def test_garbage_bytes_give_one_line_input_error_for_every_format(tmp_path, ext):
    path = tmp_path / f"garbage{ext}"
    path.write_bytes(np.random.default_rng(3).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    with pytest.raises(InputError) as info:
        read_cloud(path)
    message = str(info.value)
    assert message.startswith(str(path) + ": ") and "\n" not in message


def test_write_to_missing_folder(tmp_path, cloud):
    with pytest.raises(InputError, match="output folder does not exist"):
        write_cloud(tmp_path / "no" / "such" / "out.ply", cloud)


@pytest.mark.parametrize("existing", [False, True])
def test_writer_failing_midway_leaves_no_partial_file(tmp_path, cloud, monkeypatch, existing):
    target = tmp_path / "out.ply"
    if existing:
        target.write_bytes(b"old content")

    real_open = open

    class FailingFile:  # the PLY writer's file: its first write stops halfway
        def __init__(self, path, mode, **kwargs):
            self.f = real_open(path, mode, **kwargs)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

        def write(self, data):
            self.f.write(data[: len(data) // 2])  # half a file
            raise RuntimeError("disk on fire")

    monkeypatch.setattr(rocksight.io.ply, "open", FailingFile, raising=False)
    with pytest.raises(RuntimeError, match="disk on fire"):
        write_cloud(target, cloud)
    assert sorted(p.name for p in tmp_path.iterdir()) == (["out.ply"] if existing else [])
    if existing:
        assert target.read_bytes() == b"old content"


def test_input_error_inside_a_writer_names_the_target_not_the_temporary(tmp_path, cloud):
    with pytest.raises(InputError) as info:
        write_cloud(tmp_path / "out.ply", cloud.with_attributes(x=np.zeros(len(cloud))))
    assert info.value.path == str(tmp_path / "out.ply")
    assert list(tmp_path.iterdir()) == []


def test_write_cloud_needs_a_cloud(tmp_path):
    with pytest.raises(TypeError, match="ColoredCloud"):
        write_cloud(tmp_path / "out.ply", np.zeros((3, 3)))
