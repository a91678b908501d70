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
demonstrations of a phase some candidate of the robot achieves count as "should stay inactive" cases: an arm's
candidates against a drone's monitoring are no test of where its threshold should be.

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
from iail_models.imitation.instructions import equivalent_instruction
from iail_models.imitation.thresholds import ALIGNED_ON_PAIRS, INSTRUCTION_ALIGNED, Thresholds, best_split

DECISION_CANDIDATES = 256  # K per start state; the max over K grows slowly with K (the team protocol may use more)
DECISION_STATES = 40  # held-out start states per robot


@dataclass(frozen=True)
class DecisionCases:
    """One robot's calibration decisions: for each (start state, demonstration), the chosen candidate's V_aligned,
    whether it achieves what imitation accepts of the demonstration, and whether the demonstration's phase is one
    the robot's candidates achieve at all."""

    robot: str
    chosen_aligned: np.ndarray  # (states, demonstrations) V_aligned of the candidate association would choose
    correct: np.ndarray  # (states, demonstrations) bool
    relevant: np.ndarray  # (demonstrations,) bool

    def threshold(self) -> float | None:
        """The balanced-accuracy cut between right and wrong chosen candidates; None without both kinds."""
        right = self.chosen_aligned[self.correct]
        wrong = self.chosen_aligned[~self.correct & self.relevant[None, :]]
        if right.size == 0 or wrong.size == 0:
            return None
        return best_split(right, wrong)


@dataclass(frozen=True)
class ExecutedCandidates:
    """K generated candidates at held-out start states and what each achieved when executed: they depend on the
    generator and the world only, so two intention spaces (the ablation's) are calibrated on the same draws."""

    robot: str
    states: np.ndarray  # (n, S) the start states, in dataset units
    actions: np.ndarray  # (n, K, H, A)
    achieved: list[list[tuple | None]]  # (n, K) acceptance key of what each candidate achieved, None for no task


def execute_candidates(
    generator,
    heldout: Path | str | Trajectories,
    world: World,
    candidates: int = DECISION_CANDIDATES,
    states: int = DECISION_STATES,
    seed: int = 0,
) -> ExecutedCandidates:
    """Draw `candidates` at up to `states` held-out start states of `heldout`'s robot (a dataset folder, or its
    trajectories already read) and execute them all."""
    traj = heldout if isinstance(heldout, Trajectories) else load_trajectories(heldout)
    idx = np.arange(len(traj))
    if len(idx) > states:
        idx = np.sort(np.random.default_rng(seed).choice(idx, states, replace=False))
    actions = np.asarray(generator.sample(traj.states[idx], candidates, seed=seed), dtype=np.float32)  # (n, K, H, A)
    executor = WorldExecutor(world, traj.robot)
    achieved: list[list[tuple | None]] = []
    for row, i in enumerate(idx):
        start = executor.start_state(traj.metadata[int(i)], traj.states[int(i)])
        outcomes = world.execute_batch(traj.robot, start, actions[row].astype(float)).intents
        achieved.append([acceptance_key(o) if o.is_task else None for o in outcomes])
    return ExecutedCandidates(traj.robot, traj.states[idx], actions, achieved)


def decision_cases(
    bundle, executed: ExecutedCandidates, demonstrations: Sequence[EmbeddedSet], valid_threshold: float
) -> DecisionCases:
    """Score the executed candidates against every demonstration (held-out experts embedded with their own robots'
    encoders) and take the one association would choose for each."""
    robot, actions, achieved = executed.robot, executed.actions, executed.achieved
    demos = torch.cat([d.embeddings for d in demonstrations]).float()  # (M, D)
    keys = [k for d in demonstrations for k in d.keys]
    n, k = actions.shape[:2]
    with torch.no_grad():
        s = torch.as_tensor(executed.states)
        emb = bundle.encode_motion(robot, s.repeat_interleave(k, 0), torch.as_tensor(actions).flatten(0, 1))
        emb = emb.float().reshape(n, k, -1)
        valid = -torch.exp(emb @ bundle.unknown_encoding().float())  # (n, K)
        aligned = torch.exp(torch.einsum("nkd,md->nmk", emb, demos))  # (n, M, K)
        # Eq. 10 among the candidates passing epsilon_valid: the one association would choose if it passed aligned
        total = torch.where((valid > valid_threshold)[:, None, :], aligned + valid[:, None, :], -torch.inf)
        chosen = total.argmax(dim=2)  # (n, M)
        chosen_aligned = torch.gather(aligned, 2, chosen[..., None])[..., 0].numpy()
    chosen_np = chosen.numpy()
    correct = np.array([[achieved[r][chosen_np[r, m]] == keys[m] for m in range(len(keys))] for r in range(n)])
    none_valid = ~(valid > valid_threshold).any(dim=1).numpy()
    correct[none_valid] = False  # no candidate passes epsilon_valid: association stays inactive whatever the cut
    phases = {key[0] for row in achieved for key in row if key is not None}
    relevant = np.array([key is not None and key[0] in phases for key in keys])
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


def embed_instructions(bundle, expert: Sequence[Path | str | Trajectories]) -> EmbeddedSet:
    """The equivalent instruction of every intent the held-out experts show, once per distinct text, embedded with
    the annotation encoder and keyed like the demonstrations they stand for."""
    labels = LabelGenerator(load_vocabulary(), variants=0)
    texts: dict[str, tuple] = {}
    for root in expert:
        traj = root if isinstance(root, Trajectories) else load_trajectories(root)
        for meta in traj.metadata:
            intent = Intent.from_dict(meta[INTENT_METADATA_KEY])
            if intent.is_task:
                texts.setdefault(equivalent_instruction(labels, intent), acceptance_key(intent))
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
