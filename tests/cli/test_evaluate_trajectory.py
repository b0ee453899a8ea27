"""`rocksight evaluate trajectory`: scores from TUM files, clear errors."""

from __future__ import annotations

import json

import numpy as np
from scipy.spatial.transform import Rotation

from rocksight.cli import main
from rocksight.io.sequences import Trajectory
from rocksight.io.trajectory import write_tum


def _write(path, stamps, positions, rotvecs):
    T = np.tile(np.eye(4), (len(stamps), 1, 1))
    T[:, :3, :3] = Rotation.from_rotvec(rotvecs).as_matrix()
    T[:, :3, 3] = positions
    write_tum(path, Trajectory(stamps, T))


def test_scores_a_shifted_noisy_estimate(tmp_path, capsys):
    rng = np.random.default_rng(0)
    t = np.arange(0, 30, 0.1)
    pos = np.column_stack([np.cos(0.2 * t), np.sin(0.2 * t), 0.05 * t])
    rv = np.column_stack([0 * t, 0 * t, 0.2 * t])
    _write(tmp_path / "gt.tum", t, pos, rv)
    # the estimate in another world frame (moved by 1 m): SE(3) alignment removes it
    _write(tmp_path / "est.tum", t, pos + [1.0, 0.0, 0.0] + rng.normal(0, 0.01, pos.shape), rv)
    code = main(["evaluate", "trajectory", str(tmp_path / "est.tum"), "--truth", str(tmp_path / "gt.tum"),
                 "--json", str(tmp_path / "s.json")])
    assert code == 0
    out = capsys.readouterr().out
    assert "ATE" in out and "RPE" in out
    scores = json.loads((tmp_path / "s.json").read_text())
    assert abs(scores["ate"]["rmse"] - 0.01 * np.sqrt(3)) < 0.003
    assert scores["ate"]["pairs"] == len(t)


def test_bad_input_is_one_line_exit_2(tmp_path, capsys):
    (tmp_path / "bad.tum").write_text("0 1 2 3\n")
    t = np.arange(0, 5, 0.1)
    _write(tmp_path / "gt.tum", t, np.zeros((len(t), 3)) + t[:, None], np.zeros((len(t), 3)))
    assert main(["evaluate", "trajectory", str(tmp_path / "bad.tum"), "--truth", str(tmp_path / "gt.tum")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "bad.tum" in err
    # no stamp in common
    _write(tmp_path / "late.tum", t + 100.0, np.zeros((len(t), 3)) + t[:, None], np.zeros((len(t), 3)))
    assert main(["evaluate", "trajectory", str(tmp_path / "late.tum"), "--truth", str(tmp_path / "gt.tum")]) == 2
    assert "same clock" in capsys.readouterr().err
