"""The robots' driver: a planned action sequence runs open loop or through a trajectory-tracking controller."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from iail_data.sim import list_worlds, load_world, load_world_from
from iail_data.sim.geometry import wrap_angle
from iail_data.sim.world import SimError
from iail_data.sim.world_file import WorldFileError, worlds_dir
from iail_models.evaluation.team_ceiling import expert_plan_ceiling


def _plan(rng: np.random.Generator, limits: np.ndarray, batch: int, horizon: int = 20) -> np.ndarray:
    """Smooth commands at a third of the limits, so that the driver has room to correct."""
    knots = rng.uniform(-1, 1, (batch, 4, len(limits)))
    t = np.linspace(0, 3, horizon)
    smooth = np.stack(
        [np.stack([np.interp(t, np.arange(4), knots[b, :, d]) for d in range(len(limits))], 1) for b in range(batch)]
    )
    return smooth * limits / 3


def _pose_error(emb, states: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Per run, the largest error at the horizon's end in the states the driver tracks (a base's x, y, theta too)."""
    tracked = [s for s, _ in emb.tracked] + ([0, 1, 2] if emb.unicycle_base else [])
    if emb.kind == "boat":
        tracked = [0, 1, 2]
    error = states[..., tracked] - reference[..., tracked]
    for s in set(emb.angle_states) | ({2} if emb.unicycle_base or emb.kind == "boat" else set()):
        error[..., tracked.index(s)] = wrap_angle(error[..., tracked.index(s)])
    return np.abs(error[:, -1]).max(axis=1)


@pytest.mark.parametrize("world_name", list_worlds())
def test_tracking_keeps_every_embodiment_near_its_plan(world_name):
    world = load_world(world_name)
    rng = np.random.default_rng(0)
    for robot in world.robots:
        emb, dt = world.embodiments[robot], world.dt(robot)
        start = world.initial_state(np.random.default_rng(1)).robot_state(robot)
        s0 = np.broadcast_to(start, (64, len(start)))
        plan = _plan(rng, emb.action_limits(), 64)
        noise = rng.normal(size=plan.shape) * emb.action_limits() * 0.03
        reference = emb.rollout(s0, plan, dt)
        # Without noise the driver has nothing to correct: the same states as open loop, exactly.
        np.testing.assert_array_equal(emb.rollout(s0, plan, dt, None, 0.5), reference)
        open_loop = _pose_error(emb, emb.rollout(s0, plan, dt, noise), reference)
        tracked = _pose_error(emb, emb.rollout(s0, plan, dt, noise, 0.5), reference)
        assert np.median(tracked) < 0.6 * np.median(open_loop), (robot, np.median(tracked), np.median(open_loop))


def test_noise_free_execution_is_the_same_with_any_driver():
    world = load_world("team")
    ws = world.initial_state(np.random.default_rng(3))
    emb = world.embodiments["pepper"]
    plan = _plan(np.random.default_rng(4), emb.action_limits(), 1)[0]
    open_loop = world.with_driver(0.0).execute("pepper", ws, plan)
    tracked = world.with_driver(0.5).execute("pepper", ws, plan)
    np.testing.assert_array_equal(open_loop.states, tracked.states)
    assert open_loop.intent == tracked.intent
    # Under noise the tracked run stays nearer to the noise-free one.
    noisy = [world.with_driver(g).execute("pepper", ws, plan, np.random.default_rng(5)) for g in (0.0, 0.5)]
    errors = [np.abs(run.states[:, :6] - open_loop.states[:, :6]).max() for run in noisy]
    assert errors[1] < errors[0]


def test_the_team_worlds_driver_lets_the_experts_plans_deliver_more_often():
    team = load_world("team")
    assert team.tracking_gain == 0.5  # the shipped world file's setting
    tracked = expert_plan_ceiling(team, 10, 0, 2)
    open_loop = expert_plan_ceiling(team.with_driver(0.0), 10, 0, 2)
    assert tracked.runs == open_loop.runs
    assert tracked.succeeded > open_loop.succeeded


def test_tracking_gain_outside_zero_to_one_is_one_line(tmp_path: Path):
    raw = yaml.safe_load((worlds_dir() / "team.yaml").read_text())
    raw["driver"] = {"tracking_gain": 1.5}
    path = tmp_path / "team.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(WorldFileError) as err:
        load_world_from(path)
    assert "driver.tracking_gain" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(SimError, match="tracking gain -0.1 is outside"):
        load_world("team").with_driver(-0.1)
