"""Monitoring and picking worlds: visibility from camera geometry, the paper's task shares, UR5 grasps, perception."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from iail_data.intent import Intent
from iail_data.sim import load_world
from iail_data.sim.generate import expert_dataset_episode
from iail_data.sim.ur5 import READY_POSE, forward_kinematics, tool_yaw
from iail_data.sim.world import SimError

PAPER_BLUE_SHARE = {"monitor_pepper": 1.0, "monitor_drone": 0.9, "monitor_biped": 0.1, "monitor_carter": 0.0}


@pytest.fixture(scope="module")
def monitoring():
    return load_world("monitoring")


@pytest.fixture(scope="module")
def picking():
    return load_world("picking")


def test_pepper_never_sees_the_red_box_and_carter_never_the_blue_one(monitoring):
    rng = np.random.default_rng(0)
    for robot, hidden in (("monitor_pepper", "red_box"), ("monitor_carter", "blue_box")):
        for _ in range(10):  # even its own expert, sent for the hidden box, cannot find a viewpoint
            ws = monitoring.initial_state(rng)
            _, execution = monitoring.expert_episode(robot, ws, rng, Intent("monitoring", target=hidden))
            assert execution.intent.target != hidden
        limits = monitoring.embodiments[robot].action_limits()
        ws = monitoring.initial_state(rng)
        batch = monitoring.execute_batch(robot, ws, rng.uniform(-1, 1, (3000, 20, len(limits))) * limits, rng)
        seen = Counter(i.target for i in batch.intents)
        assert seen[hidden] == 0
        assert sum(seen.values()) == 3000


def test_drone_and_biped_can_see_both_boxes(monitoring):
    rng = np.random.default_rng(1)
    for robot in ("monitor_drone", "monitor_biped"):
        for target in ("blue_box", "red_box"):
            results = [
                monitoring.expert_episode(
                    robot, monitoring.initial_state(rng), rng, Intent("monitoring", target=target)
                )[1].intent.target
                for _ in range(6)
            ]
            assert results.count(target) >= 5, (robot, target, results)


@pytest.mark.parametrize("robot", list(PAPER_BLUE_SHARE))
def test_monitoring_datasets_follow_the_papers_shares(monitoring, robot):
    n = 120
    targets = [expert_dataset_episode(monitoring, robot, 3, i)[0].metadata["intent"]["target"] for i in range(n)]
    share = targets.count("blue_box") / n
    p = PAPER_BLUE_SHARE[robot]
    sigma = max(np.sqrt(p * (1 - p) / n), 1e-9)
    assert abs(share - p) <= 3.5 * sigma, (robot, share)


def test_batched_execution_equals_single_execution(monitoring, picking):
    rng = np.random.default_rng(2)
    for world, robot in ((monitoring, "monitor_drone"), (picking, "ur5_center")):
        ws = world.initial_state(rng)
        limits = world.embodiments[robot].action_limits()
        actions = rng.uniform(-1, 1, (16, 20, len(limits))) * limits
        batch = world.execute_batch(robot, ws, actions)
        for b in range(16):
            single = world.execute(robot, ws, actions[b])
            assert single.intent == batch.intents[b]
            np.testing.assert_allclose(single.states, batch.states[b], atol=1e-9)
        # Alternative plans under one disturbance: each as `execute` runs it with a fresh generator of the seed.
        alike = world.execute_alike(robot, ws, actions[:4], 11)
        for b in range(4):
            single = world.execute(robot, ws, actions[b], np.random.default_rng(11))
            assert single.intent == alike.intents[b]
            np.testing.assert_array_equal(single.states, alike.states[b])
        with pytest.raises(SimError, match=r"execute_alike wants actions of shape \(B, H, action_dim\)"):
            world.execute_alike(robot, ws, actions[0], 11)


def test_ur5_forward_kinematics_uses_the_published_dh_parameters():
    pos, _ = forward_kinematics(np.zeros(6), tool_length=0.0)
    # All joints at zero: the arm lies stretched along -x (a2 + a3), offset by d4 + d6, at height d1 - d5.
    np.testing.assert_allclose(pos, [-0.81725, -0.19145, 0.089159 - 0.09465], atol=1e-6)
    _, rot = forward_kinematics(READY_POSE)
    assert rot[2, 2] < -0.99  # the ready pose points the tool straight down


def test_ur5_experts_pick_their_item_and_misaligned_jaws_do_not(picking):
    rng = np.random.default_rng(4)
    picked = 0
    for robot in picking.robots:
        for _ in range(4):
            ws, intent = picking.sample_task(robot, rng)
            episode, execution = picking.expert_episode(robot, ws, rng, intent)
            if execution.intent != intent:  # about 1 in 90 expert grasps misses
                assert execution.intent.phase != "picking"
                continue
            picked += 1
            assert sum(it.status == "held" for it in execution.world_state.items) == 1
            # The same motion from a wrist turned a quarter turn: the jaws close across the item, not around it.
            start = ws.robot_state(robot)
            start[5] += np.pi / 2
            assert picking.execute(robot, ws.with_robot(robot, start), episode.action).intent.phase != "picking"
    assert picked >= 10
    ws = picking.initial_state(rng)
    _, rot = forward_kinematics(ws.robot_state("ur5_left")[:6])
    assert np.isfinite(tool_yaw(rot))


def test_same_item_looks_different_to_each_camera_and_same_class_items_look_alike(picking):
    rng = np.random.default_rng(5)
    ws = picking.initial_state(
        rng,
        scenario={
            r: ["yellow_tape", "black_tape", "red_paint_can", "blue_wood_block"] for r in ("ur5_left", "ur5_center")
        },
    )
    looks = {}
    for robot in ("ur5_left", "ur5_center"):
        _, context = picking.observe(robot, ws, None)
        slots = context.reshape(4, 10)
        assert (slots[:, 9] == 1).all()
        looks[robot] = slots[:, 3:9]
    assert np.linalg.norm(looks["ur5_left"][0] - looks["ur5_center"][0]) > 0.1
    for robot in looks:
        tape_tape = np.linalg.norm(looks[robot][0] - looks[robot][1])
        tape_paint = np.linalg.norm(looks[robot][0] - looks[robot][2])
        tape_wood = np.linalg.norm(looks[robot][0] - looks[robot][3])
        assert tape_tape < tape_paint and tape_tape < tape_wood


def test_observation_is_the_generators_s_and_noise_is_a_setting(monitoring):
    rng = np.random.default_rng(6)
    ws = monitoring.initial_state(rng)
    state, context = monitoring.observe("monitor_drone", ws, np.random.default_rng(1))
    spec = monitoring.spec("monitor_drone")
    assert state.shape == (spec.state_dim,) and context.shape == (spec.context_dim,)
    quiet = monitoring.with_noise(sensor=0.0)
    a = quiet.observe("monitor_drone", ws, np.random.default_rng(1))
    b = quiet.observe("monitor_drone", ws, np.random.default_rng(2))
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(monitoring.observe("monitor_drone", ws, np.random.default_rng(2))[1], context)
