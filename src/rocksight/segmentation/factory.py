"""Segmenters built from the config: one factory for the CLI, the pipelines and evaluation/.

``kwargs_from_config`` maps *every* field of a config section onto the keyword
of the same name of a component's constructor (degrees converted to radians
for the fields named), so a TOML key can never be silently ignored: a field
with no matching keyword is a ``TypeError`` at construction, caught by the
tests, not a value that quietly does nothing.
"""

from __future__ import annotations

import dataclasses
import math

from rocksight.errors import InputError

METHODS = ("multimodal", "region-growing")


def kwargs_from_config(cfg, *, degrees: tuple[str, ...] = ()) -> dict:
    """{field name: value} for every field of the dataclass ``cfg``; the fields in ``degrees`` in radians."""
    out = {}
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        out[f.name] = math.radians(value) if f.name in degrees else value
    return out


def make_segmenter(config, method: str = "multimodal"):
    """The segmenter named by ``method``, built from a :class:`rocksight.config.RocksightConfig`."""
    if method == "multimodal":
        from rocksight.segmentation.multimodal import RockSegmenter

        return RockSegmenter.from_config(config.segmentation)
    if method == "region-growing":
        from rocksight.segmentation.baseline import RegionGrowingBaseline

        return RegionGrowingBaseline.from_config(config.baseline)
    raise InputError(f"unknown method {method!r}: choose one of {', '.join(METHODS)}")
