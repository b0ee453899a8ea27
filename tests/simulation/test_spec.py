"""SceneSpec validation, presets, dict round trip."""

import json

import pytest

from rocksight.simulation import PRESETS, SceneSpec, preset_spec


def test_presets_listed_and_resolvable():
    assert PRESETS[:3] == ["S1", "S2", "S3"]
    assert {"low_sun", "soil_like_rock", "heavy_vegetation", "noisy"} <= set(PRESETS)
    for name in PRESETS:
        assert preset_spec(name).name == name


def test_paper_point_counts():
    assert [preset_spec(n).n_points for n in ("S1", "S2", "S3")] == [96_788, 92_376, 101_540]


def test_presets_differ_as_described():
    s1, s2, s3 = (preset_spec(n) for n in ("S1", "S2", "S3"))
    assert s2.sun_elevation_deg[1] < s1.sun_elevation_deg[0]  # low evening sun
    assert s2.view_distance[0] > s1.view_distance[1]  # farther views
    assert s3.overcast[0] > s1.overcast[1] and s3.n_trees[0] >= 2  # overcast, under trees
    assert s3.view_yaw_offset_deg > 0  # oblique views
    assert preset_spec("noisy").range_noise == pytest.approx(0.03)
    assert preset_spec("low_sun").sun_elevation_deg[1] <= 12
    assert preset_spec("soil_like_rock").soil_rock_similarity[0] >= 0.8


def test_unknown_preset():
    with pytest.raises(ValueError, match="unknown scene preset"):
        preset_spec("S9")


def test_scalar_becomes_fixed_range():
    spec = SceneSpec(sun_elevation_deg=30, n_rocks=10)
    assert spec.sun_elevation_deg == (30.0, 30.0)
    assert spec.n_rocks == (10, 10)


@pytest.mark.parametrize(
    "changes",
    [
        {"sun_elevation_deg": (50, 40)},
        {"lithologies": ("granite", "marble")},
        {"scan_pattern": "raster"},
        {"range_noise": -0.01},
        {"n_points": 0},
        {"overcast": (0.0, 1.5)},
        {"extent": (0.0, 5.0)},
        {"n_rocks": (2.5, 4)},
    ],
)
def test_invalid_specs_rejected(changes):
    with pytest.raises(ValueError):
        SceneSpec(**changes)


def test_dict_round_trip_through_json():
    spec = preset_spec("S3")
    back = SceneSpec.from_dict(json.loads(json.dumps(spec.to_dict())))
    assert back == spec
    with pytest.raises(ValueError, match="unknown"):
        SceneSpec.from_dict({"nonsense": 1})
