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
