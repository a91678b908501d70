"""Ablations on the team world that answer the paper's open questions: which loss, which thresholds, how much noise.

Every variant runs the same team protocol (the same scenarios, demonstrations and seeds) and changes one thing
against the reference setting (our bundle as stored -- improved loss, calibrated thresholds -- in the world's own
noise): the paper's one fixed threshold pair for every robot; aligned thresholds calibrated on expert pairs instead of
on decisions (`decision_calibration`); the other way to choose the executed motion (the argmax of Eq. 10 when the
reference executes a consensus, a consensus of CONSENSUS_ABLATION candidates when it takes the argmax:
`iail_models.imitation.consensus`); a bundle trained with the paper's loss (Eqs. 2-5), when one is given; and the
world's sensor and actuator noise scaled by each factor.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

from iail_data.sim.world import World
from iail_models.evaluation.protocols import run_team_protocol
from iail_models.evaluation.team_metrics import team_tables
from iail_models.imitation.consensus import PAPER
from iail_models.imitation.imitator import Imitator

# (training seed, bundle reference, threshold mode, consensus) -> that seed's imitator; the runner builds them from
# the registry.
BuildImitator = Callable[[int, str, str, int], Imitator]
DEFAULT_NOISE_FACTORS = (0.0, 2.0)
CONSENSUS_ABLATION = 4  # candidates averaged by the consensus variant when the reference takes the argmax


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
    on_variant: Callable[[str], None] | None = None,
) -> list[AblationRow]:
    """One row per variant, the reference first; `models` and `paper_loss_models` hold one reference per seed.
    `consensus` is the reference's choice of the executed motion (`iail_models.imitation.consensus`)."""
    learners = list(world.file.teams["learner"])

    def protocol(refs: Sequence[str], mode: str, in_world: World, chosen_by: int = consensus):
        imitators = {seed: build(seed, ref, mode, chosen_by) for seed, ref in zip(seeds, refs, strict=True)}
        return run_team_protocol(in_world, imitators, scenarios, world_seed, candidates)

    executes = "the best candidate" if consensus == PAPER else f"the mean of the best {consensus} candidates"
    variants: list[tuple[str, str, Sequence[str], str, World, int]] = [
        (
            "reference",
            f"our bundle as stored (improved loss, calibrated thresholds), default noise, executing {executes}",
            models,
            "stored",
            world,
            consensus,
        ),
        ("fixed thresholds", "the paper's one fixed threshold pair for every robot", models, "fixed", world, consensus),
        (
            "pair-calibrated thresholds",
            "aligned thresholds calibrated on expert pairs, not on decisions (where the bundle has both)",
            models,
            "pairs",
            world,
            consensus,
        ),
    ]
    if consensus == PAPER:
        other = (
            f"consensus of {CONSENSUS_ABLATION}",
            f"the chosen robot executes the mean of its {CONSENSUS_ABLATION} best passing candidates",
            CONSENSUS_ABLATION,
        )
    else:
        other = ("argmax", "the chosen robot executes its best candidate alone (the paper's Eq. 10)", PAPER)
    variants.append((other[0], other[1], models, "stored", world, other[2]))
    if paper_loss_models:
        variants.append(
            (
                "paper loss",
                "intention space trained with the paper's loss (Eqs. 2-5)",
                paper_loss_models,
                "stored",
                world,
                consensus,
            )
        )
    for factor in noise_factors:
        noisy = world.with_noise(sensor=world.sensor_noise * factor, actuator=world.actuator_noise * factor)
        changes = f"sensor and actuator noise x{factor:g}"
        variants.append((f"noise x{factor:g}", changes, models, "stored", noisy, consensus))
    rows = []
    for name, changes, refs, mode, in_world, chosen_by in variants:
        rows.append(_row(name, changes, protocol(refs, mode, in_world, chosen_by), learners))
        if on_variant is not None:
            on_variant(name)
    return rows
