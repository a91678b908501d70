"""The paper's per-run score (1 / 0.5 / 0 / -1), the best achievable score, and per-pair summaries of many runs.

A run: a demonstrator shows an intent, the method makes the learner act (or stay inactive), the world's oracle says
what the executed actions achieved. Scores (Results, "Performance comparison"): 1 for the demonstrated task (same
monitored target, same item instance), 0.5 for an item of the same class, 0 for staying inactive, -1 for anything
else (an irrelevant task, no outcome, or an invalid execution). The best achievable score of a run is the highest
score among the outcomes the learner could have achieved there, 0 when it can achieve none of them; a run is "best
adapted" when its score equals it (Figs. 4D, 5D; Table 1's best adaptation).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from iail_data.errors import IailError
from iail_data.intent import Intent
from iail_models.evaluation.latent_metrics import task_key
from iail_models.evaluation.paper_numbers import Pair

METHODS = ("iail", "density", "description")
BASELINES = ("density", "description")
# A run's best achievable score names its situation (Fig. 5D's groups).
SITUATIONS = {1.0: "same available", 0.5: "same class only", 0.0: "infeasible"}


def score_outcome(demonstrated: Intent, achieved: Intent | None) -> float:
    """1 same task, 0.5 same item class (picking), 0 inactive (None), -1 anything else."""
    if achieved is None:
        return 0.0
    if not achieved.is_task or achieved.phase != demonstrated.phase:
        return -1.0
    if task_key(achieved, "item") == task_key(demonstrated, "item"):
        return 1.0
    if demonstrated.item is not None and task_key(achieved, "class") == task_key(demonstrated, "class"):
        return 0.5
    return -1.0


def best_achievable(demonstrated: Intent, achievable: Iterable[Intent]) -> float:
    """The highest score among the intents the learner could achieve, never below 0 (staying inactive)."""
    return max([0.0] + [score_outcome(demonstrated, a) for a in achievable])


@dataclass
class PairRuns:
    """All runs of one method on one pair: per run its score, best achievable score and training seed."""

    scores: np.ndarray
    best: np.ndarray
    seeds: np.ndarray

    def __post_init__(self) -> None:
        self.scores = np.asarray(self.scores, dtype=np.float64)
        self.best = np.asarray(self.best, dtype=np.float64)
        self.seeds = np.asarray(self.seeds, dtype=np.int64)
        if not (self.scores.shape == self.best.shape == self.seeds.shape) or self.scores.ndim != 1:
            raise IailError(
                f"pair runs: scores {self.scores.shape}, best {self.best.shape} and seeds "
                f"{self.seeds.shape} must be equal-length vectors"
            )

    @property
    def best_adapted(self) -> np.ndarray:
        return np.isclose(self.scores, self.best)

    @staticmethod
    def concat(parts: Sequence[PairRuns]) -> PairRuns:
        return PairRuns(
            np.concatenate([p.scores for p in parts]),
            np.concatenate([p.best for p in parts]),
            np.concatenate([p.seeds for p in parts]),
        )


@dataclass(frozen=True)
class PairSummary:
    """Fig. 4C/5C's bar (mean +- SD over every run) and Fig. 4D/5D's best-adaptation ratio (+- SD over seeds)."""

    n: int
    mean: float
    sd: float
    best_ratio: float
    best_ratio_sd: float
    by_situation: dict[str, float]  # best-adaptation ratio among runs of each situation that occurred


def summarise_runs(runs: PairRuns) -> PairSummary:
    if runs.scores.size == 0:
        raise IailError("pair runs: no runs to summarise")
    adapted = runs.best_adapted
    per_seed = [adapted[runs.seeds == s].mean() for s in np.unique(runs.seeds)]
    situations = {}
    for value, name in SITUATIONS.items():
        mask = np.isclose(runs.best, value)
        if mask.any():
            situations[name] = float(adapted[mask].mean())
    return PairSummary(
        n=int(runs.scores.size),
        mean=float(runs.scores.mean()),
        sd=float(runs.scores.std(ddof=1)) if runs.scores.size > 1 else 0.0,
        best_ratio=float(adapted.mean()),
        best_ratio_sd=float(np.std(per_seed, ddof=1)) if len(per_seed) > 1 else 0.0,
        by_situation=situations,
    )


@dataclass
class WorldScores:
    """Every method's runs on every pair of one simulated world (monitoring or picking), with provenance."""

    world: str
    pairs: list[Pair]
    runs: dict[tuple[str, Pair], PairRuns] = field(default_factory=dict)
    seeds: list[int] = field(default_factory=list)
    runs_per_pair: int = 0
    models: dict[str, str] = field(default_factory=dict)  # what each seed/method used: "seed 0 iail" -> "name@v3"

    @property
    def methods(self) -> list[str]:
        present = {m for m, _ in self.runs}
        return [m for m in METHODS if m in present] + sorted(present - set(METHODS))

    def get(self, method: str, pair: Pair) -> PairRuns:
        try:
            return self.runs[(method, pair)]
        except KeyError:
            raise IailError(f"{self.world} scores: no runs for method {method!r} on {pair.label()}") from None

    def to_dict(self) -> dict:
        return {
            "world": self.world,
            "seeds": self.seeds,
            "runs_per_pair": self.runs_per_pair,
            "models": self.models,
            "pairs": [list(p) for p in self.pairs],
            "runs": [
                {
                    "method": m,
                    "demonstrator": p.demonstrator,
                    "learner": p.learner,
                    "scores": r.scores.tolist(),
                    "best": r.best.tolist(),
                    "seeds": r.seeds.tolist(),
                }
                for (m, p), r in self.runs.items()
            ],
        }

    @classmethod
    def from_dict(cls, data: dict) -> WorldScores:
        runs = {
            (r["method"], Pair(r["demonstrator"], r["learner"])): PairRuns(r["scores"], r["best"], r["seeds"])
            for r in data["runs"]
        }
        return cls(
            world=data["world"],
            pairs=[Pair(*p) for p in data["pairs"]],
            runs=runs,
            seeds=list(data.get("seeds", [])),
            runs_per_pair=int(data.get("runs_per_pair", 0)),
            models=dict(data.get("models", {})),
        )

    def save(self, path: Path) -> None:
        """Atomically write the scores as JSON."""
        path = Path(path)
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(json.dumps(self.to_dict()))
        tmp.replace(path)

    @classmethod
    def load(cls, path: Path) -> WorldScores:
        try:
            return cls.from_dict(json.loads(Path(path).read_text()))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise IailError(f"{path}: not a scores file ({type(exc).__name__}: {exc})") from None
