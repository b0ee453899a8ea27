"""``rocksight simulate sequence``: a small run end to end, and one-line errors."""

import json

import numpy as np
import pytest

from rocksight.cli import main


def test_sequence_command_writes_a_readable_folder(tmp_path, capsys):
    out = tmp_path / "seq"
    code = main(["simulate", "sequence", "--preset", "short", "--seed", "1", "--duration", "2.2",
                 "--lidar", "spinning16", "--image-format", "jpeg", "-o", str(out)])
    assert code == 0, capsys.readouterr().err
    assert "22 scans" in capsys.readouterr().out
    meta = json.loads((out / "sequence.json").read_text())
    assert meta["spec"]["lidar"] == "spinning16" and meta["spec"]["duration"] == 2.2 and meta["seed"] == 1
    from rocksight.io.sequences import CameraImage, LidarScan, open_sequence

    messages = list(open_sequence(out))
    scans = [m for m in messages if isinstance(m, LidarScan)]
    assert len(scans) == 22 and "ring" in scans[0].fields
    times = np.loadtxt(out / "exposure.csv")
    assert times.shape == (22, 4) and (times[:, 1] > 0).all()
    images = [m for m in messages if isinstance(m, CameraImage)]
    assert len(images) == 22 and images[0].image.shape == (384, 512, 3)


@pytest.mark.parametrize("args, message", [
    (["--preset", "nope"], "unknown preset 'nope'"),
    (["--lidar", "velodyne"], "unknown --lidar 'velodyne'"),
    (["--storage", "zip"], "unknown --storage 'zip'"),
    (["--image-format", "bmp"], "unknown --image-format 'bmp'"),
    (["--lidar-format", "ouster"], "unknown --lidar-format 'ouster'"),
    (["--workers", "-1"], "--workers must be in 0..16"),
    (["--duration", "1.5"], "--duration must be more than"),
])
def test_bad_arguments_give_one_line(tmp_path, capsys, args, message):
    code = main(["simulate", "sequence", "-o", str(tmp_path / "x"), *args])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_output_that_is_a_file(tmp_path, capsys):
    target = tmp_path / "file.txt"
    target.write_text("keep me")
    assert main(["simulate", "sequence", "-o", str(target)]) == 2
    assert "not a folder" in capsys.readouterr().err and target.read_text() == "keep me"
