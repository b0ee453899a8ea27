"""The sampling-pose experiment (paper §3.2, table 2), on simulated close-range views.

Each case is one procedural rock seen from about 0.7 m by the simulated depth
sensor of ``rocksight.simulation.closerange`` (its noise model is stated
there). The planner runs on the cloud exactly as ``rocksight pose`` would
(clusters from the ground-truth rock mask by default, the paper's experiment
hand-picks points on a known rock; or from the segmenter with
``segment=True``), with an arm base placed on the ground 0.6 m from the rock
so the kinematic check is a real one. For the chosen point:

- position error (3.2): distance from the predicted point to the true surface
  point on the same view ray (what "the tool touches the point" measures);
- normal error (3.3): angle between the predicted outward normal and the true
  surface normal averaged (area-weighted) over the sampler's footprint around
  that true point;
- "on rock": the view ray through the predicted point hits the rock mesh.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from rocksight.evaluation.metrics import normal_error_deg, position_error

__all__ = ["Table2Row", "Table2Result", "run_table2", "format_table2", "PAPER_POSITION_CM", "PAPER_NORMAL_DEG"]

PAPER_POSITION_CM = 0.696
PAPER_NORMAL_DEG = 1.44


@dataclass(frozen=True)
class Table2Row:
    case: int
    seed: int
    status: str
    on_rock: bool
    position_error_m: float
    normal_error_deg: float
    distance_m: float  # camera to the chosen point
    candidates_tried: int
    reachable: bool


@dataclass(frozen=True)
class Table2Result:
    rows: tuple[Table2Row, ...]
    footprint_radius: float

    @property
    def scored(self) -> list[Table2Row]:
        return [r for r in self.rows if np.isfinite(r.position_error_m)]

    @property
    def mean_position_error_m(self) -> float:
        s = self.scored
        return float(np.mean([r.position_error_m for r in s])) if s else float("nan")

    @property
    def mean_normal_error_deg(self) -> float:
        s = self.scored
        return float(np.mean([r.normal_error_deg for r in s])) if s else float("nan")

    @property
    def all_on_rock(self) -> bool:
        return bool(self.rows) and all(r.on_rock for r in self.rows)

    def as_dict(self) -> dict:
        return {
            "rows": [asdict(r) for r in self.rows],
            "mean_position_error_cm": 100 * self.mean_position_error_m,
            "mean_normal_error_deg": self.mean_normal_error_deg,
            "all_on_rock": self.all_on_rock,
            "paper": {"mean_position_error_cm": PAPER_POSITION_CM, "mean_normal_error_deg": PAPER_NORMAL_DEG},
            "footprint_radius_m": self.footprint_radius,
        }


def run_table2(cases: int = 8, seed: int = 0, *, config=None, segment: bool = False,
               distance: float = 0.7) -> Table2Result:
    """Run the experiment on ``cases`` simulated views (case k uses seed ``seed + k``).

    Parameters
    ----------
    cases : int, >= 1
    seed : int
    config : RocksightConfig, optional (defaults)
    segment : bool
        Take the rock clusters from ``RockSegmenter`` instead of the ground truth.
    distance : float, metres
    """
    from rocksight.config import RocksightConfig
    from rocksight.sampling import SamplingPlanner
    from rocksight.simulation.closerange import rig_T_base_cam, simulate_closerange_view

    config = config or RocksightConfig()
    planner = SamplingPlanner.from_config(config)
    radius = config.sampling.footprint_radius
    rows = []
    for k in range(int(cases)):
        case_seed = int(seed) + k
        view = simulate_closerange_view(np.random.default_rng(case_seed), distance=distance)
        if segment:
            from rocksight.segmentation.factory import make_segmenter
            from rocksight.segmentation.gravity import GravityFrame

            # the view is in the camera frame and the hand-eye is known: "up" is the arm base's
            up, source = GravityFrame.from_config(config.gravity).resolve(T_base_cam=rig_T_base_cam(view))
            clusters = make_segmenter(config).segment(view.cloud, up=up, up_source=source).strike_cluster
        else:
            clusters = view.cloud.attributes["cluster"]
        plan = planner.plan(view.cloud, clusters, T_base_cam=rig_T_base_cam(view))
        if plan.point_cam is None:
            rows.append(Table2Row(k + 1, case_seed, plan.status, False, float("nan"), float("nan"), float("nan"),
                                  len(plan.candidates_tried), False))
            continue
        truth, on_rock = view.truth_along_ray(plan.point_cam)
        if not np.all(np.isfinite(truth)):
            rows.append(Table2Row(k + 1, case_seed, plan.status, False, float("nan"), float("nan"),
                                  float(np.linalg.norm(plan.point_cam)), len(plan.candidates_tried), plan.reachable))
            continue
        n_true = view.truth_normal(truth, radius)
        rows.append(Table2Row(
            case=k + 1, seed=case_seed, status=plan.status, on_rock=on_rock,
            position_error_m=position_error(plan.point_cam, truth),
            normal_error_deg=normal_error_deg(plan.normal_cam, n_true),
            distance_m=float(np.linalg.norm(plan.point_cam)),
            candidates_tried=len(plan.candidates_tried), reachable=plan.reachable,
        ))
    return Table2Result(tuple(rows), radius)


def format_table2(result: Table2Result) -> str:
    """Table 2 as text, with the paper's means beside ours."""
    lines = ["Table 2: sampling-point pose errors (simulated close-range views, ~0.7 m)",
             f"{'case':>4}  {'position error /m':>17}  {'normal error /deg':>17}  {'range /m':>8}  {'on rock':>7}  "
             f"{'tried':>5}  status"]
    for r in result.rows:
        lines.append(f"{r.case:>4}  {r.position_error_m:>17.4f}  {r.normal_error_deg:>17.2f}  {r.distance_m:>8.3f}  "
                     f"{'yes' if r.on_rock else 'NO':>7}  {r.candidates_tried:>5}  {r.status}")
    lines.append(f"mean position error: {100 * result.mean_position_error_m:.3f} cm   (paper: {PAPER_POSITION_CM} cm)")
    lines.append(f"mean normal error:   {result.mean_normal_error_deg:.2f} deg   (paper: {PAPER_NORMAL_DEG} deg)")
    lines.append(f"every chosen point on rock: {'yes' if result.all_on_rock else 'NO'}; "
                 f"normal truth averaged over a {100 * result.footprint_radius:.1f} cm footprint")
    return "\n".join(lines)
