"""The learned one-step dynamics and the motion encoder that reads its rollouts, on the simulated team world."""

from __future__ import annotations

from dataclasses import asdict

import numpy as np
import pytest
import torch

from iail_data.sim.generate import generate_datasets
from iail_data.sim.loader import load_world
from iail_data.trajectory import load_trajectories
from iail_models.angle_features import state_angle_columns
from iail_models.data import build_corpus, load_labelled_dataset
from iail_models.dynamics import DynamicsConfig, angle_columns, fit_forward_model, pose_columns, turned
from iail_models.motion_encoder import MotionEncoderConfig
from iail_models.training.intention_training import IntentionTrainConfig, train_intention


@pytest.fixture(scope="module")
def diablo(tmp_path_factory):
    """Recorded Diablo episodes: 120 to learn from, 20 held out."""
    root = tmp_path_factory.mktemp("dyn")
    world = load_world("team")
    generate_datasets(world, 120, 0, root / "train", robots=["diablo"])
    generate_datasets(world, 20, 1, root / "heldout", robots=["diablo"])
    return load_trajectories(root / "train" / "diablo"), load_trajectories(root / "heldout" / "diablo")


def test_angle_columns_are_found_by_a_wrap_or_by_covering_the_circle():
    rng = np.random.default_rng(0)
    e, t = 50, 10
    heading = np.repeat(rng.uniform(-np.pi, np.pi, (e, 1)), t, axis=1)  # starts anywhere, never crosses +-pi
    joint = np.linspace(-2.0, 2.0, e)[:, None] + rng.normal(0, 0.05, (e, t))  # inside [-pi, pi], not a whole turn
    wrapped = np.tile(np.array([3.0, -3.16] * (t // 2)), (e, 1))  # jumps across +-pi (and a noisy frame past it)
    distance = rng.uniform(-4.0, 4.0, (e, t))  # covers the circle's range and more: not an angle
    # A position sweeping from near 0 to goals at +-3.1 m: as dense across [-pi, pi] as a heading, but it starts
    # near 0 and never jumps, so not an angle either.
    sweep = np.linspace(0.0, 1.0, t)[None, :] * rng.choice([-3.1, 3.1], (e, 1)) + rng.uniform(-0.5, 0.5, (e, 1))
    states = np.stack([heading, joint, wrapped, distance, np.clip(sweep, -3.14, 3.14)], axis=-1)
    assert angle_columns(states) == (0, 2)
    # In a state (body, then context) a perceived position spread as evenly over [-pi, pi] passes the circle test
    # on start values alone; once the body's frames say where the body ends, only body columns can be angles.
    start = np.stack([heading[:, 0], joint[:, 0], np.linspace(-3.1, 3.1, e)], axis=-1)  # 2 body columns + 1 context
    assert angle_columns(start[:, None, :]) == (0, 2)
    assert state_angle_columns(start, np.stack([heading, joint], axis=-1)) == (0,)


def test_dynamics_predicts_held_out_episodes_from_their_commands(diablo):
    train, held = diablo
    assert train.state_frames.shape == (len(train), train.horizon, 5)  # x, y, theta, height, basket load
    np.testing.assert_array_equal(train.state_frames[:, 0], train.states[:, :5])
    assert angle_columns(train.state_frames) == (2,)  # the heading wraps at +-pi; nothing else does
    model, report = fit_forward_model(train.state_frames, train.actions, DynamicsConfig(5, 3, (2,), steps=1500))
    assert report.transitions == len(train) * (train.horizon - 1)
    with torch.no_grad():
        predicted = model.rollout(torch.as_tensor(held.state_frames[:, 0]), torch.as_tensor(held.actions))
    assert predicted.shape == (len(held), held.horizon + 1, 5)
    # Frame t + 1 predicted from the start and the commands alone, compared where recorded (frames 1 .. H - 1).
    error = np.abs(predicted[:, 1 : held.horizon].numpy() - held.state_frames[:, 1:])
    error[..., 2] = np.abs((error[..., 2] + np.pi) % (2 * np.pi) - np.pi)
    spread = held.state_frames[:, 1:].reshape(-1, 5).std(0)
    final = error[:, -1].mean(0)
    assert final[0] < 0.2 * spread[0] and final[1] < 0.2 * spread[1], (final, spread)
    with pytest.raises(ValueError, match="want states"):
        fit_forward_model(train.state_frames[:, :1], train.actions[:, :1])


def test_intention_training_with_rollout_features(diablo, tmp_path):
    train, _ = diablo
    corpus = build_corpus([load_labelled_dataset(train.root)], holdout_fraction=0.1, seed=0)
    run = train_intention(corpus, IntentionTrainConfig(steps=30, batch_size=64, rollout=True, dynamics_steps=200))
    enc = run.model.stack.encoder("diablo")
    assert enc.config.dynamics is not None and enc.config.dynamics.angles == (2,)
    assert enc.config.angles == (2,)  # the start state's heading is read as sin and cos as well
    # state and its heading's sin/cos, H actions, H predicted states (heading as sin and cos: 6 features each)
    h = train.horizon
    assert enc.config.input_dim == enc.config.state_dim + 2 + h * 3 + h * 6
    states, actions = torch.as_tensor(train.states[:8]), torch.as_tensor(train.actions[:8])
    # The stack used in training and the encoder it hands back compute the same embeddings.
    stacked = run.model.stack(
        run.model.stack.normalized_inputs("diablo", states, actions), torch.zeros(8, dtype=torch.long)
    )
    torch.testing.assert_close(stacked.detach(), enc.encode(states, actions), rtol=1e-5, atol=1e-5)
    # The rollout matters: other commands from the same start give other rollout features.
    assert not torch.allclose(enc.inputs(states, actions), enc.inputs(states, actions.flip(1)))
    # The config survives a round trip through the dict a bundle stores.
    assert MotionEncoderConfig.from_dict(asdict(enc.config)) == enc.config


def test_generators_read_the_heading_as_sin_and_cos(diablo, tmp_path):
    from iail_models.generator import Generator
    from iail_models.training.generator_training import GeneratorTrainConfig, train_generator

    train, _ = diablo
    run = train_generator(train, GeneratorTrainConfig(steps=20, batch_size=32))
    gen = run.model
    assert gen.config.angles == (2,)  # theta; x, y and the context are not angles
    assert gen.decoder[0].in_features == train.state_dim + 2 + gen.config.latent_dim
    # Headings a whole turn apart differ only in the raw (normalised) input; sin and cos agree.
    s_n = gen.normalize(torch.as_tensor(train.states[:4]))
    turned = s_n.clone()
    turned[:, 2] += 2 * np.pi / gen.state_std[2]
    features, turned_features = gen.state_features(s_n), gen.state_features(turned)
    torch.testing.assert_close(features[:, -2:], turned_features[:, -2:], rtol=1e-4, atol=1e-4)
    assert not torch.allclose(features[:, 2], turned_features[:, 2])
    # The angles travel with the model file; without them the network would not even load.
    loaded = Generator.load(gen.save(tmp_path / "gen"))
    assert loaded.config.angles == (2,)
    torch.testing.assert_close(
        loaded.reconstruct(train.states[:4], train.actions[:4]), gen.reconstruct(train.states[:4], train.actions[:4])
    )
    plain = train_generator(train, GeneratorTrainConfig(steps=1, batch_size=32, angle_features=False)).model
    assert plain.config.angles == () and plain.decoder[0].in_features == train.state_dim + plain.config.latent_dim


def test_a_bundle_with_rollout_encoders_saves_and_loads(diablo, tmp_path):
    from iail_models.bundle import IntentionBundle
    from iail_models.training.runs import bundle_from_run

    train, _ = diablo
    corpus = build_corpus([load_labelled_dataset(train.root)], holdout_fraction=0.1, seed=0)
    config = IntentionTrainConfig(
        steps=5, batch_size=32, rollout=True, dynamics_steps=50, dynamics_body_frame=True, dynamics_lr_schedule="cosine"
    )
    run = train_intention(corpus, config)
    bundle = bundle_from_run(run.model, corpus.vocabulary, config)
    loaded = IntentionBundle.load(bundle.save(tmp_path / "bundle"))
    states, actions = torch.as_tensor(train.states[:4]), torch.as_tensor(train.actions[:4])
    assert loaded.encoder("diablo").dynamics is not None
    # Diablo's x, y and theta: its base's increments were learned in its own frame, and the file says so.
    assert loaded.encoder("diablo").config.dynamics.pose == (0, 1, 2)
    assert loaded.encoder("diablo").config.dynamics.lr_schedule == "cosine"
    torch.testing.assert_close(
        loaded.encode_motion("diablo", states, actions), bundle.encode_motion("diablo", states, actions)
    )


@pytest.mark.parametrize("pose", [(), (0, 1, 2)], ids=["world-frame", "body-frame"])
def test_the_folded_rollout_is_the_step_by_step_one(diablo, pose):
    train, _ = diablo
    config = DynamicsConfig(5, 3, (2,), pose=pose, steps=100)
    model, _ = fit_forward_model(train.state_frames[:40], train.actions[:40], config)
    start, actions = torch.as_tensor(train.states[:6, :5]), torch.as_tensor(train.actions[:6])
    states = [start]
    for t in range(actions.shape[1]):
        states.append(model.step(states[-1], actions[:, t]))
    torch.testing.assert_close(model.rollout(start, actions), torch.stack(states, 1), rtol=1e-4, atol=1e-4)


def test_a_mobile_base_learns_its_increments_in_its_own_frame(diablo):
    """With `pose` the (x, y) increments are learned in the body frame at the step's heading and turned back into the
    world's; a unicycle's step then no longer depends on where it heads."""
    train, held = diablo
    names = list(train.state_names)[:5]
    assert names[:3] == ["x", "y", "theta"] and pose_columns(names, (2,)) == (0, 1, 2)
    assert pose_columns(names, ()) == ()  # a heading that is not an angle column is no heading
    assert pose_columns(["x", "y", "z", "yaw"], (3,)) == ()  # a drone's commands are in the world frame
    assert pose_columns(["x", "y", "heading"], (2,)) == (0, 1, 2)  # the boat's
    # Into the body frame and back is the identity; the other columns are left alone.
    increment, theta = torch.randn(7, 5), torch.rand(7) * 6 - 3
    body = turned(increment, (0, 1, 2), theta, sign=-1.0)
    torch.testing.assert_close(turned(body, (0, 1, 2), theta), increment)
    torch.testing.assert_close(body[:, 2:], increment[:, 2:])
    # Heading straight along +y, a step of +y in the world is a step forward (+x) in the body frame.
    step = turned(torch.tensor([[0.0, 0.1, 0.0]]), (0, 1, 2), torch.tensor([np.pi / 2]), sign=-1.0)
    torch.testing.assert_close(step, torch.tensor([[0.1, 0.0, 0.0]]), atol=1e-6, rtol=0)

    config = DynamicsConfig(5, 3, (2,), pose=(0, 1, 2), steps=1500, lr_schedule="cosine")
    model, _ = fit_forward_model(train.state_frames, train.actions, config)
    with torch.no_grad():
        predicted = model.rollout(torch.as_tensor(held.state_frames[:, 0]), torch.as_tensor(held.actions))
    error = np.abs(predicted[:, held.horizon - 1].numpy() - held.state_frames[:, -1])
    spread = held.state_frames[:, 1:].reshape(-1, 5).std(0)
    assert error[:, 0].mean() < 0.2 * spread[0] and error[:, 1].mean() < 0.2 * spread[1], (error.mean(0), spread)
    # The config travels with a bundle; one stored before the body frame existed loads as the world frame.
    assert DynamicsConfig.from_dict(config.to_dict()) == config
    old = {k: v for k, v in config.to_dict().items() if k not in ("pose", "lr_schedule")}
    assert DynamicsConfig.from_dict(old) == DynamicsConfig(5, 3, (2,), steps=1500)
    with pytest.raises(ValueError, match="pose must be .x, y, theta. columns with theta an angle"):
        DynamicsConfig(5, 3, (), pose=(0, 1, 2))
    with pytest.raises(ValueError, match="lr_schedule must be one of constant, cosine, got 'linear'"):
        DynamicsConfig(5, 3, (2,), lr_schedule="linear")
