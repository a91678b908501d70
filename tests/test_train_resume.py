"""An interrupted run resumed from its checkpoint ends exactly where the uninterrupted run with the same seed ends."""

from __future__ import annotations

import pytest
import torch

from iail_data.trajectory import load_trajectories
from iail_models.data import build_corpus, load_labelled_dataset
from iail_models.training.checkpoint import CheckpointError
from iail_models.training.generator_training import GeneratorTrainConfig, train_generator
from iail_models.training.intention_training import IntentionTrainConfig, train_intention
from iail_models.training.schedule import LR_FLOOR, learning_rate_schedule
from tests.goal_datasets import write_goal_dataset


@pytest.fixture(scope="module")
def roots(tmp_path_factory):
    torch.set_num_threads(1)
    tmp = tmp_path_factory.mktemp("resume")
    boat = write_goal_dataset(tmp / "boat", "cuboat", 8, seed=0)
    return boat, write_goal_dataset(tmp / "diablo", "diablo", 8, seed=1)


def _same_weights(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


@pytest.mark.parametrize("lr_schedule", ["constant", "cosine"])
def test_generator_resume_equals_uninterrupted(roots, tmp_path, lr_schedule):
    traj = load_trajectories(roots[0])
    # The cosine run also checks that the learning-rate schedule resumes where it stopped, not from its start.
    cfg = GeneratorTrainConfig(steps=60, batch_size=24, checkpoint_every=20, seed=3, lr_schedule=lr_schedule)
    full = train_generator(traj, cfg, checkpoint_dir=tmp_path / "full")
    part = train_generator(traj, cfg, checkpoint_dir=tmp_path / "cut", stop_after=47)  # killed after step 47
    assert part.steps_done == 47 and sorted(p.name for p in (tmp_path / "cut").iterdir())[-1] == "step-00000040.pt"
    rest = train_generator(traj, cfg, checkpoint_dir=tmp_path / "cut", resume=True)  # continues from step 40
    assert rest.steps_done == 60 and len(rest.losses) == 20
    assert _same_weights(full.model, rest.model)
    assert full.losses == part.losses[:40] + rest.losses
    assert full.final_metrics == rest.final_metrics

    other = GeneratorTrainConfig(steps=60, batch_size=24, checkpoint_every=20, seed=4, lr_schedule=lr_schedule)
    with pytest.raises(CheckpointError, match="seed=3"):
        train_generator(traj, other, checkpoint_dir=tmp_path / "cut", resume=True)


def test_cosine_schedule_anneals_to_its_floor_and_bad_names_are_refused():
    net = torch.nn.Linear(2, 1)
    cfg = GeneratorTrainConfig(steps=10, lr=0.5, lr_schedule="cosine")
    optimizer = torch.optim.SGD(net.parameters(), lr=cfg.lr)
    schedule = learning_rate_schedule(optimizer, cfg.lr_schedule, cfg.steps)
    rates = []
    for _ in range(cfg.steps):
        rates.append(optimizer.param_groups[0]["lr"])
        optimizer.step()
        schedule.step()
    assert rates[0] == 0.5 and all(a > b for a, b in zip(rates, rates[1:], strict=False))
    assert optimizer.param_groups[0]["lr"] == pytest.approx(LR_FLOOR * 0.5)
    with pytest.raises(ValueError, match="lr_schedule must be one of .*'linear'"):
        GeneratorTrainConfig(lr_schedule="linear")


@pytest.mark.parametrize(("lr_schedule", "ema_decay"), [("constant", 0.0), ("cosine", 0.0), ("constant", 0.9)])
def test_intention_resume_equals_uninterrupted(roots, tmp_path, lr_schedule, ema_decay):
    # With a moving average of the weights, the average itself must resume from the checkpoint, not restart.
    corpus = build_corpus([load_labelled_dataset(r) for r in roots], holdout_fraction=0.25, seed=0)
    cfg = IntentionTrainConfig(steps=40, batch_size=32, checkpoint_every=10, seed=5, lr_schedule=lr_schedule,
                               ema_decay=ema_decay)  # fmt: skip
    full = train_intention(corpus, cfg, checkpoint_dir=tmp_path / "full")
    train_intention(corpus, cfg, checkpoint_dir=tmp_path / "cut", stop_after=25)
    rest = train_intention(corpus, cfg, checkpoint_dir=tmp_path / "cut", resume=True)
    assert _same_weights(full.model, rest.model)
    assert full.losses[20:] == rest.losses
    assert full.final_metrics == rest.final_metrics


def test_intention_training_ends_on_the_moving_average_of_its_weights(roots):
    """The average leaves the training itself alone (the same losses) and ends on e_t = d e_(t-1) + (1 - d) w_t over
    each step's weights w_t, from the initial weights e_0 = w_0; the w_t here from plain runs stopped after t steps."""
    corpus = build_corpus([load_labelled_dataset(r) for r in roots], holdout_fraction=0.25, seed=0)
    decay, steps = 0.6, 5
    averaged = train_intention(corpus, IntentionTrainConfig(steps=steps, batch_size=32, seed=5, ema_decay=decay))
    plain_cfg = IntentionTrainConfig(steps=steps, batch_size=32, seed=5)
    plain = train_intention(corpus, plain_cfg)
    assert averaged.losses == plain.losses
    weights = [train_intention(corpus, plain_cfg, stop_after=t).model for t in range(steps)] + [plain.model]
    trained = [name for name, p in plain.model.named_parameters() if p.requires_grad]
    expected = {name: weights[0].get_parameter(name).detach().clone() for name in trained}
    for w in weights[1:]:
        for name in trained:
            expected[name] = decay * expected[name] + (1 - decay) * w.get_parameter(name).detach()
    for name in trained:
        torch.testing.assert_close(averaged.model.get_parameter(name).detach(), expected[name], rtol=1e-5, atol=1e-6)
    assert not all(torch.equal(averaged.model.get_parameter(n), plain.model.get_parameter(n)) for n in trained)
    with pytest.raises(ValueError, match=r"ema_decay must be in \[0, 1\), got 1.0"):
        IntentionTrainConfig(ema_decay=1.0)
