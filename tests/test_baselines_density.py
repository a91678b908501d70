"""Density baseline: translators learn cycle-consistent, distribution-matched maps; inference shapes and files."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from iail_data.errors import IailError
from iail_models.baselines.density import (
    DensityBaseline,
    DensityConfig,
    mmd2,
    posterior_means,
    train_density_baseline,
)
from iail_models.generator import Generator, GeneratorConfig
from iail_models.imitation.imitator import Demonstration


def _generator(robot: str, state_dim: int, action_dim: int, latent: int, seed: int) -> Generator:
    torch.manual_seed(seed)
    return Generator(
        GeneratorConfig(
            robot=robot, state_dim=state_dim, horizon=5, action_dim=action_dim, latent_dim=latent, width=32, layers=2
        )
    ).eval()


def _data(state_dim: int, action_dim: int, n: int, seed: int, shift: float):
    rng = np.random.default_rng(seed)
    return (
        rng.normal(size=(n, state_dim)).astype(np.float32),
        (shift + rng.normal(size=(n, 5, action_dim))).astype(np.float32),
    )


@pytest.fixture(scope="module")
def trained():
    demo, learner = _generator("demo", 3, 2, 4, 0), _generator("learner", 4, 3, 3, 1)
    demo_data, learner_data = _data(3, 2, 300, 0, 0.5), _data(4, 3, 300, 1, -0.5)
    cfg = DensityConfig(steps=200, batch_size=128, width=32, layers=2, seed=7)
    model = train_density_baseline(demo, learner, demo_data, learner_data, cfg)
    return demo, learner, demo_data, learner_data, cfg, model


def test_mmd_is_zero_for_equal_samples_and_grows_with_shift():
    x = torch.randn(64, 3, generator=torch.Generator().manual_seed(0))
    assert float(mmd2(x, x, (1.0,))) == pytest.approx(0.0, abs=1e-6)
    assert float(mmd2(x, x + 2.0, (1.0,))) > float(mmd2(x, x + 0.5, (1.0,))) > 0.0


def test_training_matches_distributions_and_cycles(trained):
    demo, learner, demo_data, learner_data, cfg, model = trained
    z_d, z_l = posterior_means(demo, *demo_data), posterior_means(learner, *learner_data)
    untrained = DensityBaseline(demo, learner, cfg)
    with torch.no_grad():
        before, after = untrained.loss(z_d, z_l), model.loss(z_d, z_l)
    assert float(after["match"]) < 0.5 * float(before["match"])
    assert float(after["cycle"]) < 0.5 * float(before["cycle"])
    assert all(not p.requires_grad for p in demo.parameters())  # the generators are left as trained


def test_act_uses_learner_decoder_at_learner_state(trained):
    demo, learner, demo_data, learner_data, _, model = trained
    out = model.act_batch(demo_data[0][:7], demo_data[1][:7], learner_data[0][:7])
    assert out.shape == (7, 5, 3)
    with torch.no_grad():
        z = model.forward_net(posterior_means(demo, demo_data[0][:7], demo_data[1][:7]))
        expected = learner.decode(learner.normalize(torch.as_tensor(learner_data[0][:7])), z)
    np.testing.assert_allclose(out, (expected * learner.action_std + learner.action_mean).numpy(), rtol=1e-6)
    one = model.act(Demonstration(robot="demo", state=demo_data[0][0], actions=demo_data[1][0]), learner_data[0][0])
    np.testing.assert_allclose(one, out[0], rtol=1e-5, atol=1e-6)
    with pytest.raises(IailError, match="demonstration is by"):
        model.act(Demonstration(robot="other", state=demo_data[0][0], actions=demo_data[1][0]), learner_data[0][0])


def test_same_seed_same_bytes_and_files_round_trip(trained, tmp_path):
    demo, learner, demo_data, learner_data, cfg, model = trained
    again = train_density_baseline(demo, learner, demo_data, learner_data, cfg)
    for a, b in zip(model.forward_net.state_dict().values(), again.forward_net.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    model.save(tmp_path / "density")
    loaded = DensityBaseline.load(tmp_path / "density", demo, learner)
    np.testing.assert_array_equal(
        loaded.act_batch(demo_data[0][:3], demo_data[1][:3], learner_data[0][:3]),
        model.act_batch(demo_data[0][:3], demo_data[1][:3], learner_data[0][:3]),
    )
    with pytest.raises(IailError, match="translates demo -> learner"):
        DensityBaseline.load(tmp_path / "density", learner, demo)


def test_reversed_swaps_roles(trained):
    demo, learner, demo_data, learner_data, _, model = trained
    back = model.reversed()
    assert back.robots == ("learner", "demo") and back.forward_net is model.reverse_net
    out = back.act_batch(learner_data[0][:4], learner_data[1][:4], demo_data[0][:4])
    assert out.shape == (4, 5, 2)
