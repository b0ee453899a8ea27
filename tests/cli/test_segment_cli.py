import json

import numpy as np
import pytest

from rocksight.cli import main
from rocksight.cloud import ColoredCloud
from rocksight.evaluation.metrics import segmentation_scores
from rocksight.io import read_cloud, write_cloud


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_segment_writes_every_point_in_order(tmp_path, boulders, capsys):
    cloud, truth = boulders
    src, out, summary = tmp_path / "in.ply", tmp_path / "out.ply", tmp_path / "s.json"
    write_cloud(src, cloud.with_attributes(intensity=np.arange(len(cloud), dtype=np.float32)))
    code, stdout, err = run(["segment", src, "-o", out, "--summary", summary], capsys)
    assert code == 0, err
    seg = read_cloud(out)
    assert len(seg) == len(cloud)
    np.testing.assert_allclose(seg.xyz, cloud.xyz, atol=1e-6)
    np.testing.assert_array_equal(seg.rgb, cloud.rgb)
    np.testing.assert_array_equal(seg.attributes["intensity"], np.arange(len(cloud)))  # input properties kept
    label, cluster = seg.attributes["label"], seg.attributes["cluster"]
    assert label.dtype == np.uint8 and cluster.dtype == np.int32
    assert np.all((cluster >= 0) == (label == 1))
    scores = segmentation_scores(label, truth)
    assert scores.rock_iou > 0.8 and scores.accuracy > 0.9
    s = json.loads(summary.read_text())
    assert s["points"] == len(cloud) and s["rock_points"] == int(label.sum())
    assert len(s["clusters"]) == len(np.unique(cluster[cluster >= 0]))
    assert "segment" in s["timings_s"] and s["thresholds"]
    assert "rock" in stdout
    # "up" and where it came from; the decision table with a reason for every rejected cluster
    assert s["up_source"] == "estimated" and len(s["up"]) == 3
    assert s["decisions"] and all((r["reason"] is None) == r["keep"] for r in s["decisions"])
    kept = sorted(r["cluster"] for r in s["decisions"] if r["keep"])
    assert kept == list(range(len(s["clusters"])))  # every kept row names its cluster in the output


def test_segment_keeps_nan_points_in_place(tmp_path, boulders, capsys):
    cloud, _ = boulders
    xyz = cloud.xyz.copy()
    xyz[::97] = np.nan
    src, out = tmp_path / "nan.ply", tmp_path / "out.ply"
    write_cloud(src, ColoredCloud(xyz, cloud.rgb))
    code, _, err = run(["segment", src, "-o", out], capsys)
    assert code == 0, err
    seg = read_cloud(out)
    assert len(seg) == len(cloud)
    bad = ~np.isfinite(seg.xyz).all(axis=1)
    np.testing.assert_array_equal(bad, ~np.isfinite(xyz).all(axis=1))
    assert np.all(seg.attributes["label"][bad] == 0) and np.all(seg.attributes["cluster"][bad] == -1)
    assert seg.attributes["label"][~bad].sum() > 0


def test_colourless_cloud_is_segmented_by_geometry_with_a_warning(tmp_path, boulders, capsys):
    cloud, truth = boulders
    src, out = tmp_path / "grey.npz", tmp_path / "out.ply"
    write_cloud(src, ColoredCloud(cloud.xyz))
    code, _, err = run(["segment", src, "-o", out], capsys)
    assert code == 0
    assert "warning" in err and "colour" in err
    seg = read_cloud(out)
    assert segmentation_scores(seg.attributes["label"], truth).rock_iou > 0.6


def test_crop_to_work_radius(tmp_path, boulders, capsys):
    cloud, _ = boulders
    src, out = tmp_path / "in.ply", tmp_path / "out.ply"
    write_cloud(src, cloud)
    code, _, err = run(["segment", src, "-o", out, "--center", -1.0, -0.8, 0.0, "--radius", 0.8], capsys)
    assert code == 0, err
    seg = read_cloud(out)
    far = np.linalg.norm(seg.xyz - [-1.0, -0.8, 0.0], axis=1) > 0.8
    assert len(seg) == len(cloud) and seg.attributes["label"][far].sum() == 0
    assert seg.attributes["label"][~far].sum() > 1000


def test_region_growing_baseline_runs_through_the_cli(tmp_path, boulders, capsys):
    cloud, _ = boulders
    src, out = tmp_path / "in.ply", tmp_path / "out.ply"
    write_cloud(src, cloud)
    code, _, err = run(["segment", src, "-o", out, "--method", "region-growing"], capsys)
    assert code == 0, err
    assert len(read_cloud(out)) == len(cloud)


def _one_error_line(code, err):
    assert code == 2
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize("content", [
    b"",
    b"ply\nformat binary_little_endian 1.0\nelement vertex 10\nproperty float x\nproperty float y\nproperty float z\nend_header\n\x00\x01",
    b"this is not a point cloud\x00\xff",
])
def test_bad_input_is_one_line_exit_2_and_no_output(tmp_path, capsys, content):
    src, out = tmp_path / "bad.ply", tmp_path / "out.ply"
    src.write_bytes(content)
    code, _, err = run(["segment", src, "-o", out], capsys)
    line = _one_error_line(code, err)
    assert "bad.ply" in line
    assert not out.exists() and list(tmp_path.iterdir()) == [src]


def test_missing_file_and_bad_arguments(tmp_path, boulders, capsys):
    code, _, err = run(["segment", tmp_path / "none.ply", "-o", tmp_path / "o.ply"], capsys)
    assert "none.ply" in _one_error_line(code, err)
    src = tmp_path / "in.ply"
    write_cloud(src, boulders[0])
    code, _, err = run(["segment", src, "-o", tmp_path / "o.ply", "--radius", 1.0], capsys)
    assert "--center" in _one_error_line(code, err)
    code, _, err = run(["segment", src, "-o", tmp_path / "o.ply", "--method", "magic"], capsys)
    assert "magic" in _one_error_line(code, err)
    code, _, err = run(["segment", src, "-o", tmp_path / "nodir" / "o.ply"], capsys)
    assert "does not exist" in _one_error_line(code, err)
    assert not (tmp_path / "o.ply").exists()


def test_cloud_with_no_rock_is_a_normal_outcome(tmp_path, capsys):
    rng = np.random.default_rng(3)
    xyz = np.column_stack([rng.uniform(-2, 2, (8000, 2)), 0.002 * rng.standard_normal(8000)])
    rgb = np.clip(rng.normal([150, 110, 70], 5, (8000, 3)), 0, 255).astype(np.uint8)
    src, out = tmp_path / "flat.ply", tmp_path / "out.ply"
    write_cloud(src, ColoredCloud(xyz, rgb))
    code, stdout, err = run(["segment", src, "-o", out], capsys)
    assert code == 0, err
    seg = read_cloud(out)
    assert seg.attributes["label"].sum() < 0.02 * len(seg)


def test_huge_coordinates_give_the_same_segmentation(tmp_path, boulders, capsys):
    # UTM-like offsets: the PLY keeps doubles and the segmenter centres the cloud.
    cloud, truth = boulders
    offset = np.array([612_345.0, 5_123_456.0, 250.0])
    write_cloud(tmp_path / "near.ply", cloud)
    write_cloud(tmp_path / "far.ply", ColoredCloud(cloud.xyz + offset, cloud.rgb))
    assert run(["segment", tmp_path / "near.ply", "-o", tmp_path / "near_out.ply"], capsys)[0] == 0
    assert run(["segment", tmp_path / "far.ply", "-o", tmp_path / "far_out.ply"], capsys)[0] == 0
    near, far = read_cloud(tmp_path / "near_out.ply"), read_cloud(tmp_path / "far_out.ply")
    np.testing.assert_allclose(far.xyz - offset, near.xyz, atol=1e-6)
    agree = np.mean(near.attributes["label"] == far.attributes["label"])
    assert agree > 0.995


def test_a_cloud_in_millimetres_warns_and_still_segments(tmp_path, boulders, capsys):
    cloud, truth = boulders
    write_cloud(tmp_path / "mm.ply", ColoredCloud(cloud.xyz * 1000.0, cloud.rgb))
    code, _, err = run(["segment", tmp_path / "mm.ply", "-o", tmp_path / "out.ply"], capsys)
    assert code == 0
    assert "warning" in err and "metres" in err
    seg = read_cloud(tmp_path / "out.ply")
    assert segmentation_scores(seg.attributes["label"], truth).rock_iou > 0.8


@pytest.mark.parametrize("argv, env, expected", [
    (["segment", "in.ply"], {}, "1"),  # segment: one BLAS thread
    (["segment", "in.ply"], {"OPENBLAS_NUM_THREADS": "3"}, "3"),  # the user's choice stands
    (["segment", "in.ply"], {"OMP_NUM_THREADS": "2"}, "None"),
    (["map", "bag"], {}, "None"),  # other commands: untouched
    ([], {}, "None"),
])
def test_segment_runs_with_one_blas_thread_unless_told(argv, env, expected):
    import os
    import subprocess
    import sys

    script = ("import os, sys; from rocksight.cli import _single_blas_thread; _single_blas_thread(sys.argv[1:]); "
              "print(os.environ.get('OPENBLAS_NUM_THREADS'), 'numpy' in sys.modules)")
    clean = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                                              "MKL_NUM_THREADS")}
    done = subprocess.run([sys.executable, "-c", script, *argv], env={**clean, **env}, capture_output=True,
                          text=True, check=True)
    assert done.stdout.split() == [expected, "False"]  # set before numpy is loaded (it reads it then)


@pytest.mark.skipif(not __import__("sys").platform.startswith("linux"), reason="glibc's malloc only")
def test_segment_keeps_freed_memory_for_reuse():
    """Blocks of growing size, each freed before the next: with the setting the heap reuses what was freed."""
    import subprocess
    import sys

    script = ("import resource, sys; from rocksight.cli import _keep_freed_memory; _keep_freed_memory(sys.argv[1:])\n"
              "before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt\n"
              "for mb in (3, 5, 8, 12, 16, 20):\n"
              "    block = bytearray(mb << 20); block[::4096] = b'x' * len(block[::4096]); del block\n"
              "print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)")
    faults = {}
    for argv in (["segment", "in.ply"], ["map", "bag"]):  # another command: untouched
        done = subprocess.run([sys.executable, "-c", script, *argv], capture_output=True, text=True, check=True)
        faults[argv[0]] = int(done.stdout)
    pages = (3 + 5 + 8 + 12 + 16 + 20) << 8  # 4 kB pages touched in all
    if not faults["map"] > 0.8 * pages:  # every block on fresh 4 kB pages: the experiment's premise
        pytest.skip(f"blocks freed and made again fault {faults['map']} of {pages} pages here (transparent huge "
                    "pages set to always, or another allocator): nothing to compare with")
    assert faults["segment"] < 0.6 * faults["map"]  # freed memory used again


@pytest.mark.parametrize("argv, frozen", [(["segment", "in.ply"], True), (["map", "bag"], False), ([], False)])
def test_segment_process_freezes_its_objects_before_exit(argv, frozen):
    """The exit's garbage collection skips what the imports made (gc.freeze), after `segment` only."""
    import subprocess
    import sys

    script = ("import gc, sys; import numpy; from rocksight.cli import _freeze_at_exit; _freeze_at_exit(sys.argv[1:]); "
              "print(gc.get_freeze_count() > 1000)")
    done = subprocess.run([sys.executable, "-c", script, *argv], capture_output=True, text=True, check=True)
    assert done.stdout.split() == [str(frozen)]


def test_segment_as_a_process_keeps_its_exit_codes_and_output(tmp_path, boulders):
    """`python -m rocksight segment` (the console script's path): 0 and the cloud written; bad input: 2, one line."""
    import subprocess
    import sys

    cloud, _ = boulders
    write_cloud(tmp_path / "in.ply", cloud)
    ok = subprocess.run([sys.executable, "-m", "rocksight", "segment", str(tmp_path / "in.ply"), "-o",
                         str(tmp_path / "out.ply")], capture_output=True, text=True)
    assert ok.returncode == 0 and "rock" in ok.stdout
    assert len(read_cloud(tmp_path / "out.ply")) == len(cloud)
    (tmp_path / "bad.ply").write_text("not a cloud")
    bad = subprocess.run([sys.executable, "-m", "rocksight", "segment", str(tmp_path / "bad.ply"), "-o",
                          str(tmp_path / "bad_out.ply")], capture_output=True, text=True)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "bad.ply" in bad.stderr
    assert not (tmp_path / "bad_out.ply").exists()


def test_segment_process_imports_no_numpy_random(tmp_path, boulders):
    """The scale estimate's sample is chosen by the points' coordinates, not drawn: ``rocksight segment`` leaves
    numpy.random (a tenth of its imports) unloaded, on a cloud larger than the sample; and numpy.ma too (~11 ms:
    ``np.percentile`` and a plain ``np.unique`` load it, ``geometry.order_stats`` gives their values without)."""
    import subprocess
    import sys

    cloud, _ = boulders
    assert len(cloud) > 5000
    src = tmp_path / "in.ply"
    write_cloud(src, cloud)
    script = ("import sys; from rocksight.cli import main\n"
              f"code = main(['segment', {str(src)!r}, '-o', {str(tmp_path / 'out.ply')!r}])\n"
              "print(code, 'numpy.random' in sys.modules, 'numpy.ma' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert done.stdout.split()[-3:] == ["0", "False", "False"]


def test_segment_labels_do_not_depend_on_the_point_order(tmp_path, boulders, capsys):
    """The same cloud stored in another order (another tool's export, a re-saved map) gets the same labels:
    the scale estimate samples points by their coordinates, and every later step is order-free."""
    cloud, _ = boulders
    perm = np.random.default_rng(11).permutation(len(cloud))
    shuffled = ColoredCloud(cloud.xyz[perm], cloud.rgb[perm])
    for name, c in (("a", cloud), ("b", shuffled)):
        write_cloud(tmp_path / f"{name}.ply", c)
        code, _, err = run(["segment", tmp_path / f"{name}.ply", "-o", tmp_path / f"{name}_out.ply"], capsys)
        assert code == 0, err
    a, b = read_cloud(tmp_path / "a_out.ply"), read_cloud(tmp_path / "b_out.ply")
    assert a.attributes["label"].sum() > 0.05 * len(a)  # rock was found
    np.testing.assert_array_equal(b.attributes["label"], a.attributes["label"][perm])
