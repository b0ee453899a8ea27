import numpy as np

from rocksight.evaluation.table2 import PAPER_NORMAL_DEG, PAPER_POSITION_CM, format_table2, run_table2


def test_table2_bounds_on_the_default_experiment():
    # `rocksight evaluate table2` with its defaults: 8 views, seeds 0-7.
    result = run_table2(cases=8, seed=0)
    assert len(result.rows) == 8 and len(result.scored) == 8
    assert result.all_on_rock
    # The bounds: mean position error <= 0.5 cm and mean normal error <= 1.0 deg.
    assert result.mean_position_error_m <= 0.005
    assert result.mean_normal_error_deg <= 1.0
    for row in result.rows:
        assert 0.6 < row.distance_m < 0.85  # the paper's ~0.7 m working distance
        assert row.normal_error_deg < 3.0 and row.position_error_m < 0.005
        assert row.status == "ok" and row.reachable
    text = format_table2(result)
    assert str(PAPER_POSITION_CM) in text and str(PAPER_NORMAL_DEG) in text
    assert text.count("\n") >= 5 + 3
    d = result.as_dict()
    assert np.isclose(d["mean_position_error_cm"], 100 * result.mean_position_error_m)
