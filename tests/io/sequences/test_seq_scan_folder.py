"""Folders of PLY/PCD scans: times from times.txt, numeric names or 10 Hz; per-point times; real PCDs."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from rocksight.cloud import ColoredCloud
from rocksight.errors import InputError
from rocksight.io import write_cloud
from rocksight.io.sequences import open_sequence
from rocksight.io.sequences.scan_folder import ScanFolderSequence

REAL = Path("/work/shared/data/real")


def _write_scans(folder: Path, names, rng, *, with_time=False):
    folder.mkdir(exist_ok=True)
    clouds = []
    for name in names:
        xyz = rng.uniform(-5, 5, size=(300, 3))
        xyz[::50] = np.nan  # non-finite points are dropped
        attrs = {"intensity": rng.uniform(0, 100, 300).astype(np.float32)}
        if with_time:
            attrs["t"] = np.sort(rng.integers(0, 100_000_000, 300)).astype(np.uint32)  # relative ns
        cloud = ColoredCloud(xyz=xyz, attributes=attrs)
        write_cloud(folder / name, cloud)
        clouds.append(cloud)
    return clouds


def test_times_txt_and_per_point_times(tmp_path, rng):
    clouds = _write_scans(tmp_path / "s", ["b.ply", "a.ply", "c.pcd"], rng, with_time=True)
    (tmp_path / "s" / "times.txt").write_text("# t\n10.0\n10.25\n10.5\n")
    seq = open_sequence(tmp_path / "s")
    assert isinstance(seq, ScanFolderSequence) and seq.times_source == "times.txt"
    scans = list(seq)
    assert [s.stamp for s in scans] == [10.0, 10.25, 10.5]
    order = [1, 0, 2]  # sorted names: a.ply, b.ply, c.pcd
    for scan, k in zip(scans, order):
        keep = np.isfinite(clouds[k].xyz).all(axis=1)
        np.testing.assert_allclose(scan.xyz, clouds[k].xyz[keep], atol=1e-6)
        assert np.abs(scan.offsets - clouds[k].attributes["t"][keep] * 1e-9).max() < 1e-12
        np.testing.assert_allclose(scan.intensity, clouds[k].attributes["intensity"][keep])


def test_numeric_names(tmp_path, rng):
    _write_scans(tmp_path / "sec", ["1692000000.250000.pcd", "1692000000.150000.pcd"], rng)
    seq = open_sequence(tmp_path / "sec")
    np.testing.assert_allclose(seq.stamps, [1692000000.15, 1692000000.25])
    names = [str(1692000000_000_000_000 + k * 100_000_000) + ".ply" for k in range(3)]
    _write_scans(tmp_path / "ns", names, rng)
    seq = open_sequence(tmp_path / "ns")
    assert "ns" in seq.times_source
    assert np.abs(seq.stamps - (1692000000.0 + 0.1 * np.arange(3))).max() < 1e-6
    assert next(iter(seq)).offsets is None
    _write_scans(tmp_path / "frames", ["000000.pcd", "000001.pcd", "000002.pcd"], rng)
    seq = open_sequence(tmp_path / "frames")
    np.testing.assert_allclose(seq.stamps, [0.0, 0.1, 0.2])  # frame numbers, not times: 10 Hz


def test_no_times_is_10hz_and_bad_times_txt(tmp_path, rng):
    _write_scans(tmp_path / "s", ["scan_a.ply", "scan_b.ply"], rng)
    seq = open_sequence(tmp_path / "s")
    np.testing.assert_allclose(seq.stamps, [0.0, 0.1])
    assert seq.calibration.camera is None and not seq.has_imu
    (tmp_path / "s" / "times.txt").write_text("1.0\n")
    with pytest.raises(InputError, match="times.txt: has 1 times but the folder has 2 scan files"):
        open_sequence(tmp_path / "s")
    (tmp_path / "s" / "times.txt").write_text("1.0\n0.5\n")
    with pytest.raises(InputError, match="not after the previous"):
        open_sequence(tmp_path / "s")


@pytest.mark.skipif(not REAL.is_dir(), reason="real data folder absent")
def test_real_pcd_files(tmp_path):
    names = ["colored_cloud.pcd", "table_scene_mug_stereo_textured.pcd"]
    if not all((REAL / n).exists() for n in names):
        pytest.skip("real PCD files absent")
    for n in names:
        shutil.copy(REAL / n, tmp_path / n)
    from rocksight.io import read_cloud

    scans = list(open_sequence(tmp_path, source="scans"))
    assert len(scans) == 2 and [s.stamp for s in scans] == [0.0, 0.1]
    for scan, n in zip(scans, names):
        cloud = read_cloud(REAL / n)
        keep = np.isfinite(cloud.xyz).all(axis=1)
        np.testing.assert_array_equal(scan.xyz, cloud.xyz[keep])
        assert np.isfinite(scan.xyz).all() and len(scan) == keep.sum()
        np.testing.assert_array_equal(scan.fields["rgb"], cloud.rgb[keep])


def test_a_simulated_folder_is_not_taken_for_a_scan_folder_whatever_the_import_order(tmp_path):
    # a simulated folder holds PLY files (scene.ply) too; the scan-folder source is
    # imported (registered) first here, and must still lose to the simulated one
    import importlib

    from rocksight.io.sequences import base, source_names

    importlib.import_module("rocksight.io.sequences.scan_folder")
    names = source_names()
    assert names.index("simulated") < names.index("scans")
    folder = tmp_path / "sim"
    (folder / "bag").mkdir(parents=True)
    (folder / "calibration.yaml").write_text("lidar: {}\n")
    (folder / "scene.ply").write_text("ply\n")
    recognising = [s for s in base._SOURCES.values() if s.recognises(folder)]
    assert {s.name for s in recognising} >= {"simulated"}
    assert min(recognising, key=lambda s: s.priority).name == "simulated"
