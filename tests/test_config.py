import dataclasses
from pathlib import Path

import pytest

from rocksight.config import RocksightConfig, load_config, to_toml
from rocksight.errors import InputError

REPO = Path(__file__).resolve().parents[1]


def test_default_toml_is_the_defaults():
    # configs/default.toml is generated from the dataclasses: regenerate it with
    # `rocksight config > configs/default.toml` when a default changes.
    assert (REPO / "configs" / "default.toml").read_text(encoding="utf-8") == to_toml(RocksightConfig())


def test_default_toml_loads_back_to_the_defaults():
    assert load_config(REPO / "configs" / "default.toml") == RocksightConfig()


def test_every_field_has_a_doc():
    config = RocksightConfig()
    for section in dataclasses.fields(config):
        for f in dataclasses.fields(getattr(config, section.name)):
            assert f.metadata.get("doc"), f"{section.name}.{f.name} has no doc"


def test_overlay_keeps_other_defaults(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[segmentation]\nmax_normal_angle = 12\n")
    config = load_config(path)
    assert config.segmentation.max_normal_angle == 12.0
    assert isinstance(config.segmentation.max_normal_angle, float)
    assert config.sampling == RocksightConfig().sampling


@pytest.mark.parametrize(
    "text, problem",
    [
        ("[segmentation]\nbogus = 1\n", "unknown config key segmentation.bogus"),
        ("[nosuch]\nx = 1\n", "unknown config key nosuch"),
        ("[segmentation]\nrounds = 'many'\n", "segmentation.rounds must be int"),
        ("[segmentation\n", "not valid TOML"),
        ("segmentation = 3\n", "must be a table"),
    ],
)
def test_bad_config_names_file_and_problem(tmp_path, text, problem):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError) as err:
        load_config(path)
    assert problem in str(err.value)
    assert str(path) in str(err.value)


def test_missing_config_file(tmp_path):
    with pytest.raises(InputError, match="config file not found"):
        load_config(tmp_path / "none.toml")


def _non_default(value):
    """A value of the same type that differs from ``value`` (and stays valid for the components)."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 3
    if isinstance(value, float):
        return value * 0.9 if value >= 0.5 else value + 0.05  # never a fixed point; shares stay in [0, 1]
    if isinstance(value, list):
        return [_non_default(float(v)) for v in value]
    raise AssertionError(f"no non-default for {value!r}")


@pytest.mark.parametrize("section, component, degrees", [
    ("segmentation", "rocksight.segmentation.multimodal.RockSegmenter",
     ("max_normal_angle", "flank_normal_angle", "max_trunk_axis_angle", "steep_angle", "heap_min_slope",
      "heap_band_min_slope", "heap_band_max_slope", "foot_min_tilt")),
    ("baseline", "rocksight.segmentation.baseline.RegionGrowingBaseline", ("smoothness_angle",)),
    ("gravity", "rocksight.segmentation.gravity.GravityFrame", ()),
])
def test_every_key_reaches_its_component(section, component, degrees):
    # every key of the section set to a non-default value must show up, converted, on the built component:
    # a key the component ignores (as min_steep_fraction and min_cluster_area once were) fails here
    import importlib
    import math

    import numpy as np

    module, name = component.rsplit(".", 1)
    cls = getattr(importlib.import_module(module), name)
    cfg = getattr(RocksightConfig(), section)
    changed = {}
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if isinstance(value, str):
            new = {"cloud_frame": "world"}[f.name]
        else:
            new = _non_default(value)
        assert new != value, f.name
        changed[f.name] = new
    built = cls.from_config(dataclasses.replace(cfg, **changed))
    for key, value in changed.items():
        got = getattr(built, key)
        want = math.radians(value) if key in degrees else value
        if isinstance(want, list):
            want = np.asarray(want, dtype=float)
            if key in ("base_up", "cloud_up"):
                want = want / np.linalg.norm(want)
            np.testing.assert_allclose(np.asarray(got, dtype=float), want, err_msg=key)
        else:
            assert got == pytest.approx(want), key


def test_lidar_only_and_planner_keys_reach_their_components(tmp_path):
    # keys wired one by one (not by kwargs_from_config): a TOML value must change the built object
    import numpy as np

    from rocksight.io.sequences.base import LidarCalibration, RigCalibration
    from rocksight.mapping.odometry import LOdometry
    from rocksight.sampling.arm import Arm
    from rocksight.sampling.planner import SamplingPlanner

    path = tmp_path / "c.toml"
    path.write_text("[mapping]\nlo_hold_matches = false\n\n[sampling]\nmin_relief = 0.07\n")
    config = load_config(path)
    calib = RigCalibration(lidar=LidarCalibration(T_imu_lidar=np.eye(4)))
    assert LOdometry.from_config(RocksightConfig().mapping, calib).hold_matches is True
    assert LOdometry.from_config(config.mapping, calib).hold_matches is False
    assert SamplingPlanner.from_config(config, arm=Arm()).min_relief == pytest.approx(0.07)
    assert SamplingPlanner.from_config(RocksightConfig(), arm=Arm()).min_relief == pytest.approx(0.04)


@pytest.mark.parametrize("section, component", [
    ("segmentation", "rocksight.segmentation.multimodal.RockSegmenter"),
    ("baseline", "rocksight.segmentation.baseline.RegionGrowingBaseline"),
    ("gravity", "rocksight.segmentation.gravity.GravityFrame"),
])
def test_constructor_defaults_are_the_config_defaults(section, component):
    # a component built without the config (RockSegmenter() in a script or a test) must behave as the CLI's:
    # every constructor default equals its config field's default (min_log_slenderness once read 4.0 against 3.5)
    import importlib
    import inspect

    import numpy as np

    module, name = component.rsplit(".", 1)
    cls = getattr(importlib.import_module(module), name)
    built = cls.from_config(getattr(RocksightConfig(), section))
    plain = cls()
    for key, p in inspect.signature(cls.__init__).parameters.items():
        if key == "self" or p.default is inspect.Parameter.empty or not hasattr(built, key):
            continue
        a, b = getattr(plain, key), getattr(built, key)
        if isinstance(a, str) or isinstance(b, str) or isinstance(a, bool):
            assert a == b, key
        else:
            np.testing.assert_allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), rtol=1e-12,
                                       err_msg=key)
