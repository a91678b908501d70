"""Ablations on the team world that answer the paper's open questions: which loss, which thresholds, how much noise.

Every variant runs the same team protocol (the same scenarios, demonstrations and seeds) and changes one thing
against the reference setting (our bundle as stored -- improved loss, calibrated thresholds -- in the world's own
noise): the paper's one fixed threshold pair for every robot; aligned thresholds calibrated on expert pairs instead of
on decisions (`decision_calibration`); a bundle trained with the paper's loss (Eqs. 2-5),
when one is given; and the world's sensor and actuator noise scaled by each factor.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

from iail_data.sim.world import World
from iail_models.evaluation.protocols import run_team_protocol
from iail_models.evaluation.team_metrics import team_tables
from iail_models.imitation.imitator import Imitator

# (reference, threshold mode) -> that seed's imitator; the runner builds them from the registry.
BuildImitator = Callable[[int, str, str], Imitator]  # (training seed, bundle reference, threshold mode)
DEFAULT_NOISE_FACTORS = (0.0, 2.0)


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
    on_variant: Callable[[str], None] | None = None,
) -> list[AblationRow]:
    """One row per variant, the reference first; `models` and `paper_loss_models` hold one reference per seed."""
    learners = list(world.file.teams["learner"])

    def protocol(refs: Sequence[str], mode: str, in_world: World):
        imitators = {seed: build(seed, ref, mode) for seed, ref in zip(seeds, refs, strict=True)}
        return run_team_protocol(in_world, imitators, scenarios, world_seed, candidates)

    variants: list[tuple[str, str, Sequence[str], str, World]] = [
        (
            "reference",
            "our bundle as stored (improved loss, calibrated thresholds), default noise",
            models,
            "stored",
            world,
        ),
        ("fixed thresholds", "the paper's one fixed threshold pair for every robot", models, "fixed", world),
        (
            "pair-calibrated thresholds",
            "aligned thresholds calibrated on expert pairs, not on decisions (where the bundle has both)",
            models,
            "pairs",
            world,
        ),
    ]
    if paper_loss_models:
        variants.append(
            (
                "paper loss",
                "intention space trained with the paper's loss (Eqs. 2-5)",
                paper_loss_models,
                "stored",
                world,
            )
        )
    for factor in noise_factors:
        noisy = world.with_noise(sensor=world.sensor_noise * factor, actuator=world.actuator_noise * factor)
        variants.append((f"noise x{factor:g}", f"sensor and actuator noise x{factor:g}", models, "stored", noisy))
    rows = []
    for name, changes, refs, mode, in_world in variants:
        rows.append(_row(name, changes, protocol(refs, mode, in_world), learners))
        if on_variant is not None:
            on_variant(name)
    return rows
