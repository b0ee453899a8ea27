"""Sampling-pose generation (paper §2.3, DESIGN §6.3): candidates by curvature,
temporal filter, RANSAC plane under the sampler, tool frame and T_target, and
the arm's inverse kinematics."""

from rocksight.sampling.arm import Arm, IKResult, bundled_urdf
from rocksight.sampling.frames import standoff_transform, target_transform, tool_rotation
from rocksight.sampling.planner import REASONS, CandidateReport, SamplingPlan, SamplingPlanner
from rocksight.sampling.temporal import TemporalFilter

__all__ = [
    "Arm", "IKResult", "bundled_urdf", "SamplingPlanner", "SamplingPlan", "CandidateReport", "REASONS",
    "TemporalFilter", "tool_rotation", "target_transform", "standoff_transform",
]
