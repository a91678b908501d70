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
trained with the paper's loss (Eqs. 2-5), when one is given; chosen motions run open loop, when the world's driver
tracks them (`driver` in the world file); and the world's sensor and actuator noise scaled by each factor.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from typing import NamedTuple

from iail_data.sim.world import World
from iail_models.evaluation.protocols import TeamCase, run_team_protocol, team_cases
from iail_models.evaluation.team_metrics import team_tables
from iail_models.imitation.association import BEST_V
from iail_models.imitation.consensus import PAPER
from iail_models.imitation.decision_rules import PAPERS, DecisionRules
from iail_models.imitation.imitator import Imitator

# (training seed, bundle reference, threshold mode, decision rules) -> that seed's imitator; the runner builds them
# from the registry.
BuildImitator = Callable[[int, str, str, DecisionRules], Imitator]
DEFAULT_NOISE_FACTORS = (0.0, 2.0)
CONSENSUS_ABLATION = 4  # candidates averaged by the consensus variant when the reference takes the argmax


class Variant(NamedTuple):
    """One ablation: what it is called, what differs in words, and the setting it runs."""

    name: str
    changes: str
    refs: Sequence[str]
    mode: str  # threshold mode
    world: World
    rules: DecisionRules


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


def team_ablation_variants(
    world: World,
    models: Sequence[str],
    rules: DecisionRules = PAPERS,
    intent_checkable: bool = True,
    paper_loss_models: Sequence[str] = (),
    noise_factors: Sequence[float] = DEFAULT_NOISE_FACTORS,
) -> list[Variant]:
    """The variants, the reference first: `models` (one reference per seed) deciding by `rules`, then one change
    each. The other way to pass candidates needs bundles that carry the intents to check by: without
    `intent_checkable`, a reference without the check gets no row for it. A rule that is not the paper's gets a row
    with the paper's; `paper_loss_models` (one per seed), a row with them."""

    def variant(name: str, changes: str, **change) -> Variant:
        return Variant(name, changes, models, "stored", world, rules)._replace(**change)

    def ruled(name: str, changes: str, **rule) -> Variant:
        return variant(name, changes, rules=replace(rules, **rule))

    reference = "our bundle as stored (improved loss, calibrated thresholds), default noise, " + rules.describe()
    variants = [
        variant("reference", reference),
        variant("fixed thresholds", "the paper's one fixed threshold pair for every robot", mode="fixed"),
        variant(
            "pair-calibrated thresholds",
            "aligned thresholds calibrated on expert pairs, not on decisions (where the bundle has both)",
            mode="pairs",
        ),
    ]
    if rules.consensus == PAPER:
        changes = (
            f"the chosen robot executes the mean of {CONSENSUS_ABLATION} of its best passing candidates, those nearest "
            "their medoid"
        )
        variants.append(ruled(f"consensus of {CONSENSUS_ABLATION}", changes, consensus=CONSENSUS_ABLATION))
    else:
        changes = "the chosen robot executes its best candidate alone (the paper's Eq. 10)"
        variants.append(ruled("argmax", changes, consensus=PAPER, pick_consensus=None))
    if rules.intent_check:
        changes = "every valid and aligned candidate passes, whatever it reads as (the paper's Eq. 8)"
        variants.append(
            ruled(
                "no intent check",
                changes,
                intent_check=False,
                exact_first=False,
                chain_check=False,
                pick_consensus=None,
            )
        )
    elif intent_checkable:
        changes = "only candidates that read as the demonstration's intent pass (`intent_check`)"
        variants.append(ruled("intent check", changes, intent_check=True))
    if rules.exact_first:
        changes = "a pick's candidates of the demonstrated item's class pass alike, the item itself not preferred"
        variants.append(ruled("no exact first", changes, exact_first=False))
    if rules.chain_check:
        changes = "a pick may go to a robot from which nobody can carry the item on to the delivery"
        variants.append(ruled("no chain check", changes, chain_check=False))
    if rules.pick_consensus is not None:
        changes = f"the same consensus of {rules.consensus} at a pick as at every other step"
        variants.append(ruled("one consensus at every step", changes, pick_consensus=None))
    if rules.min_passing > 1:
        changes = "a robot takes part with any number of passing candidates, one will do (the paper's rule)"
        variants.append(ruled("no minimum of passing candidates", changes, min_passing=1))
    if rules.allocation != BEST_V:
        changes = "each step goes to the robot of the best V over all learners' passing candidates (the paper's Eq. 11)"
        variants.append(ruled("best V over all learners", changes, allocation=BEST_V))
    if paper_loss_models:
        changes = "intention space trained with the paper's loss (Eqs. 2-5)"
        variants.append(variant("paper loss", changes, refs=paper_loss_models))
    if world.tracking_gain > 0:
        changes = (
            f"the chosen motions run open loop, not through the world's tracking driver (gain {world.tracking_gain:g})"
        )
        variants.append(variant("open-loop driver", changes, world=world.with_driver(0.0)))
    for factor in noise_factors:
        noisy = world.with_noise(sensor=world.sensor_noise * factor, actuator=world.actuator_noise * factor)
        variants.append(variant(f"noise x{factor:g}", f"sensor and actuator noise x{factor:g}", world=noisy))
    return variants


def run_team_ablations(
    world: World,
    build: BuildImitator,
    variants: Sequence[Variant],
    seeds: Sequence[int],
    scenarios: int = 30,
    world_seed: int = 0,
    candidates: int = 256,
    on_variant: Callable[[str], None] | None = None,
) -> list[AblationRow]:
    """One row per variant (`team_ablation_variants`), each the team protocol on the same scenarios with one imitator
    per seed."""
    learners = list(world.file.teams["learner"])
    rows = []
    cases: dict[int, list[TeamCase]] = {}  # by world: the variants that keep the reference's world share its cases
    for v in variants:
        imitators = {seed: build(seed, ref, v.mode, v.rules) for seed, ref in zip(seeds, v.refs, strict=True)}
        if id(v.world) not in cases:
            cases[id(v.world)] = team_cases(v.world, scenarios, world_seed)
        outcomes = run_team_protocol(v.world, imitators, scenarios, world_seed, candidates, cases=cases[id(v.world)])
        rows.append(_row(v.name, v.changes, outcomes, learners))
        if on_variant is not None:
            on_variant(v.name)
    return rows
