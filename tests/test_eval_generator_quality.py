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

    def reconstruct(self, states, actions):
        return np.asarray(actions)


def test_expert_replay_reaches_the_ceiling_and_an_untrained_generator_does_not(tmp_path):
    world = load_world("team")
    generate_datasets(world, 10, 4, tmp_path, robots=["single_arm"])
    root = tmp_path / "single_arm"
    ceiling = generator_quality(ReplayExpert(root), root, world, samples_per_state=2, limit=None)
    assert ceiling.states == 10 and ceiling.samples_per_state == 2
    assert ceiling.expert_intent_rate == 1.0 and ceiling.expert_phase_rate == 1.0 and ceiling.task_rate == 1.0
    # The recorded actions replayed open loop: the arm's picks need no correction on the way, so all succeed; under
    # thirty times the world's actuator noise they no longer do.
    assert ceiling.replay_rate == 1.0 and ceiling.replay_noisy_rate == 1.0
    assert ceiling.posterior_rate == 1.0  # its "decode" is the recorded actions themselves
    shaken = generator_quality(ReplayExpert(root), root, world.with_noise(actuator=30.0), samples_per_state=1)
    assert shaken.replay_rate == 1.0 and shaken.replay_noisy_rate < 0.8

    spec = world.spec("single_arm")
    torch.manual_seed(0)
    untrained = Generator(
        GeneratorConfig("single_arm", spec.state_dim + spec.context_dim, spec.horizon, spec.action_dim, width=32)
    ).eval()
    poor = generator_quality(untrained, root, world, samples_per_state=4, limit=6)
    assert poor.states == 6 and poor.expert_intent_rate < 0.5
    assert poor.posterior_rate is not None and poor.posterior_rate < 0.5
    assert poor.prior == "N(0, I)" and ceiling.prior is None  # the replay has no prior to name


def test_a_dataset_without_stored_intents_is_refused(tmp_path):
    world = load_world("team")
    generate_datasets(world, 2, 4, tmp_path, robots=["cuboat"])
    root = tmp_path / "cuboat"
    jsonl = root / "meta" / "iail" / "episodes.jsonl"
    jsonl.write_text("")  # an ingested recording has no simulated intent per episode
    with pytest.raises(IailError, match="no stored intent"):
        generator_quality(ReplayExpert(root), root, world)


class HalfIdle(ReplayExpert):
    """Half the candidates stand still (achieve nothing), the other half replay the expert."""

    def sample(self, states, n, seed=None):
        replay = super().sample(states, n)
        replay[:, : n // 2] = 0.0
        return replay


class ActionBundle:
    """A stand-in intention bundle with a known geometry: a motion's embedding is its actions' direction (a fixed
    random projection), orthogonal to "unknown"; standing still embeds as "unknown" itself. `constant` embeds every
    motion alike, so V cannot tell candidates apart."""

    def __init__(self, robot, constant=False):
        self.robots = [robot]
        self.constant = constant
        self.dim = 8
        self.unknown = torch.zeros(self.dim)
        self.unknown[-1] = 1.0

    def unknown_encoding(self):
        return self.unknown

    def encode_motion(self, robot, states, actions):
        flat = torch.as_tensor(actions, dtype=torch.float32).flatten(1)
        if self.constant:
            return torch.nn.functional.normalize(torch.ones(flat.shape[0], self.dim), dim=1)
        proj = torch.randn(flat.shape[1], self.dim - 1, generator=torch.Generator().manual_seed(0))
        moving = torch.cat([flat @ proj, torch.zeros(flat.shape[0], 1)], dim=1)
        still = flat.abs().sum(1, keepdim=True) == 0
        return torch.where(still, self.unknown.expand_as(moving), torch.nn.functional.normalize(moving, dim=1))


def test_selection_by_v_against_the_oracle(tmp_path):
    world = load_world("team")
    generate_datasets(world, 8, 4, tmp_path, robots=["single_arm"])
    root = tmp_path / "single_arm"
    generator = HalfIdle(root)
    good = generator_quality(generator, root, world, samples_per_state=4, limit=None, bundle=ActionBundle("single_arm"))
    # The replayed half does what the expert did; standing still does nothing: the oracle always has a good one.
    assert good.oracle_rate == 1.0
    # The expert's replay is the demonstration itself (cosine 1, orthogonal to "unknown"): V picks it every time.
    assert good.chosen_rate == 1.0 and good.selection_auc == 1.0
    blind = generator_quality(
        generator, root, world, samples_per_state=4, limit=None, bundle=ActionBundle("single_arm", constant=True)
    )
    # Every V equal: the first candidate (standing still) is chosen, and V ranks nothing above anything.
    assert blind.oracle_rate == 1.0 and blind.chosen_rate == 0.0 and blind.selection_auc == 0.0
    plain = generator_quality(generator, root, world, samples_per_state=4, limit=None)
    assert plain.oracle_rate is None and plain.chosen_rate is None and plain.selection_auc is None
