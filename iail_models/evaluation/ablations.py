"""Ablations on the team world that answer the paper's open questions: which loss, which thresholds, how much noise.

Every variant runs the same team protocol (the same scenarios, demonstrations and seeds) and changes one thing
against the reference setting (our bundle as stored -- improved loss, calibrated thresholds -- in the world's own
noise): the paper's one fixed threshold pair for every robot; aligned thresholds calibrated on expert pairs instead of
on decisions (`decision_calibration`); the other way to choose the executed motion (the argmax of Eq. 10 when the
reference executes a consensus, a consensus of CONSENSUS_ABLATION candidates when it takes the argmax:
`iail_models.imitation.consensus`); the other way to pass candidates (without the intent check when the reference
uses it, with it when not and the bundles carry the intents to check by: `iail_models.imitation.intent_check`); every
robot taking part whatever its number of passing candidates, when the reference asks for a minimum
(`iail_models.imitation.association.check_min_passing`); Eq. 11's best V over all learners when the reference gives
a step to the learner with the most passing candidates (`iail_models.imitation.association.ALLOCATIONS`); a bundle
trained with the paper's loss (Eqs. 2-5), when one is given; and the world's sensor and actuator noise scaled by each
factor.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import NamedTuple

from iail_data.sim.world import World
from iail_models.evaluation.protocols import run_team_protocol
from iail_models.evaluation.team_metrics import team_tables
from iail_models.imitation.association import BEST_V, MOST_PASSING
from iail_models.imitation.consensus import PAPER
from iail_models.imitation.imitator import Imitator

# (training seed, bundle reference, threshold mode, consensus, intent check, min passing, allocation) -> that seed's
# imitator; the runner builds them from the registry.
BuildImitator = Callable[[int, str, str, int, bool, int, str], Imitator]
DEFAULT_NOISE_FACTORS = (0.0, 2.0)
CONSENSUS_ABLATION = 4  # candidates averaged by the consensus variant when the reference takes the argmax


class Variant(NamedTuple):
    """One ablation: what it is called, what differs in words, and the setting it runs."""

    name: str
    changes: str
    refs: Sequence[str]
    mode: str  # threshold mode
    world: World
    consensus: int
    intent_check: bool
    min_passing: int
    allocation: str


@dataclass(frozen=True)
class AblationRow:
    name: str
    changes: str  # what differs from the reference setting, in words
    task_success: float
    best_adaptation: float
    feasible_assignments: float
    every_learner_used: bool

    def to_dict(self) -> dict:
        return asdict(self)


def _row(name: str, changes: str, outcomes, learners: Sequence[str]) -> AblationRow:
    tables = team_tables(outcomes, learners)
    rows = {r.name: r for r in tables.table1}
    return AblationRow(
        name,
        changes,
        rows["Task success"].rate,
        rows["Best adaptation"].rate,
        tables.feasible_assignment_rate,
        tables.every_learner_used,
    )


def run_team_ablations(
    world: World,
    build: BuildImitator,
    models: Sequence[str],
    seeds: Sequence[int],
    paper_loss_models: Sequence[str] = (),
    scenarios: int = 30,
    world_seed: int = 0,
    candidates: int = 256,
    noise_factors: Sequence[float] = DEFAULT_NOISE_FACTORS,
    consensus: int = PAPER,
    intent_check: bool | None = False,
    min_passing: int = 1,
    allocation: str = BEST_V,
    on_variant: Callable[[str], None] | None = None,
) -> list[AblationRow]:
    """One row per variant, the reference first; `models` and `paper_loss_models` hold one reference per seed.
    `consensus` is the reference's choice of the executed motion (`iail_models.imitation.consensus`),
    `intent_check` whether it passes only candidates read as the demonstration (None: the bundles cannot check, they
    carry no calibration intents, so there is no row for the other way), `min_passing` the fewest passing candidates
    with which a robot takes part (above 1, a row without the minimum), `allocation` how Eq. 11 gives a step to one
    robot (other than the paper's, a row with the paper's)."""
    learners = list(world.file.teams["learner"])

    def protocol(refs: Sequence[str], mode: str, in_world: World, chosen_by: int, checked: bool, least: int, to: str):
        imitators = {
            seed: build(seed, ref, mode, chosen_by, checked, least, to) for seed, ref in zip(seeds, refs, strict=True)
        }
        return run_team_protocol(in_world, imitators, scenarios, world_seed, candidates)

    executes = "the best candidate" if consensus == PAPER else f"the mean of the best {consensus} candidates"
    checked = ", with the intent check" if intent_check else ""
    if min_passing > 1:
        checked += f", each robot taking part only with at least {min_passing} passing candidates"
    if allocation == MOST_PASSING:
        checked += ", each step going to the robot with the most passing candidates"

    def variant(name: str, changes: str, **change) -> Variant:
        same = Variant(name, changes, models, "stored", world, consensus, bool(intent_check), min_passing, allocation)
        return same._replace(**change)

    reference = f"our bundle as stored (improved loss, calibrated thresholds), default noise, executing {executes}"
    variants = [
        variant("reference", reference + checked),
        variant("fixed thresholds", "the paper's one fixed threshold pair for every robot", mode="fixed"),
        variant(
            "pair-calibrated thresholds",
            "aligned thresholds calibrated on expert pairs, not on decisions (where the bundle has both)",
            mode="pairs",
        ),
    ]
    if consensus == PAPER:
        changes = (
            f"the chosen robot executes the mean of {CONSENSUS_ABLATION} of its best passing candidates, those nearest "
            "their medoid"
        )
        variants.append(variant(f"consensus of {CONSENSUS_ABLATION}", changes, consensus=CONSENSUS_ABLATION))
    else:
        changes = "the chosen robot executes its best candidate alone (the paper's Eq. 10)"
        variants.append(variant("argmax", changes, consensus=PAPER))
    if intent_check:
        changes = "every valid and aligned candidate passes, whatever it reads as (the paper's Eq. 8)"
        variants.append(variant("no intent check", changes, intent_check=False))
    elif intent_check is not None:
        changes = "only candidates that read as the demonstration's intent pass (`intent_check`)"
        variants.append(variant("intent check", changes, intent_check=True))
    if min_passing > 1:
        changes = "a robot takes part with any number of passing candidates, one will do (the paper's rule)"
        variants.append(variant("no minimum of passing candidates", changes, min_passing=1))
    if allocation != BEST_V:
        changes = "each step goes to the robot of the best V over all learners' passing candidates (the paper's Eq. 11)"
        variants.append(variant("best V over all learners", changes, allocation=BEST_V))
    if paper_loss_models:
        changes = "intention space trained with the paper's loss (Eqs. 2-5)"
        variants.append(variant("paper loss", changes, refs=paper_loss_models))
    for factor in noise_factors:
        noisy = world.with_noise(sensor=world.sensor_noise * factor, actuator=world.actuator_noise * factor)
        variants.append(variant(f"noise x{factor:g}", f"sensor and actuator noise x{factor:g}", world=noisy))
    rows = []
    for v in variants:
        outcomes = protocol(v.refs, v.mode, v.world, v.consensus, v.intent_check, v.min_passing, v.allocation)
        rows.append(_row(v.name, v.changes, outcomes, learners))
        if on_variant is not None:
            on_variant(v.name)
    return rows
