"""The two decision thresholds of Eq. 8: the paper's one fixed pair for all robots, or per-robot pairs calibrated on
held-out labelled data (the limitation the paper's Discussion names, fixed here)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

# The paper gives no values. A candidate must be closer to the demonstration than cos 0.5 and no closer to "unknown"
# than cos 0.5: the midpoint of the cosine range on both scores, expressed in the paper's exp(cos) units.
DEFAULT_ALIGNED = math.exp(0.5)
DEFAULT_VALID = -math.exp(0.5)
# Where a robot's pair-calibrated aligned threshold stays when calibration on decisions replaced it (for the ablation).
ALIGNED_ON_PAIRS = "aligned_pairs"
# A robot's aligned threshold for text instructions, calibrated on decisions with instructions as the queries. A text's
# embedding lies farther from every motion than a demonstration of the same intent does (in the team world the best
# candidate's V_aligned is about 1.95 for an instruction where it is 2.65 for a demonstration), so one cut for both
# turns away the instructions of a robot whose demonstration cut is high.
INSTRUCTION_ALIGNED = "instruction_aligned"


@dataclass
class Thresholds:
    """epsilon_valid and epsilon_aligned, in the units of V_valid (-exp cos) and V_aligned (exp cos)."""

    valid: float = DEFAULT_VALID
    aligned: float = DEFAULT_ALIGNED
    per_robot: dict[str, dict[str, float]] = field(default_factory=dict)
    source: str = "fixed"

    def valid_for(self, robot: str) -> float:
        return self.per_robot.get(robot, {}).get("valid", self.valid)

    def aligned_for(self, robot: str) -> float:
        return self.per_robot.get(robot, {}).get("aligned", self.aligned)

    def for_instructions(self) -> Thresholds:
        """The thresholds a text instruction is imitated with: each robot's instruction cut where it has one."""
        per_robot = {
            r: {**t, "aligned": t[INSTRUCTION_ALIGNED]} if INSTRUCTION_ALIGNED in t else dict(t)
            for r, t in self.per_robot.items()
        }
        return Thresholds(self.valid, self.aligned, per_robot, self.source)

    def fixed(self) -> Thresholds:
        """The same default pair with every per-robot value dropped (the paper's setting)."""
        return Thresholds(self.valid, self.aligned, {}, "fixed")

    def on_pairs(self) -> Thresholds:
        """The pair-calibrated aligned thresholds where calibration on decisions replaced them; else unchanged. The
        instruction cuts, calibrated on decisions too, are dropped: instructions then use the same cut."""
        per_robot = {
            r: {
                **{k: v for k, v in t.items() if k not in (ALIGNED_ON_PAIRS, INSTRUCTION_ALIGNED)},
                "aligned": t.get(ALIGNED_ON_PAIRS, t.get("aligned", self.aligned)),
            }
            for r, t in self.per_robot.items()
        }
        return Thresholds(self.valid, self.aligned, per_robot, "calibrated on pairs")

    def to_dict(self) -> dict[str, Any]:
        return {"valid": self.valid, "aligned": self.aligned, "per_robot": self.per_robot, "source": self.source}

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> Thresholds:
        """Also reads bundles written before the two threshold classes were one (keys `epsilon_valid`/`_aligned`)."""
        if not data:
            return cls()

        def key(k: str) -> str:
            return k.removeprefix("epsilon_")

        per_robot = {r: {key(k): float(v) for k, v in t.items()} for r, t in data.get("per_robot", {}).items()}
        source = str(data.get("source", "fixed"))
        return cls(
            valid=float(data.get("valid", data.get("epsilon_valid", DEFAULT_VALID))),
            aligned=float(data.get("aligned", data.get("epsilon_aligned", DEFAULT_ALIGNED))),
            per_robot=per_robot,
            source="fixed" if source == "default" else source,
        )


def best_split(positive: np.ndarray, negative: np.ndarray) -> float:
    """The threshold t maximising balanced accuracy of `score > t` (positives above, negatives at or below).

    Ties between equally good cuts are broken towards the middle of the widest gap, so that a threshold calibrated on
    separable data sits between the classes rather than on the edge of one.
    """
    positive, negative = np.asarray(positive, np.float64), np.asarray(negative, np.float64)
    if positive.size == 0 or negative.size == 0:
        raise ValueError("calibration needs both positive and negative examples")
    values = np.unique(np.concatenate([positive, negative]))
    # Candidate cuts: between consecutive distinct values, plus below the smallest.
    cuts = np.concatenate([[values[0] - 1e-6], (values[:-1] + values[1:]) / 2])
    pos_sorted, neg_sorted = np.sort(positive), np.sort(negative)
    tpr = 1.0 - np.searchsorted(pos_sorted, cuts, side="right") / positive.size
    tnr = np.searchsorted(neg_sorted, cuts, side="right") / negative.size
    balanced = (tpr + tnr) / 2
    best = balanced.max()
    good = np.flatnonzero(np.isclose(balanced, best))
    # Among equally good cuts, take the middle one of the run of best cuts.
    return float(cuts[good[len(good) // 2]])


@dataclass(frozen=True)
class RobotCalibrationData:
    """What calibration needs for one learner, all as cosines of unit embeddings.

    `valid_cos`: cos(candidate, "unknown") for trajectories that are valid (held-out expert data) and `invalid_cos` for
    ones that are not (its "unknown" samples). `aligned_cos`: cos(trajectory of this robot, demonstration) for pairs
    that share an intent (at the level imitation should accept: the same class of item), `misaligned_cos` for pairs
    that do not.
    """

    valid_cos: np.ndarray
    invalid_cos: np.ndarray
    aligned_cos: np.ndarray
    misaligned_cos: np.ndarray


def calibrate(data: dict[str, RobotCalibrationData], base: Thresholds | None = None) -> Thresholds:
    """Per-robot thresholds by balanced accuracy on each robot's own held-out data."""
    base = base or Thresholds()
    per_robot: dict[str, dict[str, float]] = {}
    for robot, d in data.items():
        entry: dict[str, float] = {}
        if d.valid_cos.size and d.invalid_cos.size:
            # V_valid = -exp(cos to unknown): valid trajectories have the higher V_valid.
            entry["valid"] = best_split(-np.exp(d.valid_cos), -np.exp(d.invalid_cos))
        if d.aligned_cos.size and d.misaligned_cos.size:
            entry["aligned"] = best_split(np.exp(d.aligned_cos), np.exp(d.misaligned_cos))
        if entry:
            per_robot[robot] = entry
    return Thresholds(base.valid, base.aligned, per_robot, "calibrated")
