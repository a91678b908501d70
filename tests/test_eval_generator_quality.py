"""The generators' check: candidates executed at held-out states of a simulated dataset, against the expert's intent."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from iail_data.errors import IailError
from iail_data.sim.generate import generate_datasets
from iail_data.sim.loader import load_world
from iail_data.trajectory import load_trajectories
from iail_models.evaluation.generator_quality import generator_quality
from iail_models.generator import Generator, GeneratorConfig


class ReplayExpert:
    """Offers the expert's own recorded actions as every candidate: the ceiling a generator can reach."""

    def __init__(self, root):
        traj = load_trajectories(root)
        self.by_state = {traj.states[i].tobytes(): traj.actions[i] for i in range(len(traj))}

    def sample(self, states, n, seed=None):
        return np.stack([np.repeat(self.by_state[s.tobytes()][None], n, axis=0) for s in states])


def test_expert_replay_reaches_the_ceiling_and_an_untrained_generator_does_not(tmp_path):
    world = load_world("team")
    generate_datasets(world, 10, 4, tmp_path, robots=["single_arm"])
    root = tmp_path / "single_arm"
    ceiling = generator_quality(ReplayExpert(root), root, world, samples_per_state=2, limit=None)
    assert ceiling.states == 10 and ceiling.samples_per_state == 2
    assert ceiling.expert_intent_rate == 1.0 and ceiling.expert_phase_rate == 1.0 and ceiling.task_rate == 1.0

    spec = world.spec("single_arm")
    torch.manual_seed(0)
    untrained = Generator(
        GeneratorConfig("single_arm", spec.state_dim + spec.context_dim, spec.horizon, spec.action_dim, width=32)
    ).eval()
    poor = generator_quality(untrained, root, world, samples_per_state=4, limit=6)
    assert poor.states == 6 and poor.expert_intent_rate < 0.5


def test_a_dataset_without_stored_intents_is_refused(tmp_path):
    world = load_world("team")
    generate_datasets(world, 2, 4, tmp_path, robots=["cuboat"])
    root = tmp_path / "cuboat"
    jsonl = root / "meta" / "iail" / "episodes.jsonl"
    jsonl.write_text("")  # an ingested recording has no simulated intent per episode
    with pytest.raises(IailError, match="no stored intent"):
        generator_quality(ReplayExpert(root), root, world)
