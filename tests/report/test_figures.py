import numpy as np

from rocksight.report.figures import BACKGROUND, segmentation_figure, top_down_raster


def test_raster_shows_the_highest_point_of_each_pixel():
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 1, (20000, 2))
    low = np.column_stack([xy, np.zeros(len(xy))])
    high = np.column_stack([xy[:5000], np.ones(5000)])  # a second layer above part of the first
    xyz = np.vstack([high, low])  # high points first: order must not matter
    colours = np.vstack([np.tile([1.0, 0, 0], (5000, 1)), np.tile([0, 0, 1.0], (20000, 1))])
    (image,), extent = top_down_raster(xyz, [colours])
    assert extent[0] <= 0.01 and extent[1] >= 0.99
    red = np.all(image == [1.0, 0, 0], axis=2)
    blue = np.all(image == [0, 0, 1.0], axis=2)
    assert red.sum() > 0 and blue.sum() > 0
    assert (red | blue | np.all(image == BACKGROUND, axis=2)).all()
    # The share of red pixels is about the share of the area the high layer covers (5000 of 20000 points).
    assert abs(red.sum() / (red.sum() + blue.sum()) - 0.25) < 0.12


def test_figure_is_written_as_png(tmp_path):
    rng = np.random.default_rng(1)
    xyz = rng.uniform(-1, 1, (3000, 3))
    xyz[:10] = np.nan
    label = (xyz[:, 0] > 0).astype(np.uint8)
    path = tmp_path / "f.png"
    segmentation_figure(path, xyz, rng.integers(0, 255, (3000, 3), dtype=np.uint8), label, label,
                        title="t", pose={"point": [0.5, 0.0, 0.0], "normal": [0, 0, 1.0]})
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]
