"""Segmentation and pose metrics (paper §3, DESIGN §7)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from rocksight.errors import InputError


@dataclass(frozen=True)
class SegmentationScores:
    """Binary rock / non-rock scores. ``accuracy`` is the paper's A (3.1)."""

    points: int
    correct: int
    accuracy: float
    rock_iou: float
    precision: float
    recall: float
    f1: float
    true_rock: int
    predicted_rock: int

    def as_dict(self) -> dict:
        return asdict(self)


def _ratio(a: float, b: float) -> float:
    # An empty denominator means there was nothing to get wrong.
    return float(a / b) if b else 1.0


def segmentation_scores(predicted: np.ndarray, truth: np.ndarray) -> SegmentationScores:
    """Scores of per-point rock labels against the truth.

    Parameters
    ----------
    predicted, truth : (N,) array, nonzero = rock
    """
    predicted = np.asarray(predicted).ravel() != 0
    truth = np.asarray(truth).ravel() != 0
    if predicted.shape != truth.shape:
        raise InputError(f"prediction has {predicted.size} points, truth has {truth.size}")
    tp = int(np.count_nonzero(predicted & truth))
    fp = int(np.count_nonzero(predicted & ~truth))
    fn = int(np.count_nonzero(~predicted & truth))
    tn = int(predicted.size - tp - fp - fn)
    precision = _ratio(tp, tp + fp)
    recall = _ratio(tp, tp + fn)
    return SegmentationScores(
        points=int(predicted.size),
        correct=tp + tn,
        # (3.1): sum over both classes of TP_i over sum of (TP_i + FN_i) = overall accuracy.
        accuracy=_ratio(tp + tn, predicted.size),
        rock_iou=_ratio(tp, tp + fp + fn),
        precision=precision,
        recall=recall,
        f1=_ratio(2 * precision * recall, precision + recall) if (precision + recall) else 0.0,
        true_rock=int(np.count_nonzero(truth)),
        predicted_rock=int(np.count_nonzero(predicted)),
    )


def position_error(predicted: np.ndarray, truth: np.ndarray) -> float:
    """(3.2): Euclidean distance, metres."""
    return float(np.linalg.norm(np.asarray(predicted, float) - np.asarray(truth, float)))


def normal_error_deg(predicted: np.ndarray, truth: np.ndarray) -> float:
    """(3.3): angle between unit normals, degrees."""
    a = np.asarray(predicted, float)
    b = np.asarray(truth, float)
    c = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
