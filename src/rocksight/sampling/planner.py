"""SamplingPlanner: from rock clusters to a reachable sampling pose (paper §2.3, DESIGN §6.3).

Frames: the cloud is in the camera frame ``C``, or in a map/world frame when
``T_world_cam`` (the camera's pose in the cloud's frame) is given; the arm base
``B`` is reached with the hand-eye transform ``T_base_cam``. Identity
``T_base_cam`` (the default) means the camera frame *is* the arm base frame:
right for a cloud already expressed in the base frame, wrong for a raw camera
cloud of a real rig (pass the calibration then).

Cluster order (the documented policy, ``cluster_policy``):

- ``nearest`` (default): clusters by the distance of their centroid to the
  arm's shoulder (the centre of its work radius), nearest first: the rock the
  arm reaches most comfortably, with the least motion;
- ``largest``: most points first (the most prominent, best-measured rock);
- ``input``: ascending cluster id.

Under ``nearest`` and ``largest``, bodies come before surface patches: a
cluster whose points lie within ``min_relief`` (4 cm) of one plane
(``cluster_relief``) is tried only after every cluster that stands out of
its plane by more. At close range the segmenter takes patches of soil for
rock (stereo's layered stripes; 0.6-3.8 cm of relief), and the nearest of them
is often nearer the arm than the rock (6.8-34 cm): this order strikes the
rock. A flat-faced rock seen on one face only (a slab's top) is a patch
too; it is still struck when no body is found.

Search stages (``plan``), each only when the one before found no surface:

0. with ``candidate_policy = "seatable"`` (the default; "curvature" is the
   paper's method alone): the cluster's seatable candidates (flat, interior,
   upper half along gravity's up: ``candidates.rank_seatable``), every gate;
   of those that pass, the one whose footprint normal has the lowest
   standard error is struck first (the best-measured seat, not the first);
1. the paper's candidates (top curvature, nearest the centroid first) with
   every gate; under the seatable policy stages 0 and 1 run per cluster, so a
   rock whose seatable spots all fail is struck at a curvature candidate
   before the next cluster's spots are tried (the cluster order chooses the
   rock, the candidates the spot on it);
2. seats: up to six points 1.2-2.4 footprint radii around each candidate (one
   per azimuth sector about the view ray), every gate - the high-curvature
   candidates of an angular rock are its edges, where the footprint straddles
   a crease or the rock's silhouette, and the sampler seats next to them;
3. relaxed: the candidates without the normal-uncertainty and crease gates
   (a noisier sensor than the gates were set for), ordered by how little they
   violate them (the larger of normal SE / its gate and bend / its gate): the
   best-determined footprint first, not merely the first.

With the seatable policy and ``upper_from_ground`` (opt-in; on, the demo's mapped crop is struck off its rock), the seatable spots' and the seats'
"upper half of the cluster" is measured from the ground the cluster rests on (a plane fitted to the
lower envelope of the whole view round it, ``candidates.support_envelope``) as well as along gravity:
when growth has taken the soil and gravel round the rock into its cluster (on a tunable cluttered view,
the whole view, 70-95 % soil) and the ground slopes, the uphill soil is high along gravity but not
above the ground; the rock is.

With the seatable policy and ``standing_only`` (opt-in), a candidate of any stage that is not on
the part of its cluster standing out of the ground (below half the cluster's top above the support
surface fitted to the ground round it) is refused as ``low_on_cluster``.

Every candidate of every stage is in ``candidates_tried`` with its reason.

Work is shared between the stages (``_PlanCache``): a cluster's curvature
candidates and its background (the cloud points that can matter to its
footprints: the cone of view rays around it in a single view, its grown
bounding box in a map) are computed once, and each footprint's surface is
fitted once, the soft gates being applied per stage (``apply_gates``). The
RANSAC generator of a footprint is seeded with (``seed``, cluster, point
index), so a footprint's surface does not depend on which candidates were
tried before it.

Stand-off then strike: the arm first goes to the stand-off pose (the strike
orientation, ``standoff`` metres back along the normal), solved from the arm's
home configuration; the strike pose is then solved seeded from the stand-off
joints, so both lie on the same IK branch and the final straight move along
the normal is a small joint-space motion, not a reconfiguration.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from rocksight.cloud import ColoredCloud
from rocksight.errors import InputError
from rocksight.geometry.ransac import fit_plane_lsq
from rocksight.geometry.transforms import check_transform, invert, rotate_vectors, transform_points
from rocksight.sampling.arm import Arm
from rocksight.sampling.candidates import (rank_candidates, rank_seatable, support_envelope, support_floor,
                                           support_plane, upper_floor, upper_part)
from rocksight.sampling.frames import standoff_transform, target_transform
from rocksight.sampling.surface import apply_gates, surface_at
from rocksight.sampling.temporal import TemporalFilter

__all__ = ["SamplingPlanner", "SamplingPlan", "CandidateReport", "REASONS"]

#: Why a candidate can be rejected.
REASONS = {
    "too_few_points": "too few points under the sampler's footprint for a plane",
    "too_rough": "surface too rough for the sampler: RANSAC inlier ratio too low",
    "grazing_view": "surface seen too obliquely for a reliable depth",
    "off_rock": "the sampler's footprint is partly off the rock (soil or another rock under it)",
    "partial_footprint": "the footprint is not seen all round (occluded or at the rock's edge)",
    "normal_uncertain": "the footprint's mean normal is too uncertain (noise or relief under the sampler)",
    "creased_footprint": "an edge or a strong bend under the sampler: its plane and mean normal disagree",
    "low_on_cluster": "not on the part of the cluster standing out of the ground (soil or gravel grown with the rock)",
    "out_of_work_radius": "beyond the arm's work radius",
    "no_ik_solution": "no inverse-kinematics solution",
    "joint_limit": "inverse kinematics only solvable outside the joint limits",
}


@dataclass(frozen=True)
class CandidateReport:
    """One candidate the planner tried, and what became of it."""

    cluster: int
    rank: int  # 0 = the cluster's initial sampling point
    index: int  # point index in the input cloud
    point_cam: tuple[float, float, float]
    kappa: float
    accepted: bool
    reason: str  # "" when accepted, else a key of REASONS
    pose: str = ""  # "standoff" or "strike" for kinematic rejections
    detail: str = ""

    def as_dict(self) -> dict:
        return {
            "cluster": self.cluster, "rank": self.rank, "index": self.index,
            "point_cam": list(self.point_cam), "kappa": self.kappa, "accepted": self.accepted,
            "reason": self.reason, "pose": self.pose, "detail": self.detail,
        }


def _vec(v) -> list | None:
    return None if v is None else [float(x) for x in np.asarray(v).ravel()]


def _mat(T) -> list | None:
    return None if T is None else [[float(x) for x in row] for row in np.asarray(T)]


@dataclass(frozen=True, eq=False)
class SamplingPlan:
    """The planner's answer. Vectors are (3,) float64 (None when there is no surface point).

    ``status`` is "ok" (a reachable pose), "unreachable" (a surface point was
    found but no candidate passed the kinematic check: the geometry of the
    best one is reported, ``reachable`` is False), "no_surface" (clusters, but
    no candidate with a usable plane) or "no_rock" (no rock cluster).
    ``normal_se_deg`` is the footprint normal's standard error from its fit's
    own residuals: it assumes independent noise, so it understates the error
    where the noise is correlated over the footprint (block-matching stereo)
    or the points lie on two scan lines (a ring LiDAR). ``normal_uncertainty_deg``
    adds the footprint's bend and the spread of its normal over fit scales
    (``surface`` step 8): the figure to trust (on our close-range views the
    true error was within 2.45 x it in 89-100 % of strikes per sensor).
    """

    status: str
    message: str
    reachable: bool
    cluster: int | None = None
    index: int | None = None
    point_cam: np.ndarray | None = None
    normal_cam: np.ndarray | None = None
    approach_cam: np.ndarray | None = None
    point_base: np.ndarray | None = None
    normal_base: np.ndarray | None = None
    approach_base: np.ndarray | None = None
    T_target: np.ndarray | None = None
    T_standoff: np.ndarray | None = None
    joints: np.ndarray | None = None
    joints_standoff: np.ndarray | None = None
    joint_names: tuple[str, ...] = ()
    inlier_ratio: float | None = None
    roi_points: int | None = None
    roi_radius: float | None = None
    normal_se_deg: float | None = None
    normal_uncertainty_deg: float | None = None
    candidates_tried: tuple[CandidateReport, ...] = field(default_factory=tuple)
    T_base_cam: np.ndarray = field(default_factory=lambda: np.eye(4))
    T_world_cam: np.ndarray | None = None

    def as_dict(self, config: dict | None = None) -> dict:
        """The POSE.json fields of DESIGN §4 (plus diagnostics)."""
        out = {
            "status": self.status,
            "message": self.message,
            "point_cam": _vec(self.point_cam),
            "normal_cam": _vec(self.normal_cam),
            "approach_cam": _vec(self.approach_cam),
            "point_base": _vec(self.point_base),
            "normal_base": _vec(self.normal_base),
            "approach_base": _vec(self.approach_base),
            "T_target": _mat(self.T_target),
            "T_standoff": _mat(self.T_standoff),
            "reachable": bool(self.reachable),
            "joints": _vec(self.joints),
            "joints_standoff": _vec(self.joints_standoff),
            "joint_names": list(self.joint_names),
            "cluster": self.cluster,
            "point_index": self.index,
            "inlier_ratio": self.inlier_ratio,
            "roi_points": self.roi_points,
            "roi_radius": self.roi_radius,
            "normal_se_deg": self.normal_se_deg,
            "normal_uncertainty_deg": self.normal_uncertainty_deg,
            "candidates_tried": [c.as_dict() for c in self.candidates_tried],
            "T_base_cam": _mat(self.T_base_cam),
            "T_world_cam": _mat(self.T_world_cam),
        }
        if config is not None:
            out["config"] = config
        return out


def _patch_quality(patch) -> dict:
    """The plan's ``roi_radius`` (m: the footprint's support, grown on a sparse scan), ``normal_se_deg`` (the
    footprint normal's standard error from its fit's residuals; None where the RANSAC plane's normal was kept) and
    ``normal_uncertainty_deg`` (with the bend and the scale spread, see ``surface`` step 8; None likewise)."""
    se, u = float(patch.normal_se), patch.normal_uncertainty
    return {"roi_radius": float(patch.roi_radius),
            "normal_se_deg": float(np.degrees(se)) if np.isfinite(se) else None,
            "normal_uncertainty_deg": float(np.degrees(u)) if np.isfinite(u) else None}


class SamplingPlanner:
    """Sampling point, normal, T_target and joints from a segmented cloud.

    Parameters
    ----------
    arm : Arm or None
        The arm; None = the bundled Panda with default settings.
    curvature_radius, top_fraction, min_cluster_points, footprint_radius,
    min_roi_points, max_roi_growth, min_support_spread, ransac_threshold, ransac_iterations, min_inlier_ratio,
    standoff, candidate_spacing, max_candidates, cluster_policy, convex_only,
    max_view_angle, min_on_rock, max_normal_uncertainty, max_footprint_bend, candidate_policy, seed
        See ``SamplingConfig`` (lengths in metres, angles in degrees).
    up_base : (3,) float
        Gravity's up in the arm base frame (``GravityConfig.base_up``): the seatable
        candidates lie in the upper half of a cluster along it.
    min_relief : float, metres
        Clusters whose ``cluster_relief`` is below this are tried after the others
        (see the cluster order above).
    standing_only : bool
        With the seatable policy, every candidate of every stage (seatable, curvature, seats, relaxed)
        whose height above the support surface (the ground round its cluster,
        ``candidates.support_plane``) is below half the cluster's top (``candidates.support_floor``) is
        refused (``low_on_cluster``): the rock rises above the ground it rests on, a soil sheet or gravel
        grown into its cluster does not. The seatable spots' own upper-half rule, along gravity, counts
        the uphill soil of a sloping sheet as the cluster's upper part; this one measures from the ground.
        No effect when fewer than ``candidates.SUPPORT_MIN_POINTS`` ground points are near the cluster.
    upper_from_ground : bool
        With the seatable policy, the seatable spots' (and the seats') "upper part of the cluster" is measured
        from the ground the cluster rests on (``candidates.support_envelope``: a plane fitted to the lower
        envelope of the whole view round the cluster, its own points included), not along gravity: the
        candidates lie above half the cluster's top above that ground. Physical property: the rock stands
        out of the ground it rests on; soil and gravel grown into its cluster lie on the ground, and on
        sloping ground the uphill soil is high along gravity but not above the ground. Fooled as the
        envelope is (a rock covering most of the view round it, ground bending by more than the rock's height
        within 25 cm of it); falls back to gravity when the envelope cannot be fitted.
    """

    def __init__(
        self,
        arm: Arm | None = None,
        *,
        curvature_radius: float = 0.03,
        top_fraction: float = 0.10,
        min_cluster_points: int = 30,
        footprint_radius: float = 0.015,
        min_roi_points: int = 12,
        max_roi_growth: float = 4.0,
        min_support_spread: float = 0.05,
        ransac_threshold: float = 0.004,
        ransac_iterations: int = 200,
        min_inlier_ratio: float = 0.6,
        standoff: float = 0.10,
        candidate_spacing: float = 0.03,
        max_candidates: int = 10,
        cluster_policy: str = "nearest",
        convex_only: bool = True,
        max_view_angle: float = 75.0,
        min_on_rock: float = 0.9,
        max_normal_uncertainty: float | None = 1.0,
        max_footprint_bend: float | None = 8.0,
        candidate_policy: str = "seatable",
        up_base=(0.0, 0.0, 1.0),
        min_relief: float = 0.04,
        standing_only: bool = False,
        upper_from_ground: bool = False,
        seed: int = 0,
    ):
        if candidate_policy not in ("seatable", "curvature"):
            raise InputError(f"candidate_policy must be seatable or curvature, got {candidate_policy!r}")
        up_base = np.asarray(up_base, dtype=np.float64).ravel()
        if up_base.shape != (3,) or not np.all(np.isfinite(up_base)) or np.linalg.norm(up_base) == 0:
            raise InputError(f"up_base must be a non-zero 3-vector, got {up_base.tolist()}")
        self.candidate_policy = candidate_policy
        self.up_base = up_base / np.linalg.norm(up_base)
        if cluster_policy not in ("nearest", "largest", "input"):
            raise InputError(f"cluster_policy must be nearest, largest or input, got {cluster_policy!r}")
        if not 0.0 < top_fraction <= 1.0:
            raise InputError(f"top_fraction must be in (0, 1], got {top_fraction}")
        for name, value in (("curvature_radius", curvature_radius), ("footprint_radius", footprint_radius),
                            ("ransac_threshold", ransac_threshold)):
            if not value > 0:
                raise InputError(f"{name} must be > 0, got {value}")
        self.arm = arm if arm is not None else Arm()
        self.curvature_radius = float(curvature_radius)
        self.top_fraction = float(top_fraction)
        self.min_cluster_points = int(min_cluster_points)
        self.footprint_radius = float(footprint_radius)
        self.min_roi_points = int(min_roi_points)
        self.max_roi_growth = max(1.0, float(max_roi_growth))
        self.min_support_spread = max(0.0, float(min_support_spread))
        self.ransac_threshold = float(ransac_threshold)
        self.ransac_iterations = int(ransac_iterations)
        self.min_inlier_ratio = float(min_inlier_ratio)
        self.standoff = float(standoff)
        self.candidate_spacing = float(candidate_spacing)
        self.max_candidates = max(1, int(max_candidates))
        self.cluster_policy = cluster_policy
        self.convex_only = bool(convex_only)
        self.max_view_angle = float(np.radians(max_view_angle))
        self.min_on_rock = float(min_on_rock)
        self.max_normal_se = (None if max_normal_uncertainty is None or max_normal_uncertainty <= 0
                              else float(np.radians(max_normal_uncertainty)))
        self.max_bend = (None if max_footprint_bend is None or max_footprint_bend <= 0
                         else float(np.radians(max_footprint_bend)))
        self.min_relief = float(min_relief)
        self.standing_only = bool(standing_only)
        self.upper_from_ground = bool(upper_from_ground)
        self.seed = int(seed)

    @classmethod
    def from_config(cls, cfg, arm: Arm | None = None) -> SamplingPlanner:
        """From a ``RocksightConfig`` (its ``sampling`` and ``arm`` sections) or a ``SamplingConfig``."""
        sampling = getattr(cfg, "sampling", cfg)
        if arm is None:
            arm = Arm.from_config(cfg.arm) if hasattr(cfg, "arm") else Arm()
        return cls(
            arm,
            curvature_radius=sampling.curvature_radius,
            top_fraction=sampling.top_fraction,
            min_cluster_points=sampling.min_cluster_points,
            footprint_radius=sampling.footprint_radius,
            min_roi_points=sampling.min_roi_points,
            max_roi_growth=sampling.max_roi_growth,
            min_support_spread=sampling.min_support_spread,
            ransac_threshold=sampling.ransac_threshold,
            ransac_iterations=sampling.ransac_iterations,
            min_inlier_ratio=sampling.min_inlier_ratio,
            standoff=sampling.standoff,
            candidate_spacing=sampling.candidate_spacing,
            max_candidates=sampling.max_candidates,
            cluster_policy=sampling.cluster_policy,
            convex_only=sampling.convex_only,
            max_view_angle=sampling.max_view_angle,
            min_on_rock=sampling.min_on_rock,
            max_normal_uncertainty=sampling.max_normal_uncertainty,
            max_footprint_bend=sampling.max_footprint_bend,
            candidate_policy=sampling.candidate_policy,
            min_relief=sampling.min_relief,
            standing_only=sampling.standing_only,
            upper_from_ground=sampling.upper_from_ground,
            up_base=cfg.gravity.base_up if hasattr(cfg, "gravity") else (0.0, 0.0, 1.0),
            seed=sampling.seed,
        )

    # -- the method -------------------------------------------------------------------

    def plan(
        self,
        cloud: ColoredCloud | np.ndarray,
        cluster_ids: np.ndarray,
        *,
        T_base_cam: np.ndarray | None = None,
        T_world_cam: np.ndarray | None = None,
        temporal: TemporalFilter | None = None,
    ) -> SamplingPlan:
        """Plan the sampling pose.

        Parameters
        ----------
        cloud : ColoredCloud or (N, 3) float64, metres
            In the camera frame, or in the frame of ``T_world_cam``.
        cluster_ids : (N,) int
            Rock cluster of each point, -1 for non-rock.
        T_base_cam : (4, 4), optional
            Hand-eye calibration (camera into arm base); identity when None.
        T_world_cam : (4, 4), optional
            Camera pose in the cloud's frame; None = the cloud is in the camera frame.
        temporal : TemporalFilter, optional
            For a stream of frames: the initial sampling point of the first
            cluster (in the cloud's frame) goes through this filter and the
            stable point replaces it. Fallback candidates are not filtered.
        """
        xyz = cloud.xyz if isinstance(cloud, ColoredCloud) else np.asarray(cloud, dtype=np.float64)
        ids = np.asarray(cluster_ids).ravel()
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise InputError(f"cloud must be (N, 3), got {xyz.shape}")
        if len(ids) != len(xyz):
            raise InputError(f"cluster_ids has {len(ids)} entries, cloud has {len(xyz)} points")
        T_base_cam = np.eye(4) if T_base_cam is None else _transform(T_base_cam, "T_base_cam")
        T_world_cam = None if T_world_cam is None else _transform(T_world_cam, "T_world_cam")
        # Frames: everything is computed in the camera frame (view rays from the origin;
        # the result does not depend on the frame the cloud came in).
        T_cam_cloud = np.eye(4) if T_world_cam is None else invert(T_world_cam)
        if T_world_cam is not None:
            xyz = transform_points(T_cam_cloud, xyz)
        camera_centre = np.zeros(3)
        frames = dict(T_base_cam=T_base_cam, T_world_cam=T_world_cam, joint_names=tuple(self.arm.joint_names))

        finite = np.isfinite(xyz).all(axis=1)
        # 1. Rock clusters, in the policy's order.
        order = self._cluster_order(xyz, ids, T_base_cam)
        if not order:
            return SamplingPlan("no_rock", "no rock cluster in the cloud", False, **frames)

        # A cloud in the camera frame is one view from its origin: rays through a footprint that see past
        # it reveal a silhouette. A map (T_world_cam given) was seen from many places: no such test.
        # Per-plan cache: a cluster's candidates and background, and each footprint's fit (before the soft
        # gates), are computed once and shared by the search stages.
        cache = _PlanCache(xyz=xyz, finite=finite, single_view=T_world_cam is None,
                           reach=self.max_roi_growth * self.footprint_radius,
                           ground=finite & (ids < 0) if self.standing_only else None,
                           scene=finite if self.upper_from_ground and self.candidate_policy == "seatable" else None)
        search = dict(xyz=xyz, order=order, finite=finite, camera_centre=camera_centre, T_cam_cloud=T_cam_cloud,
                      T_base_cam=T_base_cam, frames=frames, cache=cache)
        plan = None
        if self.candidate_policy == "seatable":
            # 0. Per cluster, in the policy's order: flat, interior spots on the rock's upper half (the
            #    best-measured footprint first), then the paper's curvature candidates of the same cluster,
            #    every gate on. The cluster order says which rock to sample, the candidates where on it: a
            #    rock whose seatable spots all fail the surface gates (a noisy map, where the normal gate
            #    rejects most footprints) is struck at a curvature candidate before the next cluster is
            #    tried; one whose seatable surfaces are all out of reach is left for the next.
            cache.up = rotate_vectors(invert(T_base_cam), self.up_base)
            for k, item in enumerate(order):
                one = {**search, "order": [item]}
                stage = self._search(**one, temporal=temporal if k == 0 else None, mode="seatable")
                plan = stage if plan is None else _merge(plan, stage, "")
                if plan.status == "ok":
                    return plan
                if stage.status == "unreachable":  # surfaces, but out of the arm's reach: no spot on it will do
                    continue
                paper = self._search(**one, temporal=None, mode="gated")
                plan = _merge(plan, paper, " (the paper's curvature candidates: no seatable candidate passed "
                                           "every check)")
                if plan.status == "ok":
                    return plan
        else:
            # 2-6. The paper's candidates, every gate on.
            plan = self._search(**search, temporal=temporal, mode="gated")
        soft = ("normal_uncertain", "creased_footprint", "partial_footprint", "grazing_view")
        if plan.status != "ok" and any(c.reason in soft for c in plan.candidates_tried):
            # High-curvature candidates of an angular rock sit on its edges, where the
            # sampler cannot seat and the far facet is hidden: look for a seat next to
            # each one (a footprint that passes every gate, 1.2-2.4 footprints away).
            plan = _merge(plan, self._search(**search, temporal=None, mode="seats"),
                          " (a seat next to a candidate: no candidate itself passed the gates)")
        if (plan.status != "ok" and (self.max_normal_se is not None or self.max_bend is not None)
                and any(c.reason in ("normal_uncertain", "creased_footprint") for c in plan.candidates_tried)):
            # A noisier sensor, or a more angular rock, than the gates were set for:
            # search again without them rather than give no pose at all, best-determined
            # footprint first (the earlier searches stay in the report).
            # With the seatable policy the relaxed search looks at the seatable spots first: the least
            # violating footprint of the whole cluster is otherwise a flat one, and on a cluster that
            # grew into the soil round the rock the flattest footprints are the soil's.
            stages = ("relaxed seatable", "relaxed") if self.candidate_policy == "seatable" else ("relaxed",)
            for mode in stages:
                plan = _merge(plan, self._search(**search, temporal=None, mode=mode),
                              " (normal-uncertainty and crease gates relaxed: no candidate passed them; "
                              + ("the least violating seatable footprint first)" if mode == "relaxed seatable"
                                 else "the least violating footprint first)"))
                if plan.status == "ok":
                    break
        return plan

    def _search(self, *, xyz, order, finite, camera_centre, T_cam_cloud, T_base_cam, frames, temporal,
                mode: str, cache: _PlanCache) -> SamplingPlan:
        """Candidates of each cluster in order, until one passes every check.

        ``mode``: "gated" (the candidates, every gate), "seats" (points next to
        each candidate, every gate), "relaxed" (the candidates without the
        normal-uncertainty and crease gates, ordered by how little they violate
        them), "relaxed seatable" (the same for the seatable candidates) or
        "seatable" (the seatable candidates, every gate, ordered by their
        footprint normal's standard error).
        """
        reports: list[CandidateReport] = []
        fallback = []  # the first surface point when nothing is reachable
        gates = not mode.startswith("relaxed")

        def attempt(report, cluster, members, j, patch):
            # 5. Into the arm base; tool frame, T_target and stand-off (2.21).
            geometry = self._geometry(patch, T_base_cam)
            if not fallback:
                fallback.append((cluster, int(members[j]), patch, geometry))
            # 6. Kinematic correction: work radius, then stand-off IK, then strike IK.
            ok, reason, pose, detail, q_standoff, q_strike = self._reach(geometry["T_standoff"], geometry["T_target"])
            report = dict(report)
            seat = report.pop("_seat", "")
            reports.append(CandidateReport(**report, accepted=ok, reason=reason, pose=pose,
                                           detail=f"{seat}; {detail}" if seat else detail))
            if not ok:
                return None
            return SamplingPlan("ok", f"reachable sampling point on cluster {cluster}", True,
                                cluster=int(cluster), index=int(members[j]), joints=q_strike,
                                joints_standoff=q_standoff, inlier_ratio=patch.inlier_ratio,
                                roi_points=patch.roi_points, candidates_tried=tuple(reports),
                                **_patch_quality(patch), **geometry, **frames)

        for k, (cluster, members) in enumerate(order):
            pts, background, cands, pts_range, background_range = cache.cluster(cluster, members, self._rank)
            if mode in ("seatable", "relaxed seatable"):
                cands = cache.seatable(cluster, pts, self._rank_seatable)
            trials = []  # (rank, index into pts, kappa, centre, seat note)
            for rank, (j, kappa) in enumerate(zip(cands.index, cands.kappa)):
                centre = pts[j]
                # 3. Temporal filter of the initial sampling point (2.17).
                #    It runs in the cloud's frame (the map frame for a walking robot).
                if temporal is not None and k == 0 and rank == 0:
                    T_cloud_cam = invert(T_cam_cloud)
                    centre = transform_points(T_cam_cloud, temporal.update(transform_points(T_cloud_cam, centre)))
                if mode == "seats":
                    seats = self._seats(pts, centre, camera_centre)
                    if self.candidate_policy == "seatable":
                        # Seats on the cluster's upper part only, as the seatable spots: on a cluster grown into
                        # the soil round the rock, a seat next to a candidate on the rock's foot is soil.
                        seats = seats[cache.upper(cluster, pts, seats)]
                    trials += [(rank, int(s), kappa, pts[s], f"seat {100 * np.linalg.norm(pts[s] - centre):.1f} cm "
                                f"from candidate {rank}") for s in seats]
                else:
                    trials.append((rank, int(j), kappa, centre, ""))
            low = set()
            if self.candidate_policy == "seatable" and self.standing_only and cache.support(cluster, pts) is not None:
                # The rock rises above the ground it rests on; a soil sheet or gravel grown with it does not.
                heights, floor = cache.standing(cluster, pts)
                low = {t[1] for t in trials if heights[t[1]] < floor}
            passed = []
            for rank, j, kappa, centre, seat in trials:
                report = dict(cluster=int(cluster), rank=rank, index=int(members[j]),
                              point_cam=tuple(float(v) for v in centre), kappa=float(kappa))
                if j in low:  # heights, floor: the cluster's (above)
                    reports.append(CandidateReport(**report, accepted=False, reason="low_on_cluster",
                                                   detail=(seat + "; " if seat else "") +
                                                   f"{100 * heights[j]:.1f} cm above the ground, the cluster's "
                                                   f"upper part starts at {100 * floor:.1f} cm"))
                    continue
                # 4. The plane under the sampler's footprint, normal towards the sensor (2.18-2.20),
                #    fitted once per footprint; the soft gates are applied per stage.
                #    The crease gate goes into the fit (a creased footprint skips the finer normal
                #    estimate); the relaxed stage refits the footprints it rejected.
                key = (int(cluster), int(j), np.asarray(centre, dtype=np.float64).tobytes())
                patch = cache.patches.get(key)
                if patch is not None and not gates and patch.reason == "creased_footprint":
                    patch = None
                if patch is None:
                    patch = surface_at(pts, centre, camera_centre, footprint_radius=self.footprint_radius,
                                       threshold=self.ransac_threshold, iterations=self.ransac_iterations,
                                       min_inlier_ratio=self.min_inlier_ratio, min_points=self.min_roi_points,
                                       max_roi_growth=self.max_roi_growth,
                                       min_spread=self.min_support_spread,
                                       rng=np.random.default_rng([self.seed, int(cluster), int(members[j])]),
                                       max_view_angle=self.max_view_angle, background=background,
                                       min_on_rock=self.min_on_rock, max_normal_se=None,
                                       max_bend=self.max_bend if gates else None,
                                       see_through=cache.single_view, xyz_range=pts_range,
                                       background_range=background_range)
                    cache.patches[key] = patch
                if gates:
                    patch = apply_gates(patch, max_normal_se=self.max_normal_se, max_bend=self.max_bend)
                if not patch.ok:
                    reports.append(CandidateReport(**report, accepted=False, reason=patch.reason,
                                                   detail=(seat + "; " if seat else "") + patch.detail))
                    continue
                if seat:
                    report["_seat"] = seat
                if not gates:
                    passed.append((self._violation(patch), len(passed), report, j, patch))
                    continue
                if mode == "seatable":
                    se = patch.normal_se if np.isfinite(patch.normal_se) else np.inf
                    passed.append((se, len(passed), report, j, patch))
                    continue
                plan = attempt(report, cluster, members, j, patch)
                if plan is not None:
                    return plan
            # Relaxed: the footprints that violate the soft gates least first; seatable: the best-measured first.
            for _, _, report, j, patch in sorted(passed, key=lambda t: (t[0], t[1])):
                plan = attempt(report, cluster, members, j, patch)
                if plan is not None:
                    return plan
        if not fallback:
            return SamplingPlan("no_surface", "rock found, but no candidate has a surface the sampler can strike",
                                False, candidates_tried=tuple(reports), **frames)
        cluster, index, patch, geometry = fallback[0]
        return SamplingPlan("unreachable", "rock found, but no candidate is reachable by the arm; "
                            "the first candidate with a usable surface is reported", False,
                            cluster=int(cluster), index=index, inlier_ratio=patch.inlier_ratio,
                            roi_points=patch.roi_points, candidates_tried=tuple(reports), **_patch_quality(patch),
                            **geometry, **frames)

    def _rank(self, pts):
        return rank_candidates(pts, radius=self.curvature_radius, top_fraction=self.top_fraction,
                               spacing=self.candidate_spacing, max_candidates=self.max_candidates,
                               viewpoint=np.zeros(3), convex_only=self.convex_only)

    def _rank_seatable(self, pts, up, support=None):
        return rank_seatable(pts, radius=self.curvature_radius, spacing=self.candidate_spacing,
                             max_candidates=self.max_candidates, up=up, viewpoint=np.zeros(3), support=support)

    def _violation(self, patch) -> float:
        """How far a footprint is outside the soft gates: the larger of (normal SE / its gate, bend / its gate)."""
        se = patch.normal_se if np.isfinite(patch.normal_se) else np.inf
        v_se = se / self.max_normal_se if self.max_normal_se is not None else 0.0
        v_bend = patch.bend / self.max_bend if self.max_bend is not None else 0.0
        return float(max(v_se, v_bend))

    def _seats(self, pts, centre, camera_centre, sectors: int = 6) -> np.ndarray:
        """Up to ``sectors`` points of the cluster around ``centre``, 1.2-2.4 footprint radii away, one per
        azimuth sector about the view ray (the one nearest 1.8 radii in each): where the sampler could seat
        next to a candidate that sits on an edge."""
        R = self.footprint_radius
        q = pts - centre
        d = np.linalg.norm(q, axis=1)
        ring = np.flatnonzero((d >= 1.2 * R) & (d <= 2.4 * R))
        if len(ring) == 0:
            return ring
        u = centre - camera_centre
        u = u / np.linalg.norm(u)
        ref = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        a = ref - (ref @ u) * u
        a /= np.linalg.norm(a)
        b = np.cross(u, a)
        phi = np.arctan2(q[ring] @ b, q[ring] @ a)
        sector = np.minimum(((phi + np.pi) / (2 * np.pi) * sectors).astype(int), sectors - 1)
        cost = np.abs(d[ring] - 1.8 * R)
        out = []
        for s in range(sectors):
            m = np.flatnonzero(sector == s)
            if len(m):
                out.append(ring[m[np.argmin(cost[m])]])
        return np.asarray(out, dtype=np.int64)

    # -- steps ------------------------------------------------------------------------

    def _cluster_order(self, xyz, ids, T_base_cam) -> list[tuple[int, np.ndarray]]:
        finite = np.isfinite(xyz).all(axis=1)
        rock = (ids >= 0) & finite
        if not rock.any():
            return []
        members_sorted = np.flatnonzero(rock)
        members_sorted = members_sorted[np.argsort(ids[members_sorted], kind="stable")]
        labels, starts, counts = np.unique(ids[members_sorted], return_index=True, return_counts=True)
        groups = [(int(c), members_sorted[s:s + n]) for c, s, n in zip(labels, starts, counts)
                  if n >= self.min_cluster_points]
        if self.cluster_policy == "input":
            return groups
        # Bodies before surface patches (both policies): a cluster whose points all lie within a few
        # centimetres of one plane is a patch of soil or a rock's flat face, not a rock standing out.
        flat = [cluster_relief(xyz[m]) < self.min_relief for _, m in groups]
        if self.cluster_policy == "largest":
            key = [(f, -len(m), c) for f, (c, m) in zip(flat, groups)]
        else:  # nearest
            centre, _ = self.arm.work_radius
            key = [(f, float(np.linalg.norm(transform_points(T_base_cam, xyz[m].mean(axis=0)) - centre)), c)
                   for f, (c, m) in zip(flat, groups)]
        return [g for _, g in sorted(zip(key, groups), key=lambda t: t[0])]

    def _geometry(self, patch, T_base_cam) -> dict:
        point_cam = patch.point
        normal_cam = patch.normal / np.linalg.norm(patch.normal)
        point_base = transform_points(T_base_cam, point_cam)
        normal_base = rotate_vectors(T_base_cam, normal_cam)
        normal_base = normal_base / np.linalg.norm(normal_base)
        T_target = target_transform(point_base, -normal_base)
        return dict(point_cam=point_cam, normal_cam=normal_cam, approach_cam=-normal_cam,
                    point_base=point_base, normal_base=normal_base, approach_base=-normal_base,
                    T_target=T_target, T_standoff=standoff_transform(T_target, self.standoff))

    def _reach(self, T_standoff, T_target):
        arm = self.arm
        centre, radius = arm.work_radius
        for pose, T in (("strike", T_target), ("standoff", T_standoff)):
            dist = float(np.linalg.norm(T[:3, 3] - centre))
            if dist > radius:
                return (False, "out_of_work_radius", pose,
                        f"tool tip {dist:.3f} m from the arm's shoulder, work radius {radius:.3f} m", None, None)
        first = arm.ik(T_standoff)
        if not first.success:
            return False, first.reason, "standoff", _ik_detail(first), None, None
        second = arm.ik(T_target, q_seed=first.q)
        if not second.success:
            return False, second.reason, "strike", _ik_detail(second), first.q, None
        return True, "", "", f"IK: {first.iterations}+{second.iterations} iterations", first.q, second.q


class _PlanCache:
    """Work shared by the search stages of one ``plan`` call.

    Per cluster: its points, its curvature candidates, and the *background*
    the footprint tests need: the other points of the cloud that can matter to
    one of its footprints. In a single view (camera frame) that is the cone of
    view rays around the cluster widened by the largest footprint's angular
    size, which holds both the points near a footprint (off-rock test) and the
    points behind it on rays through it (see-through test); in a map, the
    cluster's bounding box grown by two largest footprint radii. The tests give
    the same answers as on the whole cloud, at a cost set by the cluster's
    neighbourhood instead of the cloud. Per footprint: the fitted patch before
    the soft gates.
    """

    def __init__(self, *, xyz: np.ndarray, finite: np.ndarray, single_view: bool, reach: float,
                 ground: np.ndarray | None = None, scene: np.ndarray | None = None):
        self.xyz, self.finite, self.single_view, self.reach = xyz, finite, single_view, float(reach)
        self.ground = None if ground is None else xyz[ground]  # (G, 3): the points in no cluster, or None
        self.scene = None if scene is None else xyz[scene]  # (S, 3): every finite point, for the envelope, or None
        self.envelopes: dict[int, tuple] = {}  # cluster -> (its envelope or None, the envelope's support_floor)
        self.supports: dict[int, object] = {}
        self.standings: dict[int, tuple] = {}
        self.clusters: dict[int, tuple] = {}
        self.seatables: dict[int, object] = {}
        self.floors: dict[int, float] = {}
        self.patches: dict[tuple, object] = {}
        self.up = np.array([0.0, 0.0, 1.0])  # gravity's up in the camera frame (set by ``plan``)
        self._range = None

    def cluster(self, cluster: int, members: np.ndarray, rank):
        """(points (M, 3), background (B, 3), candidates, ranges of both or None) of a cluster."""
        got = self.clusters.get(int(cluster))
        if got is None:
            pts = self.xyz[members]
            keep = self._background(members, pts)
            ranges = (self._range[members], self._range[keep]) if self._range is not None else (None, None)
            got = (pts, self.xyz[keep], rank(pts)) + ranges
            self.clusters[int(cluster)] = got
        return got

    def support(self, cluster: int, pts: np.ndarray):
        """The support surface under the cluster (``candidates.support_plane``), or None (not asked for, or too
        little ground round the cluster)."""
        key = int(cluster)
        if key not in self.supports:
            self.supports[key] = (None if self.ground is None else
                                  support_plane(pts, self.ground, self.up))
        return self.supports[key]

    def standing(self, cluster: int, pts: np.ndarray) -> tuple[np.ndarray, float]:
        """(heights (M,) of the cluster's points above its support surface, m; the height above which a point
        is on the part of the cluster standing out of the ground, ``support_floor``); needs ``support``."""
        got = self.standings.get(int(cluster))
        if got is None:
            h = self.support(cluster, pts).height(pts)
            got = self.standings[int(cluster)] = (h, support_floor(h))
        return got

    def envelope(self, cluster: int, pts: np.ndarray):
        """The ground under the cluster from the view's lower envelope (``candidates.support_envelope``), or None
        (not asked for, or not fitted)."""
        key = int(cluster)
        if key not in self.envelopes:
            support = None if self.scene is None else support_envelope(pts, self.scene, self.up)
            # with the height above which a point of the cluster stands out of that ground (``support_floor``)
            self.envelopes[key] = (support, None if support is None else support_floor(support.height(pts)))
        return self.envelopes[key][0]

    def upper(self, cluster: int, pts: np.ndarray, index: np.ndarray) -> np.ndarray:
        """Mask (K,) of the cluster's points ``index`` in its upper part: above half its top over the ground
        (``envelope``) when there is one, else above ``floor`` along gravity."""
        upper = pts[index] @ self.up >= self.floor(cluster, pts)
        support = self.envelope(cluster, pts)
        if support is None:
            return upper
        return upper_part(upper, support.height(pts[index]) >= self.envelopes[int(cluster)][1])

    def floor(self, cluster: int, pts: np.ndarray) -> float:
        """The height along ``up`` above which a point of the cluster is in its upper part (``upper_floor``)."""
        got = self.floors.get(int(cluster))
        if got is None:
            got = self.floors[int(cluster)] = upper_floor(pts, self.up)
        return got

    def seatable(self, cluster: int, pts: np.ndarray, rank):
        """The seatable candidates of a cluster (``rank(pts, up, support)``, the support its ``envelope``), computed
        once."""
        got = self.seatables.get(int(cluster))
        if got is None:
            got = self.seatables[int(cluster)] = rank(pts, self.up, self.envelope(cluster, pts))
        return got

    def _background(self, members: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """Mask (N,) of the cloud's points that make up the cluster's background."""
        xyz = self.xyz
        keep = self.finite.copy()
        keep[members] = False
        if self.single_view:
            if self._range is None:
                self._range = np.where(self.finite, np.linalg.norm(np.where(self.finite[:, None], xyz, 0.0), axis=1),
                                       0.0)
            r = self._range
            rm = r[members]
            if np.all(rm > 0):
                u = pts / rm[:, None]
                c = u.mean(axis=0)
                c /= np.linalg.norm(c)
                spread = float(np.arccos(np.clip((u @ c).min(), -1.0, 1.0)))
                # A footprint point lies within ``reach`` of the cluster; its see-through cone
                # (``surface._seen_past``) has a half-angle of at most min(60 deg, 4 reach / range).
                r_min = max(float(rm.min()) - self.reach, 1e-9)
                half = spread + min(np.pi / 3, 4.0 * self.reach / r_min) + 1e-6
                if half < np.pi:
                    keep &= (xyz @ c) >= np.cos(half) * r
        else:
            lo, hi = pts.min(axis=0) - 2 * self.reach, pts.max(axis=0) + 2 * self.reach
            keep &= np.all((xyz >= lo) & (xyz <= hi), axis=1)
        return keep


def cluster_relief(points: np.ndarray) -> float:
    """How far a cluster stands out of a plane (m): the 2.5-97.5 % spread of its points' signed distances
    from their least-squares plane (0 for fewer than 4 points).

    A rock is a body: its visible surface bends through several centimetres
    whatever its pose (measured at close range, 24 simulated views per
    sensor: 6.8-34 cm on every cluster holding rock; the held-out views,
    judged only: 5.0-25 cm). A patch of soil or the soil's noise taken for
    rock (stereo's layered stripes) spreads 0.6-3.8 cm about its plane (the
    held-out views: 0.6-3.1 cm). Fooled by a rock seen on one flat face only
    (a slab's top, a pavement), which looks like a patch, and by a soil
    mound or a tilted clod-strewn patch over 4 cm; the planner only orders
    by it, it drops nothing.
    """
    p = np.asarray(points, dtype=np.float64)
    if len(p) < 4:
        return 0.0
    n, c = fit_plane_lsq(p)
    lo, hi = np.percentile((p - c) @ n, [2.5, 97.5])
    return float(hi - lo)


def _merge(first: SamplingPlan, second: SamplingPlan, note: str) -> SamplingPlan:
    """A later search stage's answer when it is better (reachable, or a surface where there was none), else the
    earlier one; the candidates of both stay in the report, in order."""
    tried = first.candidates_tried + second.candidates_tried
    if second.status == "ok" or (first.status == "no_surface" and second.status == "unreachable"):
        return replace(second, message=second.message + note, candidates_tried=tried)
    return replace(first, candidates_tried=tried)


def _ik_detail(result) -> str:
    return (f"best attempt {result.position_error * 1000:.1f} mm / {np.degrees(result.rotation_error):.2f} deg "
            f"from the pose after {result.restarts + 1} attempts")


def _transform(T, name: str) -> np.ndarray:
    try:
        return check_transform(T, name)
    except ValueError as exc:
        raise InputError(str(exc)) from None
