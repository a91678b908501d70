"""Where an agent-to-agent protocol's score is lost: every candidate of a learner executed, and how the association
ranked them.

A protocol run shows one outcome per method: the chosen candidate's. When IAIL stays inactive or acts wrongly, that
alone cannot say whether the learner's generator offered no candidate that does the demonstrated task, or whether
it offered some and the motion encoder did not rank them above the rest, or whether the thresholds turned them away.
Here, on a smaller set of the protocol's own runs (the same demonstrations, start states and candidates), every one of
the learner's K candidates is executed and scored as the protocol scores its chosen one, beside what Eqs. 8-10 make
of it:

- offered: the share of runs where at least one candidate scores above 0 (what a perfect ranking could do);
- right: the share of all candidates scoring above 0;
- passing right / wrong: candidates per run that pass both thresholds (and the imitator's checks) and score above 0
  / -1;
- chosen: the mean score of the candidate Eq. 10 chooses (0 where none passes), under this audit's execution noise;
- AUC of V_aligned: within each run, how often a candidate scoring above 0 has a higher V_aligned than one that does
  not (0.5: the encoder cannot tell them apart), averaged over the runs that have both;
- AUC of V_valid: the same for candidates that achieve some task against those that achieve none (misses, drops),
  which is what the "unknown" samples teach.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
from scipy.stats import mannwhitneyu

from iail_data.sim.world import World
from iail_models.evaluation.paper_numbers import Pair
from iail_models.evaluation.protocols import (
    Candidates,
    DemoSet,
    demo_embeddings,
    demonstrations,
    iail_candidates,
    learner_observations,
    same_starts,
    stable_seed,
)
from iail_models.evaluation.scores import score_outcome
from iail_models.imitation.imitator import Imitator

AUDIT_RUNS = 40  # runs per pair: every candidate of each is executed, so fewer than the protocol's 500


@dataclass(frozen=True)
class CandidateAudit:
    """One demonstrator -> learner pair's candidates, all executed (see the module's note for each figure)."""

    demonstrator: str
    learner: str
    runs: int
    candidates: int
    offered: float
    right: float
    passing_right: float
    passing_wrong: float
    chosen: float
    auc_aligned: float | None  # None: no run had candidates on both sides
    auc_valid: float | None

    def to_dict(self) -> dict:
        return asdict(self)


def within_run_auc(values: np.ndarray, positive: np.ndarray) -> float | None:
    """Mean over runs (rows) of the AUC of `values` for the `positive` candidates against the rest, from the
    Mann-Whitney U statistic (ties count one half); runs without both kinds are left out, None if all are."""
    aucs = []
    for v, pos in zip(values, positive, strict=True):
        if pos.any() and (~pos).any():
            u = mannwhitneyu(v[pos], v[~pos]).statistic
            aucs.append(u / (pos.sum() * (~pos).sum()))
    return float(np.mean(aucs)) if aucs else None


def _executed(world: World, learner: str, demos: DemoSet, cands: Candidates, world_seed: int) -> list[list]:
    """What each of every run's K candidates achieves, executed from that run's start (one batch per run)."""
    out = []
    for r, ws in enumerate(demos.world_states):
        rng = np.random.default_rng(stable_seed("audit", world.name, learner, world_seed, r))
        out.append(world.execute_batch(learner, ws, cands.actions[r], rng).intents)
    return out


def audit_candidates(
    world: World,
    pairs: Sequence[Pair],
    imitator: Imitator,
    candidates: int,
    world_seed: int = 0,
    runs: int = AUDIT_RUNS,
    training_seed: int = 0,
) -> list[CandidateAudit]:
    """Every pair's audit on the protocol's first `runs` runs, with the candidates the protocol draws for
    `training_seed` (`iail_candidates`' seed); a learner's candidates are executed once for all its demonstrators
    when their runs start alike, as the protocol shares them."""
    demo_sets: dict[str, DemoSet] = {}
    drawn: dict[str, tuple[DemoSet, Candidates, list[list]]] = {}
    out = []
    for pair in pairs:
        if pair.demonstrator not in demo_sets:
            demo_sets[pair.demonstrator] = demonstrations(world, pair.demonstrator, runs, world_seed)
        demos = demo_sets[pair.demonstrator]
        if pair.learner not in drawn or not same_starts(drawn[pair.learner][0], demos):
            states = learner_observations(world, pair.learner, demos, world_seed)
            seed = stable_seed("iail", pair.learner, training_seed, world_seed)
            cands = iail_candidates(imitator, pair.learner, states, candidates, seed)
            drawn[pair.learner] = (demos, cands, _executed(world, pair.learner, demos, cands, world_seed))
        _, cands, achieved = drawn[pair.learner]
        decisions = imitator.associate_many(pair.learner, cands.embeddings, demo_embeddings(imitator, demos))
        scores = np.array([[score_outcome(demos.intents[r], a) for a in row] for r, row in enumerate(achieved)])
        does_a_task = np.array([[a.is_task for a in row] for row in achieved])
        right, passing = scores > 0, decisions.passing
        rows = np.arange(runs)
        chosen = np.where(decisions.chosen >= 0, scores[rows, np.maximum(decisions.chosen, 0)], 0.0)
        out.append(
            CandidateAudit(
                demonstrator=pair.demonstrator,
                learner=pair.learner,
                runs=runs,
                candidates=candidates,
                offered=float(right.any(axis=1).mean()),
                right=float(right.mean()),
                passing_right=float((passing & right).sum(axis=1).mean()),
                passing_wrong=float((passing & (scores < 0)).sum(axis=1).mean()),
                chosen=float(chosen.mean()),
                auc_aligned=within_run_auc(decisions.v_aligned, right),
                auc_valid=within_run_auc(decisions.v_valid, does_a_task),
            )
        )
    return out
