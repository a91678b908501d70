"""Choosing what to do: keep candidates above both thresholds (Eq. 8), take the best V (Eqs. 9-10) over one learner or
over the union of a team's learners (Eq. 11), or stay inactive — with the reasons kept for every decision."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from iail_models.imitation.scoring import overall, v_valid
from iail_models.imitation.thresholds import Thresholds

# How Eq. 11 gives the step to one learner (`--allocation`). BEST_V is the paper's: the best V over the union of every
# learner's passing candidates. MOST_PASSING: the learner with the most passing candidates (ties: the best V), then its
# best V. Why: V differs by hundredths between two learners that can both do the step, and a demonstration and its
# instruction then tip it to different ones (Cuboat's monitoring V 0.99 against Diablo's 0.95 for a demonstration,
# 0.25 against 0.29 for its text: 11 of the 18 steps where the instruction disagreed at world seeds 0-2). How many of
# its thousands of candidates pass says which learner does it reliably (873 of Cuboat's against 226 of Diablo's there).
BEST_V = "best-v"
MOST_PASSING = "most-passing"
ALLOCATIONS = (BEST_V, MOST_PASSING)


@dataclass(frozen=True)
class CandidateScore:
    robot: str
    index: int
    v_valid: float
    v_aligned: float
    passed_valid: bool
    passed_aligned: bool
    reads_as_demo: bool = True  # with an intent check (`intent_check`): it reads as the demonstration does
    # Its robot has at least `min_passing` passing candidates (`decide`); else none of them counts as passing.
    supported: bool = True

    @property
    def v(self) -> float:
        return self.v_valid + self.v_aligned

    @property
    def passed(self) -> bool:
        return self.passed_valid and self.passed_aligned and self.reads_as_demo and self.supported


@dataclass
class Decision:
    """One step's outcome: the chosen (robot, candidate) or inactive, and why."""

    robot: str | None
    candidate: int | None
    scores: CandidateScore | None
    top: dict[str, list[CandidateScore]] = field(default_factory=dict)
    passing: dict[str, int] = field(default_factory=dict)  # per robot, its candidates passing Eq. 8 (and the check)
    reason: str = ""
    # Which candidates passed (every threshold and, with one, the intent check), flat in the order `decide` saw them:
    # what a consensus averages over, so that it is decided once (None where no candidates were scored).
    passing_mask: np.ndarray | None = field(default=None, repr=False)
    # Robots whose candidates passed but fewer than `min_passing` of them (`decide`), so they took no part.
    set_aside: dict[str, int] = field(default_factory=dict)
    # Set by `decide_exact_first` where no learner had enough of the item's own candidates and its class's took part.
    class_fallback: bool = False

    @property
    def inactive(self) -> bool:
        return self.robot is None


def associate(
    embeddings: dict[str, torch.Tensor],
    demonstration: torch.Tensor,
    unknown: torch.Tensor,
    thresholds: Thresholds,
    top_k: int = 3,
    min_passing: int = 1,
    allocation: str = BEST_V,
) -> Decision:
    """Eqs. 8-11 for any number of learners; one learner is the agent-to-agent case.

    `embeddings[robot]` are the (K_i, D) unit embeddings of that learner's candidates (f_psi_i of its generator's
    samples); `demonstration` is the (D,) embedding of the demonstration (f_psi_j of tau_j, or f_xi of an
    instruction); `unknown` is f_xi("unknown"). All candidates are scored in one pass. A learner with fewer than
    `min_passing` passing candidates takes no part (`check_min_passing`); `allocation` as in `decide`.
    """
    robots = [r for r, e in embeddings.items() if e.shape[0] > 0]
    if not robots:
        return Decision(None, None, None, reason="no learner produced candidates")
    stacked = torch.cat([embeddings[r] for r in robots], dim=0) if len(robots) > 1 else embeddings[robots[0]]
    counts = [embeddings[r].shape[0] for r in robots]
    scored = exp_cosines(stacked, demonstration, unknown)
    return decide(robots, counts, scored, thresholds, top_k, min_passing=min_passing, allocation=allocation)


def exp_cosines(embeddings: torch.Tensor, demonstration: torch.Tensor, unknown: torch.Tensor) -> np.ndarray:
    """(..., 2): exp(cos) of each candidate to "unknown" and to the demonstration -- Eqs. 6 and 7 are -[..., 0] and
    [..., 1] -- in one matmul against both."""
    with torch.no_grad():
        references = torch.stack([unknown, demonstration], dim=1).to(embeddings.dtype)
        return torch.exp(embeddings @ references).numpy()


def decide(
    robots: list[str],
    counts: list[int],
    exp_cos: np.ndarray,
    thresholds: Thresholds,
    top_k: int = 3,
    reads_as_demo: np.ndarray | None = None,
    min_passing: int = 1,
    allocation: str = BEST_V,
) -> Decision:
    """Eqs. 8-11 on scored candidates: `exp_cos` (sum(counts), 2) from `exp_cosines`, robots' rows in order;
    `reads_as_demo` (sum(counts),) bool, from an intent check, keeps only the candidates that read as the
    demonstration; a robot with fewer than `min_passing` passing candidates takes no part (`check_min_passing`);
    `allocation` is how the step goes to one robot (ALLOCATIONS).

    Plain numpy: the selection is a few microsecond-sized operations on all candidates at once, where a torch op
    each would cost far more per call."""
    counts_np = np.asarray(counts)
    owner = np.repeat(np.arange(len(robots)), counts_np)
    offsets = np.concatenate([[0], np.cumsum(counts_np)])
    valid_np, aligned_np = -exp_cos[:, 0], exp_cos[:, 1]
    total_np = aligned_np + valid_np  # Eq. 10
    ok_v = valid_np > np.repeat([thresholds.valid_for(r) for r in robots], counts_np)
    ok_a = aligned_np > np.repeat([thresholds.aligned_for(r) for r in robots], counts_np)
    reads = np.ones_like(ok_v) if reads_as_demo is None else np.asarray(reads_as_demo, bool)
    passing = ok_v & ok_a & reads
    passing_counts = np.bincount(owner, weights=passing, minlength=len(robots)).astype(int)
    supported = (passing_counts == 0) | (passing_counts >= min_passing)  # False: set aside for too few passing
    set_aside = {name: int(passing_counts[r]) for r, name in enumerate(robots) if not supported[r]}
    if set_aside:
        passing = passing & np.repeat(supported, counts_np)

    def score(flat: int) -> CandidateScore:
        r = int(owner[flat])
        return CandidateScore(
            robots[r],
            int(flat - offsets[r]),
            float(valid_np[flat]),
            float(aligned_np[flat]),
            bool(ok_v[flat]),
            bool(ok_a[flat]),
            bool(reads[flat]),
            bool(supported[r]),
        )

    # Per robot, the passing candidates first, then the best of the rest, each by overall score.
    if len(set(counts)) == 1:  # the usual case: every learner drew K candidates, one 2-D sort for all
        k = counts[0]
        order = np.lexsort((-total_np.reshape(-1, k), ~passing.reshape(-1, k)), axis=-1)[:, :top_k]
        firsts = [offsets[r] + order[r] for r in range(len(robots))]
    else:
        firsts = []
        for r in range(len(robots)):
            lo, hi = int(offsets[r]), int(offsets[r + 1])
            firsts.append(lo + np.lexsort((-total_np[lo:hi], ~passing[lo:hi]))[:top_k])
    top = {name: [score(int(i)) for i in firsts[r]] for r, name in enumerate(robots)}
    passing_count = {name: int(passing_counts[r]) for r, name in enumerate(robots)}
    aside = _set_aside_reason(set_aside, min_passing)

    if not passing.any():
        why = _inactive_reason(ok_v, ok_a, reads) if not set_aside else "inactive: " + aside.removeprefix("; ")
        return Decision(None, None, None, top, passing_count, why, passing, set_aside)
    masked = np.where(passing, total_np, -np.inf)
    if allocation == MOST_PASSING:
        support = np.where(supported, passing_counts, 0)
        best_v = np.full(len(robots), -np.inf)
        np.maximum.at(best_v, owner, masked)
        winner = int(np.lexsort((-best_v, -support))[0])  # the most passing, then the best V
        best = int(np.argmax(np.where(owner == winner, masked, -np.inf)))
        chosen = score(best)
        why = f"{chosen.robot} has the most passing candidates ({support[winner]})"
        others = [r for r in np.argsort(-support, kind="stable") if r != winner and support[r] > 0]
        if others:
            why += f"; next: {robots[others[0]]} with {support[others[0]]}"
        why += f"; its candidate {chosen.index} has the highest V = {chosen.v:.3f} of them"
    else:
        best = int(np.argmax(masked))
        chosen = score(best)
        runner_up = _best_other_robot(masked, owner, best)
        why = f"{chosen.robot} candidate {chosen.index} has the highest V = {chosen.v:.3f} among passing candidates"
        if runner_up is not None:
            other = score(runner_up)
            why += f" (best of another robot: {other.robot} with V = {other.v:.3f})"
    return Decision(chosen.robot, chosen.index, chosen, top, passing_count, why + aside, passing, set_aside)


def decide_exact_first(
    robots: list[str],
    counts: list[int],
    exp_cos: np.ndarray,
    thresholds: Thresholds,
    top_k: int,
    reads_as_demo: np.ndarray,
    reads_as_item: np.ndarray,
    min_passing: int = 1,
    allocation: str = BEST_V,
    class_exp_cos: np.ndarray | None = None,
) -> Decision:
    """`decide` among the candidates that also read as picking the demonstrated item itself (`reads_as_item`, an
    intent check on `exact_key`s), and only where no learner has `min_passing` of those, among every candidate of
    its class (`reads_as_demo`), scored by `class_exp_cos` when given (an instruction naming the item: against the
    class's own instruction, `IntentCheck.class_instruction`) and by `exp_cos` otherwise.

    Why: the class check passes a same-class substitute as readily as the item, and the allocation then goes by
    numbers (`MOST_PASSING`) or by V, which tell the two apart by chance. In the team protocol's same-item scenarios
    (large preset, seed 0) Pepper won the pick with 1,494 passing candidates, none of them the demonstrated red
    block, against Single-Arm's 660, all of them it. Not in the preset: docs/lab-notebook.md, "Scale", "Exact first"."""
    exact = decide(robots, counts, exp_cos, thresholds, top_k, reads_as_demo & reads_as_item, min_passing, allocation)
    if not exact.inactive:
        exact.reason += "; exact first: only candidates read as picking the demonstrated item itself took part"
        return exact
    by_class = exp_cos if class_exp_cos is None else class_exp_cos
    decision = decide(robots, counts, by_class, thresholds, top_k, reads_as_demo, min_passing, allocation)
    if not decision.inactive:
        decision.class_fallback = True
        decision.reason += (
            "; exact first: no learner had enough candidates read as the demonstrated item itself, so its class's "
            "took part"
        )
    return decision


def check_min_passing(n: int, where: str) -> None:
    """A robot takes part in Eq. 11 only when at least n of its candidates pass. Of thousands of draws, a handful
    passing is the tail of its generator reaching the thresholds by chance, not a motion it can do: in Fig. 3D's
    world with no cup, 1-3 of Diablo's 4,096 preparations of a handover pass (with nothing held to hand over); in the
    team protocol at world seed 2, learners acted on 1-4 passing candidates seven times and achieved nothing in six.
    1 is the paper's rule; the large preset asks for 8 (docs/lab-notebook.md, "Scale")."""
    from iail_data.errors import IailError

    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise IailError(f"{where}: min passing must be a whole number >= 1 (1 = the paper's rule), got {n!r}")


def check_allocation(allocation: str, where: str) -> None:
    from iail_data.errors import IailError

    if allocation not in ALLOCATIONS:
        raise IailError(f"{where}: allocation {allocation!r} is not one of {', '.join(ALLOCATIONS)}")


def _set_aside_reason(set_aside: dict[str, int], min_passing: int) -> str:
    if not set_aside:
        return ""
    robots = ", ".join(f"{r} ({n})" for r, n in set_aside.items())
    return f"; too few passing candidates to take part (fewer than {min_passing}): {robots}"


def _best_other_robot(masked: np.ndarray, owner: np.ndarray, best: int) -> int | None:
    other = np.where(owner == owner[best], -np.inf, masked)
    if not np.isfinite(other).any():
        return None
    return int(np.argmax(other))


def _inactive_reason(ok_valid: np.ndarray, ok_aligned: np.ndarray, reads: np.ndarray) -> str:
    if not ok_valid.any():
        return "inactive: every candidate is too close to 'unknown' (V_valid below its threshold)"
    if not ok_aligned.any():
        return "inactive: no candidate is aligned with the demonstration (V_aligned below its threshold)"
    if (ok_valid & ok_aligned).any():
        return "inactive: every valid and aligned candidate reads as another intent than the demonstration does"
    return "inactive: no candidate is both valid and aligned (the valid ones are not aligned, and vice versa)"


@dataclass
class BatchDecisions:
    """Many independent single-learner decisions at once (one row per run), as the evaluation protocols need them."""

    chosen: np.ndarray  # (N,) candidate index, -1 where the learner stays inactive
    v_valid: np.ndarray  # (N, K)
    v_aligned: np.ndarray  # (N, K)
    passing: np.ndarray  # (N, K) bool

    @property
    def inactive(self) -> np.ndarray:
        return self.chosen < 0


def associate_rows(
    embeddings: torch.Tensor,
    demonstrations: torch.Tensor,
    unknown: torch.Tensor,
    eps_valid: float,
    eps_aligned: float,
    reads_as_demo: torch.Tensor | None = None,
    min_passing: int = 1,
    reads_as_item: torch.Tensor | None = None,
) -> BatchDecisions:
    """Eqs. 8-10 row by row without a Python loop: (N, K, D) candidates against (N, D) demonstrations;
    `reads_as_demo` (N, K) bool, from an intent check, keeps only the candidates that read as their row's
    demonstration; `reads_as_item` (N, K) bool keeps, in each row with at least `min_passing` such candidates, only
    those that read as picking the demonstrated item itself (`decide_exact_first`); a row with fewer than
    `min_passing` passing candidates stays inactive (`check_min_passing`)."""
    with torch.no_grad():
        valid = v_valid(embeddings, unknown)  # (N, K)
        aligned = torch.exp(torch.einsum("nkd,nd->nk", embeddings, demonstrations))
        passing = (valid > eps_valid) & (aligned > eps_aligned)
        if reads_as_demo is not None:
            passing &= reads_as_demo
        if reads_as_item is not None:
            exact = passing & reads_as_item
            passing = torch.where(exact.sum(dim=1, keepdim=True) >= min_passing, exact, passing)
        if min_passing > 1:
            passing &= passing.sum(dim=1, keepdim=True) >= min_passing
        total = torch.where(passing, overall(valid, aligned), torch.full_like(valid, -torch.inf))
        best = torch.argmax(total, dim=1)
        chosen = torch.where(passing.any(dim=1), best, torch.full_like(best, -1))
    return BatchDecisions(chosen.numpy(), valid.numpy(), aligned.numpy(), passing.numpy())
