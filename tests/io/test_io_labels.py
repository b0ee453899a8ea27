"""read_labels: every source format, counts and bad values."""

from __future__ import annotations

import numpy as np
import plyfile
import pytest

from rocksight.cloud import ColoredCloud
from rocksight.errors import InputError
from rocksight.io import read_labels, write_cloud

LABELS = np.array([0, 1, 1, 0, 1, 0, 0, 1], dtype=np.uint8)


def _cloud(labels=LABELS, name="label"):
    n = len(labels)
    return ColoredCloud(np.arange(n * 3, dtype=float).reshape(n, 3), attributes={name: labels})


@pytest.mark.parametrize("ext", [".ply", ".npz", ".pcd", ".las", ".txt"])
def test_labels_from_a_written_cloud(tmp_path, ext):
    path = tmp_path / f"seg{ext}"
    write_cloud(path, _cloud())
    labels = read_labels(path, n_points=len(LABELS))
    assert labels.dtype == np.uint8
    np.testing.assert_array_equal(labels, LABELS)


def test_labels_from_npy_text_and_cloudcompare_ply(tmp_path):
    np.save(tmp_path / "l.npy", LABELS.astype(np.int64))
    np.testing.assert_array_equal(read_labels(tmp_path / "l.npy"), LABELS)
    (tmp_path / "l.txt").write_text("\n".join(str(v) for v in LABELS) + "\n")
    np.testing.assert_array_equal(read_labels(tmp_path / "l.txt", n_points=8), LABELS)
    (tmp_path / "l.labels").write_text("label\n" + "\n".join(f"{v}.0" for v in LABELS) + "\n")
    np.testing.assert_array_equal(read_labels(tmp_path / "l.labels"), LABELS)
    # CloudCompare saves a scalar field "label" as float property "scalar_label"
    table = np.empty(8, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("scalar_label", "f4")])
    table["x"] = table["y"] = table["z"] = 0
    table["scalar_label"] = LABELS
    plyfile.PlyData([plyfile.PlyElement.describe(table, "vertex")]).write(str(tmp_path / "cc.ply"))
    np.testing.assert_array_equal(read_labels(tmp_path / "cc.ply"), LABELS)


def test_count_mismatch_names_both_counts(tmp_path):
    write_cloud(tmp_path / "seg.ply", _cloud())
    with pytest.raises(InputError, match=r"seg\.ply: has 8 labels but the cloud has 10 points"):
        read_labels(tmp_path / "seg.ply", n_points=10)


@pytest.mark.parametrize(
    ("writer", "message"),
    [
        (lambda p: write_cloud(p / "x.ply", _cloud(name="cls")), r"no 'label' field \(fields: cls\)"),
        (lambda p: np.savez(p / "x.npz", pred=LABELS), r"no 'label' array \(arrays: pred\)"),
        (lambda p: np.save(p / "x.npy", np.array([0.0, 0.5])), "fractional"),
        (lambda p: np.save(p / "x.npy", np.array([0, 1, 300])), r"0\.\.255, found 0\.\.300"),
        (lambda p: np.save(p / "x.npy", np.array([-1, 1])), r"0\.\.255, found -1\.\.1"),
        (lambda p: np.save(p / "x.npy", np.array([0.0, np.nan])), "1 labels are not finite"),
        (lambda p: np.save(p / "x.npy", np.zeros((3, 2))), "1-D array"),
        (lambda p: (p / "x.txt").write_text("0 1\n1 0\n"), "one integer label per line"),
        (lambda p: (p / "x.txt").write_text("# nothing\n"), "contains no points"),
    ],
)
def test_bad_label_files(tmp_path, writer, message):
    writer(tmp_path)
    (path,) = tmp_path.iterdir()
    with pytest.raises(InputError, match=message):
        read_labels(path)


def test_missing_and_unsupported_label_files(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        read_labels(tmp_path / "nope.npy")
    (tmp_path / "l.json").write_text("[0, 1]")
    with pytest.raises(InputError, match=r"unsupported label file type \('.json'\); supported: .npy"):
        read_labels(tmp_path / "l.json")
