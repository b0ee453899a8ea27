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
from rocksight.segmentation.factory import make_segmenter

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
    # Growth ignores normals, seeds ignore roughness (any positive value passes),
    # no ground-surface prior: colour and distance only.
    seg = dataclasses.replace(config.segmentation, max_normal_angle=180.0, roughness_threshold=1e-12,
                              support_surface=False)
    return dataclasses.replace(config, segmentation=seg), cloud


def _one_round(config: RocksightConfig, cloud: ColoredCloud):
    # The paper's single round of K = 5 seeds.
    return dataclasses.replace(config, segmentation=dataclasses.replace(config.segmentation, rounds=1)), cloud


def _plain_paper(config: RocksightConfig, cloud: ColoredCloud):
    # The paper's method as written: one round of K seeds, global statistical
    # density threshold, no ground-surface prior.
    seg = dataclasses.replace(config.segmentation, rounds=1, support_surface=False, relative_density=False)
    return dataclasses.replace(config, segmentation=seg), cloud


ABLATIONS: dict[str, Callable] = {
    "geometry only": _geometry_only,
    "colour only": _colour_only,
    "one seeding round": _one_round,
    "plain paper": _plain_paper,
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
            # a simulated scene is in the gravity-aligned world frame: up = +z
            result = make_segmenter(run_config, method).segment(cloud, up=(0.0, 0.0, 1.0), up_source="cloud_frame")
            row.seconds[name] = time.perf_counter() - start
            row.scores[name] = segmentation_scores(result.label, scene.label).as_dict()
        rows.append(row)
    return rows


def table1_as_dict(rows: list[Table1Row]) -> dict:
    return {"rows": [dataclasses.asdict(r) for r in rows], "paper": PAPER_TABLE1}


def format_table1(rows: list[Table1Row]) -> str:
    """Table 1 as plain text: our rerun beside the paper's figures, then the ablations."""
    seed = rows[0].seed if rows else 0
    lines = [f"Table 1: segmentation accuracy A (3.1) on simulated S1-S3 (seed {seed}), paper's figures beside",
             f"{'set':4s}{'points':>8s}{'rock %':>8s} | {'RG acc %':>8s}{'RG IoU':>7s}{'paper RG':>9s} | "
             f"{'ours acc %':>10s}{'IoU':>7s}{'P':>7s}{'R':>7s}{'F1':>7s}{'paper':>7s}{'time s':>8s}"]
    for r in rows:
        rg, mm = r.scores["region growing"], r.scores["multimodal"]
        paper = PAPER_TABLE1.get(r.preset, {})
        lines.append(
            f"{r.preset:4s}{r.points:8d}{100 * r.true_rock / r.points:8.1f} | {100 * rg['accuracy']:8.2f}"
            f"{rg['rock_iou']:7.3f}{paper.get('region_growing', float('nan')):9.2f} | {100 * mm['accuracy']:10.2f}"
            f"{mm['rock_iou']:7.3f}{mm['precision']:7.3f}{mm['recall']:7.3f}{mm['f1']:7.3f}"
            f"{paper.get('multimodal', float('nan')):7.2f}{r.seconds['multimodal']:8.2f}")
    if len(rows) > 1:
        def mean_of(method: str, key: str) -> float:
            return sum(r.scores[method][key] for r in rows) / len(rows)

        mean = {m: mean_of(m, "accuracy") for m in ("region growing", "multimodal")}
        iou = {m: mean_of(m, "rock_iou") for m in ("region growing", "multimodal")}
        lines.append(f"{'mean':4s}{'':16s} | {100 * mean['region growing']:8.2f}{iou['region growing']:7.3f}"
                     f"{'':9s} | {100 * mean['multimodal']:10.2f}{iou['multimodal']:7.3f}")
    names = [n for n in (rows[0].scores if rows else {}) if n not in ("region growing", "multimodal")]
    if names:
        lines += ["", "Ablations of the multimodal method: accuracy % / rock IoU",
                  f"{'set':4s}" + "".join(f"{n:>20s}" for n in ["multimodal", *names])]
        for r in rows:
            lines.append(f"{r.preset:4s}" + "".join(
                f"{100 * r.scores[n]['accuracy']:13.2f} / {r.scores[n]['rock_iou']:.3f}"[-20:].rjust(20)
                for n in ["multimodal", *names]))
    return "\n".join(lines)
