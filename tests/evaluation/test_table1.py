from rocksight.evaluation.table1 import PAPER_TABLE1, run_table1


def test_table1_rows_score_every_method_against_the_truth():
    rows = run_table1(presets=("S1",), seed=0, ablations=True)
    (row,) = rows
    assert row.points == PAPER_TABLE1["S1"]["points"]  # the simulator matches the paper's point count
    assert set(row.scores) == {"region growing", "multimodal", "geometry only", "colour only",
                               "one seeding round", "plain paper"}
    for scores in row.scores.values():
        assert scores["points"] == row.points and scores["true_rock"] == row.true_rock
    mm, rg = row.scores["multimodal"], row.scores["region growing"]
    # The paper's claim, on ground truth: the multimodal method beats region growing by far.
    assert mm["accuracy"] >= 0.92 and mm["rock_iou"] >= 0.8
    assert mm["rock_iou"] > rg["rock_iou"] + 0.3
    assert mm["accuracy"] > row.scores["plain paper"]["accuracy"]
