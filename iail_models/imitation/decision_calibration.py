"""Aligned thresholds calibrated on the decision itself: the best of K generated candidates, executed in a world.

Pair calibration (`calibration.py`) sets each robot's epsilon_aligned between the cosines of same-intent and
different-intent pairs of expert trajectories. Association does not compare one pair: it takes the best of K
candidates (Eqs. 9-10), and the best of K wrong candidates is far more aligned than a typical wrong pair. In the
team world's Fig. 3D situation with no item of the demonstrated class, the best wrong-class pick of Single-Arm,
Pepper and Diablo passed their pair-calibrated thresholds, so the team never stayed inactive.

Here each robot's threshold is chosen on decisions: at held-out start states its generator draws K candidates, each
is executed in the simulated world (what it achieves is known), and every held-out expert trajectory of every robot is
demonstrated. The candidate association would choose (the highest V among those passing epsilon_valid) either
achieves what imitation accepts of the demonstration (acting is right) or not (staying inactive is better); the
threshold is the cut of the chosen candidate's V_aligned with the best balanced accuracy between the two. Only
demonstrations of a phase among the robot's own held-out tasks count as "should stay inactive" cases: an arm's
candidates against a drone's monitoring are no test of where its threshold should be.

Only the candidates some query would choose are executed, so a large K costs sampling and encoding, not simulation.
The best of K wrong candidates grows with K, so K may be the K imitation draws in use; on the large quickstart's
models, calibrating at the team protocol's 4,096 instead of 256 moved the cuts little (Pepper's 1.68 -> 1.63 on seed
0) and team task success not at all, so the quickstart calibrates at DECISION_CANDIDATES.

Text instructions get their own cut the same way (`calibrate_instructions_on_decisions`): the demonstrations are
replaced by the equivalent instruction of every intent the held-out experts show ("pick up a cup": what imitation
accepts of it, `iail_models.imitation.instructions`), embedded with the annotation encoder.

It needs an executor, so it is for simulated worlds; real data keeps the pair calibration.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from iail_data.annotation.labels import LabelGenerator
from iail_data.annotation.sim_executor import WorldExecutor
from iail_data.annotation.vocabulary import load_vocabulary
from iail_data.intent import INTENT_METADATA_KEY, Intent
from iail_data.sim.world import World
from iail_data.trajectory import Trajectories, load_trajectories
from iail_models.imitation.calibration import EmbeddedSet, acceptance_key
from iail_models.imitation.imitator import ImitationError
from iail_models.imitation.thresholds import ALIGNED_ON_PAIRS, INSTRUCTION_ALIGNED, Thresholds, best_split

DECISION_CANDIDATES = 256  # K per start state when none is given (see the module's note on K)
DECISION_STATES = 40  # held-out start states per robot


@dataclass(frozen=True)
class DecisionCases:
    """One robot's calibration decisions: for each (start state, demonstration), the chosen candidate's V_aligned,
    whether it achieves what imitation accepts of the demonstration, and whether the demonstration's phase is one
    the robot's candidates achieve at all."""

    robot: str
    chosen_aligned: np.ndarray  # (states, demonstrations) V_aligned of the candidate association would choose; NaN
    # where none passes epsilon_valid (inactive whatever the cut: no test of it)
    correct: np.ndarray  # (states, demonstrations) bool
    relevant: np.ndarray  # (demonstrations,) bool

    def threshold(self) -> float | None:
        """The balanced-accuracy cut between right and wrong chosen candidates; None without both kinds."""
        decided = np.isfinite(self.chosen_aligned)
        right = self.chosen_aligned[self.correct & decided]
        wrong = self.chosen_aligned[~self.correct & self.relevant[None, :] & decided]
        if right.size == 0 or wrong.size == 0:
            return None
        return best_split(right, wrong)


class ExecutedCandidates:
    """K generated candidates at held-out start states, executed on demand: only a candidate association would
    choose for some query is ever executed (a few per start state, whatever K), and each at most once, so K can be
    the thousands the team protocol imitates with. The draws depend on the generator and the world only, so two
    intention spaces (the ablation's) are calibrated on the same draws and outcomes."""

    def __init__(self, robot: str, states: np.ndarray, actions: np.ndarray, starts: list, world: World, phases):
        self.robot = robot
        self.states = states  # (n, S) the start states, in dataset units
        self.actions = actions  # (n, K, H, A)
        self.phases = frozenset(phases)  # the phases of the robot's held-out tasks: what it is there to do
        self._starts = starts  # (n,) the WorldState each row's candidates start from
        self._world = world
        self._achieved: list[dict[int, tuple | None]] = [{} for _ in range(len(starts))]

    def achieved(self, row: int, indices: Sequence[int]) -> list[tuple | None]:
        """The acceptance key of what each of row `row`'s candidates `indices` achieves (None: no task); the ones
        not yet executed are executed now, together."""
        done = self._achieved[row]
        todo = sorted({int(i) for i in indices} - done.keys())
        if todo:
            outcomes = self._world.execute_batch(self.robot, self._starts[row], self.actions[row, todo].astype(float))
            done.update(
                (i, acceptance_key(o) if o.is_task else None) for i, o in zip(todo, outcomes.intents, strict=True)
            )
        return [done[int(i)] for i in indices]

    @property
    def executed_count(self) -> int:
        """How many candidates have been executed so far, over every start state."""
        return sum(len(d) for d in self._achieved)


def execute_candidates(
    generator,
    heldout: Path | str | Trajectories,
    world: World,
    candidates: int = DECISION_CANDIDATES,
    states: int = DECISION_STATES,
    seed: int = 0,
) -> ExecutedCandidates:
    """Draw `candidates` at up to `states` held-out start states of `heldout`'s robot (a dataset folder, or its
    trajectories already read), to be executed as decisions need them."""
    traj = heldout if isinstance(heldout, Trajectories) else load_trajectories(heldout)
    idx = np.arange(len(traj))
    if len(idx) > states:
        idx = np.sort(np.random.default_rng(seed).choice(idx, states, replace=False))
    actions = np.asarray(generator.sample(traj.states[idx], candidates, seed=seed), dtype=np.float32)  # (n, K, H, A)
    executor = WorldExecutor(world, traj.robot)
    starts = [executor.start_state(traj.metadata[int(i)], traj.states[int(i)]) for i in idx]
    intents = (Intent.from_dict(m[INTENT_METADATA_KEY]) for m in traj.metadata if INTENT_METADATA_KEY in m)
    phases = {intent.phase for intent in intents if intent.is_task}
    return ExecutedCandidates(traj.robot, traj.states[idx], actions, starts, world, phases)


def decision_cases(
    bundle, executed: ExecutedCandidates, demonstrations: Sequence[EmbeddedSet], valid_threshold: float
) -> DecisionCases:
    """Score the executed candidates against every demonstration (held-out experts embedded with their own robots'
    encoders) and take the one association would choose for each."""
    robot, actions = executed.robot, executed.actions
    demos = torch.cat([d.embeddings for d in demonstrations]).float()  # (M, D)
    keys = [k for d in demonstrations for k in d.keys]
    n, k = actions.shape[:2]
    # NaN: no candidate passes epsilon_valid at that start state, so association stays inactive whatever the cut
    chosen_aligned = np.full((n, len(keys)), np.nan, dtype=np.float32)
    correct = np.zeros((n, len(keys)), dtype=bool)
    unknown = bundle.unknown_encoding().float()
    with torch.no_grad():
        for r in range(n):  # one start state at a time: (M, K) scores, whatever K
            s = torch.as_tensor(executed.states[r : r + 1]).expand(k, -1)
            emb = bundle.encode_motion(robot, s, torch.as_tensor(actions[r])).float()  # (K, D)
            valid = -torch.exp(emb @ unknown)  # (K,)
            passes_valid = valid > valid_threshold
            if not passes_valid.any():
                continue
            aligned = torch.exp(demos @ emb.T)  # (M, K)
            # Eq. 10 among the candidates passing epsilon_valid: the one association would choose if it passed aligned
            chosen = torch.where(passes_valid[None, :], aligned + valid[None, :], -torch.inf).argmax(dim=1)  # (M,)
            chosen_aligned[r] = torch.gather(aligned, 1, chosen[:, None])[:, 0].numpy()
            achieved = executed.achieved(r, chosen.tolist())
            correct[r] = [a == key for a, key in zip(achieved, keys, strict=True)]
    relevant = np.array([key is not None and key[0] in executed.phases for key in keys])
    return DecisionCases(robot, chosen_aligned, correct, relevant)


def calibrate_on_decisions(
    bundle,
    thresholds: Thresholds,
    executed: Sequence[ExecutedCandidates],
    demonstrations: Sequence[EmbeddedSet],
) -> Thresholds:
    """`thresholds` with each executed robot's epsilon_aligned replaced by its decision-calibrated one (the others,
    and a robot without both right and wrong decisions, keep theirs). The replaced value stays under
    `aligned_pairs`, for `Thresholds.on_pairs` (the ablation)."""
    per_robot = {r: dict(v) for r, v in thresholds.per_robot.items()}
    for robot, cut in _decision_cuts(bundle, thresholds, executed, demonstrations).items():
        entry = per_robot.setdefault(robot, {})
        entry[ALIGNED_ON_PAIRS] = thresholds.aligned_for(robot)
        entry["aligned"] = cut
    return Thresholds(thresholds.valid, thresholds.aligned, per_robot, "calibrated on decisions")


def _decision_cuts(
    bundle, thresholds: Thresholds, executed: Sequence[ExecutedCandidates], queries: Sequence[EmbeddedSet]
) -> dict[str, float]:
    """Each executed robot's cut on its decisions against `queries`; a robot without both right and wrong
    decisions is left out."""
    cuts = {}
    for candidates in executed:
        cut = decision_cases(bundle, candidates, queries, thresholds.valid_for(candidates.robot)).threshold()
        if cut is not None:
            cuts[candidates.robot] = cut
    return cuts


# Said by a calibration record whose instruction cuts were fitted on every label level (`embed_instructions`, stop
# 50): a pipeline calibrates a bundle again when its record does not say so.
INSTRUCTION_LEVELS = "instruction_levels"


def embed_instructions(bundle, expert: Sequence[Path | str | Trajectories]) -> EmbeddedSet:
    """Every label level of every intent the held-out experts show, once per distinct text, embedded with the
    annotation encoder and keyed like the demonstrations they stand for.

    Every level, not only the equivalent instruction ("pick up a cup"): a user may write anything from "pick up the
    white paper cup from the main table" to "pick up a cup", and a cut fitted on the concise texts alone turned the
    detailed ones away. The large quickstart's seed 0, its arms' cuts fitted on the class's names at 1.88 and 1.97:
    asked to "pick up a white paper cup" (`--exact-first`'s instruction), Single-Arm passed too few candidates and
    Pepper picked another item, so the instruction imitated 55% of the picks; with the cut fitted on every level (1.45
    and 1.52) 82%, and the class's names did as before (docs/lab-notebook.md, "Stop 50"). A text that is a level of
    intents imitation tells apart says none of them, and is left out (none is in the team world's held-out sets)."""
    labels = LabelGenerator(load_vocabulary(), variants=0)
    keys_of: dict[str, set[tuple]] = {}
    for root in expert:
        traj = root if isinstance(root, Trajectories) else load_trajectories(root)
        for meta in traj.metadata:
            intent = Intent.from_dict(meta[INTENT_METADATA_KEY])
            if intent.is_task:
                for text in labels.levels(intent):  # the equivalent instruction is one of them
                    keys_of.setdefault(text, set()).add(acceptance_key(intent))
    texts = {text: next(iter(keys)) for text, keys in keys_of.items() if len(keys) == 1}
    if not texts:
        raise ImitationError("no held-out expert trajectory has a task to phrase as an instruction")
    with torch.no_grad():
        embeddings = bundle.encode_text(list(texts)).float()
    return EmbeddedSet("instruction", embeddings, list(texts.values()))


def calibrate_instructions_on_decisions(
    bundle, thresholds: Thresholds, executed: Sequence[ExecutedCandidates], instructions: EmbeddedSet
) -> Thresholds:
    """`thresholds` with each executed robot's instruction cut (`INSTRUCTION_ALIGNED`) calibrated on decisions with
    `instructions` as the queries; a robot without both right and wrong decisions keeps its demonstration cut."""
    per_robot = {r: dict(v) for r, v in thresholds.per_robot.items()}
    for robot, cut in _decision_cuts(bundle, thresholds, executed, [instructions]).items():
        per_robot.setdefault(robot, {})[INSTRUCTION_ALIGNED] = cut
    return Thresholds(thresholds.valid, thresholds.aligned, per_robot, thresholds.source)
