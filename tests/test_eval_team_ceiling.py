"""The team task's expert-plan ceiling: the experts' own motions, planned without noise, executed under it."""

from __future__ import annotations

import pytest

from iail_data.errors import IailError
from iail_data.sim.loader import load_world
from iail_data.sim.scenarios import learner_chain, sample_scenarios
from iail_models.evaluation.team_ceiling import expert_plan_ceiling

SCENARIOS = 8


@pytest.fixture(scope="module")
def world():
    return load_world("team")


def _feasible(world) -> list:
    return [learner_chain(world, s) for s in sample_scenarios(world, SCENARIOS, 0)]


def test_without_actuator_noise_every_chain_that_delivers_succeeds_and_no_step_is_lost(world):
    chains = [c for c in _feasible(world) if c]
    quiet = expert_plan_ceiling(world.with_noise(actuator=0.0), SCENARIOS, 0, runs_per_scenario=1)
    assert quiet.runs == len(chains) > 0
    assert quiet.lost_steps == {}
    # A chain the learners' experts can finish ends in a delivery; one that cannot (the item out of every learner's
    # reach after monitoring) is feasible for the scenario but not for them, and counts as lost.
    assert quiet.succeeded == sum(c[-1].phase == "delivery" for c in chains)


def test_execution_noise_loses_steps_and_the_counts_add_up(world):
    quiet = expert_plan_ceiling(world.with_noise(actuator=0.0), SCENARIOS, 0, runs_per_scenario=2)
    # The world's tracking driver withstands four times its noise in these scenarios; eight times it does not.
    noisy = expert_plan_ceiling(world.with_noise(actuator=8.0), SCENARIOS, 0, runs_per_scenario=2)
    assert noisy.runs == quiet.runs and noisy.runs_per_scenario == 2
    assert noisy.succeeded < quiet.succeeded and noisy.rate == noisy.succeeded / noisy.runs
    assert sum(noisy.lost_steps.values()) >= quiet.succeeded - noisy.succeeded  # each lost run lost some step
    assert all(" by " in step for step in noisy.lost_steps)
    # Seeded by scenario and run: the same call gives the same ceiling.
    assert expert_plan_ceiling(world.with_noise(actuator=8.0), SCENARIOS, 0, runs_per_scenario=2) == noisy


def test_a_bad_number_of_runs_is_one_clear_line(world):
    with pytest.raises(IailError, match="runs per scenario must be >= 1"):
        expert_plan_ceiling(world, SCENARIOS, 0, runs_per_scenario=0)
