"""One imitation step end to end: sample every learner's candidates from its generator at its current state (Fig. 6A),
embed them and the demonstration (6B), associate (6C). Model loading stays outside: this takes built models."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn

from iail_data.errors import IailError
from iail_models.imitation.association import (
    BEST_V,
    BatchDecisions,
    Decision,
    associate_rows,
    check_allocation,
    check_min_passing,
    decide,
    decide_exact_first,
    exp_cosines,
)
from iail_models.imitation.batched import BatchedGroup, build_groups, merge_bodies
from iail_models.imitation.consensus import PAPER, POOL_FACTOR, check_consensus, consensus_rows
from iail_models.imitation.thresholds import Thresholds

if TYPE_CHECKING:
    from iail_models.imitation.chain_check import ChainCheck
    from iail_models.imitation.intent_check import IntentCheck


class ImitationError(IailError):
    """A learner or demonstrator the loaded models do not cover."""


@dataclass(frozen=True)
class Demonstration:
    """What the learners imitate: a demonstrator's trajectory (robot, s, a) or a text instruction."""

    robot: str | None = None
    state: np.ndarray | None = None
    actions: np.ndarray | None = None
    instruction: str | None = None

    def __post_init__(self) -> None:
        has_traj = self.robot is not None and self.state is not None and self.actions is not None
        if has_traj == (self.instruction is not None):
            raise ImitationError("a demonstration is either a trajectory (robot, state, actions) or an instruction")

    @property
    def label(self) -> str:
        return f"instruction {self.instruction!r}" if self.instruction is not None else f"demonstration by {self.robot}"


@dataclass
class StepResult:
    decision: Decision
    actions: np.ndarray | None  # the chosen candidate's (H, A) actions, in the learner's units
    candidates: dict[str, np.ndarray] = field(default_factory=dict)  # every learner's (K, H, A) samples
    timings_ms: dict[str, float] = field(default_factory=dict)


@dataclass
class BatchResult:
    """`Imitator.step_many`: one learner, N independent runs (each its own state and demonstration)."""

    decisions: BatchDecisions
    actions: np.ndarray  # (N, H, A): the chosen candidate per run; rows of inactive runs are NaN

    @property
    def inactive(self) -> np.ndarray:
        return self.decisions.inactive


class Imitator:
    """The association machinery for a set of robots: their generators, motion encoders and the text encoder."""

    def __init__(
        self,
        generators: dict[str, nn.Module],
        motion_encoders: dict[str, nn.Module],
        encode_texts: Callable[[Sequence[str]], torch.Tensor],
        unknown_text: str,
        thresholds: Thresholds,
        consensus: int = PAPER,
        min_passing: int = 1,
        allocation: str = BEST_V,
        pick_consensus: int | None = None,
    ):
        check_consensus(consensus, "imitation")
        if pick_consensus is not None:
            check_consensus(pick_consensus, "imitation's pick consensus")
        check_min_passing(min_passing, "imitation")
        check_allocation(allocation, "imitation")
        self.intent_check: IntentCheck | None = None  # set one to pass only candidates read as the demonstration
        # With an intent check, one on `exact_key`s prefers the candidates that pick the demonstrated item itself
        # (`decide_exact_first`).
        self.exact_check: IntentCheck | None = None
        # With an intent check, a demonstrated pick goes only to a learner that can carry it on to the delivery the
        # demonstration shows later (`chain_check`; `pick_team`).
        self.chain_check: ChainCheck | None = None
        self.consensus = consensus  # execute the mean of the chosen robot's best passing candidates (`consensus`)
        # ...and of this many where the intent check reads the demonstration as a pick (None: `consensus` there too;
        # `DecisionRules.pick_consensus`).
        self.pick_consensus = pick_consensus
        self.min_passing = min_passing  # a robot with fewer passing candidates takes no part (`check_min_passing`)
        self.allocation = allocation  # how Eq. 11 gives a step to one robot (`association.ALLOCATIONS`)
        self.generators = generators
        self.motion_encoders = motion_encoders
        self.encode_texts = encode_texts
        self.thresholds = thresholds
        self._groups: dict[tuple[tuple[str, ...], bool], list[BatchedGroup]] = {}
        with torch.no_grad():
            self.unknown = encode_texts([unknown_text])[0].float()

    @property
    def prefers_item_itself(self) -> bool:
        """Whether a pick's candidates that read as the demonstrated item itself go first (`--exact-first`)."""
        return self.intent_check is not None and self.exact_check is not None

    def pick_team(self, demo: Demonstration, later: Sequence[Demonstration], team: Sequence[str]) -> list[str]:
        """The learners of `team` that take part in imitating `demo`, a step of a longer demonstration whose steps
        after it are `later`: all of them, unless a chain check holds back, at a pick, those that could not carry
        it on to the delivery `later` shows (`chain_check`). Every step is read by the intent check."""
        if self.chain_check is None or self.intent_check is None or self._phase_of([demo])[0] != "picking":
            return list(team)
        return self.chain_check.pickers(team, self._phase_of(later))

    def _phase_of(self, demos: Sequence[Demonstration]) -> list[str]:
        """The phase each demonstration (or instruction) reads as through the intent check."""
        if not demos:
            return []
        with torch.no_grad():
            embedded = torch.stack([self.embed_demonstration(d) for d in demos])
        return [self.intent_check.keys[int(k)][0] for k in self.intent_check.read(embedded)]

    def step_in_chain(
        self,
        demo: Demonstration,
        later: Sequence[Demonstration],
        learner_states: dict[str, np.ndarray],
        **step_options,
    ) -> StepResult:
        """`step` with the learners `pick_team` does not let take part in `demo` held back; `demo` is one step of a
        longer demonstration whose later steps are `later`."""
        team = set(self.pick_team(demo, later, list(learner_states)))
        return self.step(demo, learner_states, held_back=[r for r in learner_states if r not in team], **step_options)

    def embed_demonstration(self, demo: Demonstration) -> torch.Tensor:
        """f_psi_j(tau_j) for a trajectory, f_xi(text) for an instruction: both land in the same space."""
        with torch.no_grad():
            if demo.instruction is not None:
                return self.encode_texts([demo.instruction])[0].float()
            encoder = self._encoder(demo.robot)
            state = torch.as_tensor(np.asarray(demo.state, np.float32))[None]
            actions = torch.as_tensor(np.asarray(demo.actions, np.float32))[None]
            return encoder.encode(state, actions)[0].float()

    def step(
        self,
        demo: Demonstration | torch.Tensor,
        learner_states: dict[str, np.ndarray],
        candidates: int = 256,
        seed: int = 0,
        top_k: int = 3,
        thresholds: Thresholds | None = None,
        held_back: Sequence[str] = (),
    ) -> StepResult:
        """Sample, embed, associate for every learner at once; `demo` may be pre-embedded (D,). An instruction is
        judged by the instruction cuts (`Thresholds.for_instructions`) unless `thresholds` is given. The learners
        `held_back` (a chain check's, `step_in_chain`) draw their candidates as the others do, so that everyone's
        draws are the same with or without them, and none of theirs passes."""
        if thresholds is None:
            instructed = isinstance(demo, Demonstration) and demo.instruction is not None
            thresholds = self.thresholds.for_instructions() if instructed else self.thresholds
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        target = demo if isinstance(demo, torch.Tensor) else self.embed_demonstration(demo)
        samples: dict[str, torch.Tensor] = {}
        robots: list[str] = []
        scored: list[np.ndarray] = []
        # One random stream per step for every learner's candidates, z from each generator's own prior.
        rng = torch.Generator().manual_seed(seed)
        check = self.intent_check
        demo_reading = None if check is None else check.read(target[None])[0]
        exact = self.exact_check if check is not None else None
        said = isinstance(demo, Demonstration) and demo.instruction is not None
        item_reading = None if exact is None else exact.item_reading(target, text=said)  # None: no item to prefer
        # An instruction naming the item falls back to its class scored against the class's own instruction.
        class_target = None if item_reading is None or not said else check.class_instruction(int(demo_reading))
        class_scored: list[np.ndarray] = []
        reads: list[np.ndarray] = []
        reads_item: list[np.ndarray] = []
        t_sample = t_encode = t_score = 0.0
        for group in self._groups_for(tuple(learner_states), candidates):
            states = group.stack_states(
                [torch.as_tensor(np.asarray(learner_states[r], np.float32)).reshape(-1) for r in group.robots]
            )
            ta = time.perf_counter()
            actions = group.sample(states, group.latents(states, candidates, rng))
            tb = time.perf_counter()
            emb = group.encode(states, actions)
            tc = time.perf_counter()
            # Scored per group (R, K, 2), so that a thousand robots' embeddings are never copied into one tensor.
            scored.append(exp_cosines(emb, target, self.unknown).reshape(-1, 2))
            if class_target is not None:
                class_scored.append(exp_cosines(emb, class_target, self.unknown).reshape(-1, 2))
            if check is not None:
                reads.append(check.reads_as(emb, demo_reading).numpy())
            if item_reading is not None:
                reads_item.append(exact.reads_as(emb, item_reading).numpy())
            t_sample += tb - ta
            t_encode += tc - tb
            t_score += time.perf_counter() - tc
            robots += group.robots
            for i, robot in enumerate(group.robots):
                samples[robot] = group.actions_of(i, actions)
        t1 = time.perf_counter()
        exp_cos = np.concatenate(scored) if len(scored) > 1 else scored[0]
        reads_as_demo = None if check is None else np.concatenate(reads)
        counts = [candidates] * len(robots)
        if held_back:
            if reads_as_demo is None:
                raise ImitationError("holding learners back (the chain check) needs the intent check")
            reads_as_demo = reads_as_demo & np.repeat([r not in held_back for r in robots], counts)
        if item_reading is None:
            decision = decide(
                robots, counts, exp_cos, thresholds, top_k, reads_as_demo, self.min_passing, self.allocation
            )
        else:
            by_class = np.concatenate(class_scored) if class_scored else None
            decision = decide_exact_first(
                robots, counts, exp_cos, thresholds, top_k, reads_as_demo, np.concatenate(reads_item),
                self.min_passing, self.allocation, by_class,
            )  # fmt: skip
            if decision.class_fallback and by_class is not None:
                exp_cos = by_class  # what the consensus ranks the chosen robot's candidates by
        if held_back:
            decision.reason = _held_back_reason(decision, robots, held_back)
        t2 = time.perf_counter()
        scoring = t_score + t2 - t1
        timings.update(sampling=1e3 * t_sample, encoding=1e3 * t_encode, scoring=1e3 * scoring, total=1e3 * (t2 - t0))
        m = self._consensus_for(demo_reading)
        if decision.inactive:
            chosen = None
        elif m == PAPER:
            chosen = samples[decision.robot][decision.candidate].numpy()
        else:
            actions = samples[decision.robot].numpy()
            chosen = self._consensus(decision, robots, candidates, exp_cos, actions, m)
        return StepResult(decision, chosen, {r: a.numpy() for r, a in samples.items()}, timings)

    def _consensus_for(self, reading) -> int:
        """The consensus at a step whose demonstration the intent check read as `reading` (a key index; None: not
        read): `pick_consensus` at a pick where one is set, else `consensus`."""
        if self.pick_consensus is None or reading is None or self.intent_check is None:
            return self.consensus
        return self.pick_consensus if self._picks([reading])[0] else self.consensus

    def reads_as_pick(self, demonstrations: torch.Tensor) -> np.ndarray | None:
        """(N, D) demonstration embeddings -> (N,) whether the intent check reads each as a pick; None where no pick
        consensus is set (every row executes `consensus`)."""
        if self.pick_consensus is None or self.intent_check is None:
            return None
        return self._picks(self.intent_check.read(demonstrations).numpy())

    def _picks(self, readings) -> np.ndarray:
        """Which of the intent check's readings (key indices) are picks: a key's first element is its phase."""
        return np.array([self.intent_check.keys[int(k)][0] == "picking" for k in readings], dtype=bool)

    def _consensus(self, decision: Decision, robots, candidates: int, exp_cos, actions, m: int) -> np.ndarray:
        """The chosen robot's executed motion under `consensus`: the mean of its best passing candidates nearest their
        medoid (`consensus_rows`; which pass is what `decide` found)."""
        i = robots.index(decision.robot)
        rows = slice(i * candidates, (i + 1) * candidates)  # robot i's candidates, in the order decide() saw
        valid, aligned = -exp_cos[rows, 0], exp_cos[rows, 1]
        passing = decision.passing_mask[rows]
        passing_count = int(passing.sum())
        used = min(m, passing_count)
        pool = min(POOL_FACTOR * m, passing_count)
        decision.reason += (
            f"; executed: the mean of the {used} of its {pool} best passing candidates nearest their medoid (consensus)"
            if used > 1
            else f"; executed: its only passing candidate (a consensus of {m} had no others)"
        )
        return consensus_rows(actions[None], (valid + aligned)[None], passing[None], m)[0]

    def step_many(
        self,
        learner: str,
        states: np.ndarray,
        demonstrations: torch.Tensor,
        candidates: int = 256,
        seed: int = 0,
        thresholds: Thresholds | None = None,
    ) -> BatchResult:
        """N runs of agent-to-agent imitation for one learner in one batched pass (the protocols' 500 runs per pair).

        `states` (N, S) are the learner's start states, `demonstrations` (N, D) the demonstrations' embeddings.
        """
        generator = self.generators[learner] if learner in self.generators else None
        if generator is None:
            raise ImitationError(f"no generator for learner {learner!r} (have: {', '.join(sorted(self.generators))})")
        encoder = self._encoder(learner)
        s = torch.as_tensor(np.asarray(states, np.float32))
        n = s.shape[0]
        with torch.no_grad():
            actions = generator.sample(s, candidates, seed=seed)  # (N, K, H, A)
            emb = encoder.encode(s.repeat_interleave(candidates, dim=0), actions.flatten(0, 1))
            emb = emb.reshape(n, candidates, -1).float()
        decisions = self.associate_many(learner, emb, demonstrations.float(), thresholds)
        picks = self.reads_as_pick(demonstrations.float())
        return BatchResult(decisions, self.executed_rows(actions.numpy(), decisions, picks))

    def associate_many(
        self, learner: str, embeddings: torch.Tensor, demonstrations: torch.Tensor, thresholds: Thresholds | None = None
    ) -> BatchDecisions:
        """Eqs. 8-10 row by row for one learner's candidates already embedded, (N, K, D) against (N, D)
        demonstrations, with the intent check when one is set: what `step_many` decides with, and the protocols,
        which embed a learner's candidates once for every demonstrator."""
        th = thresholds or self.thresholds
        check = self.intent_check
        reads = None if check is None else check.reads_as_rows(embeddings, demonstrations)
        exact = self.exact_check if check is not None else None
        reads_item = None if exact is None else exact.reads_as_item_rows(embeddings, demonstrations)
        return associate_rows(
            embeddings, demonstrations, self.unknown, th.valid_for(learner), th.aligned_for(learner), reads,
            self.min_passing, reads_item,
        )  # fmt: skip

    def executed_rows(
        self, actions: np.ndarray, decisions: BatchDecisions, picks: np.ndarray | None = None
    ) -> np.ndarray:
        """What each run executes, (N, K, H, A) candidates -> (N, H, A): the chosen candidate (or, with
        `consensus`, the mean of the run's best passing ones); rows of inactive runs are NaN. `picks`
        (`reads_as_pick`): the rows whose demonstration reads as a pick, which execute `pick_consensus`."""
        chosen = np.full((actions.shape[0], *actions.shape[2:]), np.nan, dtype=np.float32)
        m_of = np.full(actions.shape[0], self.consensus)
        if picks is not None and self.pick_consensus is not None:
            m_of[np.asarray(picks, dtype=bool)] = self.pick_consensus
        total = decisions.v_valid + decisions.v_aligned
        for m in np.unique(m_of):
            rows = np.flatnonzero(m_of == m)
            if m == PAPER:
                active = rows[decisions.chosen[rows] >= 0]
                chosen[active] = actions[active, decisions.chosen[active]]
            else:
                mean = consensus_rows(actions[rows], total[rows], decisions.passing[rows], int(m))
                chosen[rows] = mean.astype(np.float32)
        return chosen

    def _groups_for(self, learners: tuple[str, ...], candidates: int) -> list[BatchedGroup]:
        """Stacked networks for this set of learners, built once per distinct team and grouping."""
        merge = merge_bodies(len(learners), candidates)
        if (learners, merge) not in self._groups:
            for robot in learners:
                if robot not in self.generators:
                    have = ", ".join(sorted(self.generators))
                    raise ImitationError(f"no generator for learner {robot!r} (have: {have})")
                self._encoder(robot)
            self._groups[learners, merge] = build_groups(
                {r: self.generators[r] for r in learners}, {r: self.motion_encoders[r] for r in learners}, merge
            )
        return self._groups[learners, merge]

    def _encoder(self, robot: str | None) -> nn.Module:
        if robot not in self.motion_encoders:
            have = ", ".join(sorted(self.motion_encoders))
            raise ImitationError(f"the intention bundle has no motion encoder for {robot!r} (have: {have})")
        return self.motion_encoders[robot]


def _held_back_reason(decision: Decision, robots: Sequence[str], held_back: Sequence[str]) -> str:
    """The decision's reason, saying which learners the chain check held back (and that it left no one, if so)."""
    names = ", ".join(held_back)
    if decision.inactive and set(robots) <= set(held_back):
        return (
            f"inactive: no learner could carry the pick on to the delivery the demonstration shows (held back: {names})"
        )
    return decision.reason + f"; held back by the chain check (could not carry the pick on): {names}"
