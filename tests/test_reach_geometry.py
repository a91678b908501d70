"""Where a motion's effectors pass the perceived items (`iail_models.reach_geometry`), on recorded team-world runs."""

from __future__ import annotations

import math
from dataclasses import asdict, replace

import numpy as np
import pytest
import torch

from iail_data.robot_spec import get_robot_spec
from iail_data.sim.generate import generate_datasets
from iail_data.sim.loader import load_world
from iail_data.sim.team_world import GRASP_RADIUS
from iail_data.trajectory import load_trajectories
from iail_models.data import TrainingDataError, build_corpus, load_labelled_dataset
from iail_models.motion_encoder import MotionEncoderConfig
from iail_models.reach_geometry import ABSENT, ReachGeometry, holding_columns, reach_geometry_of
from iail_models.training.intention_training import IntentionTrainConfig, train_intention


def _names(robot: str) -> list[str]:
    spec = get_robot_spec(robot)
    return list(spec.state.names) + spec.context_names


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Recorded expert episodes of the team world's two hand-carrying pickers: Pepper drives and reaches, Single-Arm
    is bolted to its table; their cameras sit 1.2 and 1.3 m up."""
    root = tmp_path_factory.mktemp("reach")
    generate_datasets(load_world("team"), 80, 0, root, robots=["pepper", "single_arm"])
    return {r: load_trajectories(root / r) for r in ("pepper", "single_arm")}


def _tensors(t):
    return torch.as_tensor(t.states, dtype=torch.float32), torch.as_tensor(t.state_frames, dtype=torch.float32)


def _grasp_distances(geometry: ReachGeometry, t) -> torch.Tensor:
    """Each recorded grasp's distance from the effector to the nearest perceived item, the frame it closed."""
    states, frames = _tensors(t)
    holding = holding_columns(list(t.state_names), frames.shape[2])[0]
    held = frames[:, :, holding] > 0.5
    rows, steps = torch.nonzero(held[:, 1:] & ~held[:, :-1], as_tuple=True)
    return geometry.distances(states, frames)[rows, steps + 1, 0].min(dim=-1).values


def test_the_state_names_say_where_effectors_base_and_items_are():
    pepper = reach_geometry_of(_names("pepper"), 8)
    assert pepper == ReachGeometry(effectors=((3, 4, 5),), items=(8, 3, 10), pose=(0, 1, 2))
    assert pepper.width == 3 and pepper.body_columns == 6
    assert reach_geometry_of(_names("single_arm"), 5) == ReachGeometry(((0, 1, 2),), (5, 3, 10))
    dual = reach_geometry_of(_names("dual_arm"), 10)
    assert dual.effectors == ((0, 1, 2), (5, 6, 7)) and dual.pose == () and dual.width == 2 * 6
    assert holding_columns(_names("dual_arm"), 10) == [4, 9] and holding_columns(_names("pepper"), 8) == [7]
    # No effector (a basket robot) or no item block (a drone), or joints rather than a hand's place (a UR5): none.
    assert reach_geometry_of(_names("diablo"), 5) is None
    assert reach_geometry_of(_names("tello"), 4) is None
    assert reach_geometry_of(_names("ur5_left"), 7) is None
    with pytest.raises(ValueError, match="effector 'ee' has no holding column"):
        holding_columns(["ee_x", "ee_y", "ee_z", "grip"], 4)


def test_the_camera_fit_finds_each_cameras_height_and_puts_every_grasp_at_its_item(recorded):
    for robot, height in (("pepper", 1.2), ("single_arm", 1.3)):
        t = recorded[robot]
        states, frames = _tensors(t)
        plain = reach_geometry_of(list(t.state_names), frames.shape[2])
        # Unfitted, the items are where the camera sees them, a camera's height below the hand's frame.
        assert float(_grasp_distances(plain, t).median()) == pytest.approx(height, abs=0.05)
        fitted, residual = plain.calibrated(states, frames, holding_columns(list(t.state_names), frames.shape[2]))
        a, b = np.array(fitted.camera[:9]).reshape(3, 3), np.array(fitted.camera[9:])
        np.testing.assert_allclose(a, np.eye(3), atol=0.03)
        np.testing.assert_allclose(b, [0.0, 0.0, height], atol=0.02)
        # A grasp closes within GRASP_RADIUS of the item's centre; the camera's noise adds about a centimetre.
        grasps = _grasp_distances(fitted, t)
        assert len(grasps) >= 25, robot  # of 80 episodes, a third to a half of them picks
        assert residual < 0.03 and float(grasps.max()) < GRASP_RADIUS + 0.02, (robot, residual, float(grasps.max()))


def test_the_camera_fit_undoes_a_turned_and_scaled_camera(recorded):
    """A camera turned by 0.6 rad and scaling by 1.1 (as the picking world's left UR5's): the fit is its inverse.

    Each episode shows only the item its hand comes nearest. On a full table (the same items at the same places in
    every episode) a turned camera cannot be told from a reordering of the places; a shifted one can, which is what
    the team world's cameras are (the test above)."""
    t = recorded["single_arm"]
    states, frames = _tensors(t)
    geometry = reach_geometry_of(list(t.state_names), frames.shape[2])
    first, slots, width = geometry.items
    shifted = replace(geometry, camera=(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.3))
    nearest = shifted.distances(states, frames)[:, :, 0].amin(dim=1).argmin(dim=1)  # (N,): the slot each reaches
    block = states[:, first : first + slots * width].reshape(-1, slots, width).clone()
    block = block * (torch.arange(slots)[None, :] == nearest[:, None])[..., None]
    yaw, scale = 0.6, 1.1
    c, s = math.cos(yaw), math.sin(yaw)
    x, y = block[..., 0].clone(), block[..., 1].clone()
    block[..., 0] = scale * (c * x + s * y)
    block[..., 1] = scale * (-s * x + c * y)
    block[..., 2] = scale * block[..., 2]
    turned = states.clone()
    turned[:, first : first + slots * width] = block.reshape(len(states), -1)
    fitted, residual = geometry.calibrated(turned, frames, holding_columns(list(t.state_names), frames.shape[2]))
    a = np.array(fitted.camera[:9]).reshape(3, 3)
    assert math.atan2(a[1, 0], a[0, 0]) == pytest.approx(yaw, abs=0.02)
    assert np.hypot(a[0, 0], a[1, 0]) == pytest.approx(1 / scale, abs=0.02)
    assert residual < 0.03


def test_distances_follow_a_driving_base_and_ignore_empty_slots():
    """Pepper's hand held at (0.5, 0, 1) in its body frame while the base drives 1 m ahead and turns a quarter:
    the hand moves through the start frame as the rotation says."""
    geometry = ReachGeometry(((3, 4, 5),), (8, 3, 10), (0, 1, 2))
    state = torch.zeros(1, 38)
    state[0, [0, 1, 2, 3, 4, 5]] = torch.tensor([2.0, 3.0, math.pi / 2, 0.5, 0.0, 1.0])
    state[0, 8:11] = torch.tensor([0.5, 1.0, 1.0])  # slot 0: 1 m to the left of the hand's start, in the body frame
    state[0, 17] = 1.0  # present; slots 1 and 2 stay empty
    future = state[:, :8].repeat(2, 1)[None].clone()  # (1, 2, 8)
    future[0, 1, 1] = 4.0  # the base 1 m ahead along +y in the world, which is the start frame's +x
    future[0, 1, 2] = math.pi  # and turned a further quarter: the hand now points along the start frame's +y
    d = geometry.distances(state, future)
    assert d.shape == (1, 2, 1, 3)
    # Step 0: hand at (0.5, 0, 1), item at (0.5, 1, 1). Step 1: base at (1, 0), hand at (1, 0.5, 1).
    torch.testing.assert_close(d[0, :, 0, 0], torch.tensor([1.0, math.hypot(0.5, 0.5)]))
    assert torch.all(d[0, :, 0, 1:] == ABSENT)
    features = geometry.features(state, future)
    assert features.shape == (1, 2 * 3) and torch.all(features[0, [1, 2, 4, 5]] > 1.4)


def test_intention_training_reads_the_reach_and_saves_it(recorded, tmp_path):
    from iail_models.bundle import IntentionBundle
    from iail_models.training.runs import bundle_from_run

    t = recorded["pepper"]
    corpus = build_corpus([load_labelled_dataset(t.root)], holdout_fraction=0.1, seed=0)
    config = IntentionTrainConfig(steps=20, batch_size=64, rollout=True, dynamics_steps=200, reach_features=True)
    run = train_intention(corpus, config)
    enc = run.model.stack.encoder("pepper")
    reach = enc.config.reach
    assert reach is not None and reach.camera[-1] == pytest.approx(1.2, abs=0.03)
    h = t.horizon
    assert enc.config.rollout_dim == h * (enc.config.dynamics.feature_dim + 3)
    states, actions = torch.as_tensor(t.states[:8]), torch.as_tensor(t.actions[:8])
    stacked = run.model.stack(
        run.model.stack.normalized_inputs("pepper", states, actions), torch.zeros(8, dtype=torch.long)
    )
    torch.testing.assert_close(stacked.detach(), enc.encode(states, actions), rtol=1e-5, atol=1e-5)
    # The same commands with the items elsewhere: only the reach features (and the state itself) change.
    moved = states.clone()
    moved[:, reach.items[0]] += 0.3
    x, y = enc.inputs(states, actions), enc.inputs(moved, actions)
    tail, rollout = h * 3, slice(-h * 3 - h * enc.config.dynamics.feature_dim, -h * 3)
    assert not torch.allclose(x[:, -tail:], y[:, -tail:])
    torch.testing.assert_close(x[:, rollout], y[:, rollout])
    assert MotionEncoderConfig.from_dict(asdict(enc.config)) == enc.config
    bundle = bundle_from_run(run.model, corpus.vocabulary, config)
    loaded = IntentionBundle.load(bundle.save(tmp_path / "bundle"))
    assert loaded.encoder("pepper").config.reach == reach
    torch.testing.assert_close(
        loaded.encode_motion("pepper", states, actions), bundle.encode_motion("pepper", states, actions)
    )


def test_reach_features_refuse_what_they_cannot_read(recorded):
    with pytest.raises(ValueError, match="reach_features reads the dynamics rollout"):
        IntentionTrainConfig(reach_features=True)
    # The hand's recorded place 6 frames behind its grip's (as a lagging encoder stream would leave it): where the
    # holding flag rises the hand is still on its way, and no camera puts the grasps at an item.
    t = recorded["single_arm"]
    corpus = build_corpus([load_labelled_dataset(t.root)], holdout_fraction=0.1, seed=0)
    rows = corpus.train["single_arm"]
    frames = rows.state_frames.clone()
    frames[:, 6:, :3] = rows.state_frames[:, :-6, :3]
    corpus.train["single_arm"] = replace(rows, state_frames=frames)
    config = IntentionTrainConfig(steps=1, batch_size=16, rollout=True, dynamics_steps=5, reach_features=True)
    with pytest.raises(TrainingDataError, match=r"robot 'single_arm': --reach-features: the camera fit leaves"):
        train_intention(corpus, config)
    with pytest.raises(Exception, match="reach features need a dynamics rollout"):
        MotionEncoderConfig("pepper", 45, 20, 6, reach=reach_geometry_of(_names("pepper"), 8))
