"""Imports every command module so each registers itself."""

from rocksight.cli import config_cmd, demo, evaluate, pose, segment, simulate  # noqa: F401
