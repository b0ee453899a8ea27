"""The paper's table 1 (§3.1): segmentation accuracy on S1-S3, region growing
against the multimodal method, rerun on simulated scenes with ground truth,
plus ablations of the multimodal method."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from rocksight.cloud import ColoredCloud
from rocksight.config import RocksightConfig
from rocksight.evaluation.metrics import segmentation_scores

# The paper's table 1: total points, region growing and its own method (accuracy, %).
PAPER_TABLE1 = {
    "S1": {"points": 96788, "region_growing": 36.81, "multimodal": 89.57},
    "S2": {"points": 92376, "region_growing": 35.72, "multimodal": 86.19},
    "S3": {"points": 101540, "region_growing": 31.64, "multimodal": 87.43},
}


def _geometry_only(config: RocksightConfig, cloud: ColoredCloud):
    # No colour at all: seeds and growth by geometry alone.
    return config, ColoredCloud(cloud.xyz, None, cloud.normals, cloud.attributes)


def _colour_only(config: RocksightConfig, cloud: ColoredCloud):
    # Growth ignores normals and seeds ignore roughness: colour and distance only.
    seg = dataclasses.replace(config.segmentation, max_normal_angle=180.0, use_roughness=False)
    return dataclasses.replace(config, segmentation=seg), cloud


def _one_round(config: RocksightConfig, cloud: ColoredCloud):
    # The paper's single round of K = 5 seeds.
    return dataclasses.replace(config, segmentation=dataclasses.replace(config.segmentation, rounds=1)), cloud


ABLATIONS: dict[str, Callable] = {
    "geometry only": _geometry_only,
    "colour only": _colour_only,
    "one seeding round": _one_round,
}


@dataclass
class Table1Row:
    preset: str
    seed: int
    points: int
    true_rock: int
    scores: dict = field(default_factory=dict)   # method -> SegmentationScores.as_dict()
    seconds: dict = field(default_factory=dict)  # method -> segmentation time


def run_table1(config: RocksightConfig | None = None, *, presets=("S1", "S2", "S3"), seed: int = 0,
               ablations: bool = True, on_step: Callable[[str], None] | None = None) -> list[Table1Row]:
    """Simulate each preset, segment it with the baseline, the multimodal method
    and (optionally) its ablations, and score each against the truth."""
    from rocksight.pipeline import make_segmenter
    from rocksight.simulation import simulate_scene

    config = config or RocksightConfig()
    rows = []
    for preset in presets:
        if on_step:
            on_step(f"simulating {preset}")
        scene = simulate_scene(preset, seed=seed)
        row = Table1Row(preset, seed, len(scene.cloud), int(scene.label.sum()))
        runs = [("region growing", config, scene.cloud, "region-growing"),
                ("multimodal", config, scene.cloud, "multimodal")]
        if ablations:
            for name, ablate in ABLATIONS.items():
                runs.append((name, *ablate(config, scene.cloud), "multimodal"))
        for name, run_config, cloud, method in runs:
            if on_step:
                on_step(f"{preset}: {name}")
            start = time.perf_counter()
            result = make_segmenter(run_config, method).segment(cloud)
            row.seconds[name] = time.perf_counter() - start
            row.scores[name] = segmentation_scores(result.label, scene.label).as_dict()
        rows.append(row)
    return rows


def table1_as_dict(rows: list[Table1Row]) -> dict:
    return {"rows": [dataclasses.asdict(r) for r in rows], "paper": PAPER_TABLE1}
