"""Imports every command module so each registers itself."""

from rocksight.cli import config_cmd, demo, evaluate, map, pose, run, segment, simulate  # noqa: F401
