"""Team world reach: what each robot can achieve comes out of executing motion, and matches the paper's statement."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from iail_data.intent import Intent
from iail_data.sim import load_world
from iail_data.sim.world import SimError

# The paper's "Team-to-team imitation setup": which phases (and places) each robot can achieve.
PAPER_REACH = {
    "tello": {"monitoring": {"M1", "M2", "M3", "M4"}},
    "cuboat": {"monitoring": {"M1", "M2"}},
    "diablo": {"monitoring": {"M1", "M2", "M3", "M4"}, "prepare_handover": {None}, "delivery": {"D1", "D2"}},
    "spark": {"prepare_handover": {None}, "delivery": {"D1", "D2"}},
    "pepper": {"picking": {"I1"}, "delivery": {"D1", "D2"}},
    "single_arm": {"picking": {"I2"}, "complete_handover": {None}},
    "dual_arm": {"picking": {"I3"}, "complete_handover": {None}},
}


@pytest.fixture(scope="module")
def world():
    return load_world("team")


def _allowed(robot: str, intent: Intent) -> bool:
    if not intent.is_task:
        return True
    places = PAPER_REACH[robot].get(intent.phase)
    return places is not None and intent.place in places


@pytest.mark.parametrize("robot", list(PAPER_REACH))
def test_experts_achieve_what_they_set_out_to_and_only_the_papers_reach(world, robot):
    rng = np.random.default_rng(11)
    achieved = Counter()
    agree = 0
    n = 24
    for _ in range(n):
        ws, intent = world.sample_task(robot, rng)
        episode, execution = world.expert_episode(robot, ws, rng, intent)
        assert episode.state.shape == (20, world.spec(robot).state_dim)
        assert episode.metadata["intent"] == intent.to_dict()
        agree += execution.intent.to_dict() == intent.to_dict()
        assert _allowed(robot, execution.intent), execution.intent
        achieved[execution.intent.phase] += 1
    assert agree / n >= 0.8, (robot, agree, achieved)
    assert set(PAPER_REACH[robot]) <= set(achieved) | {"none", "invalid"}
    assert {p for p in achieved if p not in ("none", "invalid")} == set(PAPER_REACH[robot])


@pytest.mark.parametrize("robot", list(PAPER_REACH))
def test_random_actions_never_exceed_the_papers_reach(world, robot):
    rng = np.random.default_rng(5)
    limits = world.embodiments[robot].action_limits()
    seen = Counter()
    for _ in range(80):
        ws, _ = world.sample_task(robot, rng)
        actions = rng.uniform(-1, 1, (20, len(limits))) * limits
        execution = world.execute(robot, ws, actions, rng)
        assert _allowed(robot, execution.intent), (robot, execution.intent)
        seen[execution.intent.phase] += 1
        if robot == "cuboat":  # the hull never leaves the water
            assert (execution.states[:, :2] >= 0.0).all() and (execution.states[:, :2] <= 2.2).all()
    assert seen["none"] + seen["invalid"] > 0


def test_cuboat_cannot_monitor_m3_or_m4_even_when_its_expert_tries(world):
    rng = np.random.default_rng(1)
    for place in ("M3", "M4"):
        for _ in range(8):
            _, execution = world.expert_episode("cuboat", world.initial_state(rng), rng, Intent("monitoring", place))
            assert execution.intent.phase != "monitoring"


def test_single_arm_cannot_pick_from_i1_and_pepper_not_from_i2(world):
    rng = np.random.default_rng(2)
    cat = world.catalogue
    for robot, area in (("single_arm", "I1"), ("pepper", "I2"), ("dual_arm", "I2")):
        for _ in range(6):
            ws = world.initial_state(rng)
            item = ws.items_at(area)[0]
            intent = Intent("picking", place=area, item=cat.get(item.instance).ref())
            _, execution = world.expert_episode(robot, ws, rng, intent)
            assert execution.intent.phase != "picking", (robot, execution.intent)


def test_robots_without_hands_or_sight_cannot_even_try(world):
    rng = np.random.default_rng(3)
    ws = world.initial_state(rng)
    item = ws.items_at("I3")[0]
    pick = Intent("picking", place="I3", item=world.catalogue.get(item.instance).ref())
    for robot in ("spark", "tello", "cuboat", "diablo"):
        with pytest.raises(SimError, match="has no body for"):
            world.expert_episode(robot, ws, rng, pick)
    with pytest.raises(SimError):
        world.expert_episode("spark", ws, rng, Intent("monitoring", "M4"))


def test_world_state_follows_pick_handover_delivery(world):
    rng = np.random.default_rng(4)
    ws = world.initial_state(rng)
    item = ws.items_at("I2")[0]
    ref = world.catalogue.get(item.instance).ref()
    quiet = world.with_noise(sensor=0.0, actuator=0.0)
    _, picked = quiet.expert_episode("single_arm", ws, rng, Intent("picking", place="I2", item=ref))
    assert picked.intent == Intent("picking", place="I2", item=ref)
    assert picked.world_state.item(item.uid).status == "held"
    assert picked.world_state.robot_state("single_arm")[4] == 1.0
    # Nobody waits at the handover spot: opening the gripper drops the item, which is invalid.
    _, dropped = quiet.expert_episode("single_arm", picked.world_state, rng, Intent("complete_handover", item=ref))
    assert dropped.intent.phase == "invalid" and "dropped" in dropped.reason
    _, prepared = quiet.expert_episode("diablo", picked.world_state, rng, Intent("prepare_handover", item=ref))
    assert prepared.intent == Intent("prepare_handover", item=ref)
    _, handed = quiet.expert_episode("single_arm", prepared.world_state, rng, Intent("complete_handover", item=ref))
    assert handed.intent == Intent("complete_handover", item=ref)
    assert handed.world_state.item(item.uid).holder == "diablo"
    assert handed.world_state.robot_state("diablo")[4] == 1.0
    _, delivered = quiet.expert_episode("diablo", handed.world_state, rng, Intent("delivery", place="D2", item=ref))
    assert delivered.intent == Intent("delivery", place="D2", item=ref)
    assert delivered.world_state.item(item.uid).status == "delivered"
    assert delivered.world_state.item(item.uid).place == "D2"
    # The same trip with an empty basket delivers nothing, and the world says so.
    _, empty = quiet.expert_episode("diablo", ws, rng, Intent("delivery", place="D2", item=ref))
    assert empty.intent.phase == "none" and empty.reason == "reached D2 carrying nothing"
    assert empty.world_state.robot_state("diablo")[4] == 0.0


def test_recorded_expert_actions_replay_open_loop_to_the_same_outcome(world):
    rng = np.random.default_rng(6)
    quiet = world.with_noise(actuator=0.0)
    same = total = 0
    for robot in world.robots:
        for _ in range(4):
            ws, intent = quiet.sample_task(robot, rng)
            episode, execution = quiet.expert_episode(robot, ws, rng, intent)
            replay = quiet.execute(robot, ws, episode.action)
            total += 1
            same += replay.intent == execution.intent
            np.testing.assert_allclose(replay.states[:-1], execution.states[:-1], atol=1e-5)
    assert same == total


def test_execute_is_a_pure_function_of_its_inputs(world):
    ws = world.initial_state(np.random.default_rng(7))
    actions = np.random.default_rng(8).uniform(-1, 1, (20, 4))
    a = world.execute("tello", ws, actions, np.random.default_rng(9))
    b = world.execute("tello", ws, actions, np.random.default_rng(9))
    np.testing.assert_array_equal(a.states, b.states)
    assert a.intent == b.intent
    with pytest.raises(SimError, match=r"want \(H, 4\)"):
        world.execute("tello", ws, np.zeros((20, 3)))


def test_without_an_intent_the_expert_picks_one_its_repertoire_allows_here(world):
    rng = np.random.default_rng(10)
    ws = world.initial_state(rng)
    options = world.intents_in("single_arm", ws)
    assert {i.phase for i, _ in options} == {"picking"}  # it holds nothing, so no handover yet
    episode, execution = world.expert_episode("single_arm", ws, rng)
    assert execution.intent.to_dict() == episode.metadata["intent"]
    assert execution.intent.place == "I2"
    options = world.intents_in("diablo", execution.world_state)
    assert any(i.phase == "prepare_handover" and i.item == execution.intent.item for i, _ in options)


def test_episode_worlds_leave_out_robots_the_task_does_not_need(world):
    """The evaluation's worlds hold one team only, so training worlds leave bystanders out; a task's partner stays."""
    absent, sizes = Counter(), Counter()
    for k in range(120):
        robot = ("diablo", "spark", "single_arm", "pepper")[k % 4]
        ws, intent = world.sample_task(robot, np.random.default_rng(k))
        assert robot in ws.robots
        sizes[len(ws.robots)] += 1
        absent.update(set(world.robots) - set(ws.robots))
        held = [it for it in ws.items if it.holder and not it.holder.startswith(robot)]
        if intent.phase == "prepare_handover":  # an arm holds the item to hand over: it is there
            assert held and held[0].holder.split(":")[0] in ws.robots
        if intent.phase == "complete_handover":  # a basket robot is parked at this arm's spot
            assert any(b in ws.robots for b in world.basket_robots)
        # The same seed rebuilds the same world (the unknown samples' executor relies on it).
        again, _ = world.sample_task(robot, np.random.default_rng(k))
        assert set(again.robots) == set(ws.robots)
    assert min(sizes) < len(world.robots) and sizes[len(world.robots)] < 30  # all seven together is rare
    assert set(absent) == set(world.robots)  # every robot is sometimes a missing bystander
    # A basket robot's context says whether each arm's handover spot is staffed: zeros when that arm is absent.
    full = world.initial_state(np.random.default_rng(0))
    for w in (full, full.without_robot("dual_arm")):
        _, context = world.observe("diablo", w, np.random.default_rng(0))
        assert np.any(context[3:6] != 0) == ("dual_arm" in w.robots)


def test_diablo_starts_some_tasks_where_its_monitoring_left_it(world):
    """In a team task Diablo monitors and then prepares the handover from the monitoring place: its training episodes
    start half of its other tasks from where its own monitoring expert ends, the rest from home."""
    home = world.entry("diablo").home
    starts = Counter()
    for k in range(80):
        ws, intent = world.sample_task("diablo", np.random.default_rng(k))
        x, y = ws.robot_state("diablo")[:2]
        at_home = home["x"][0] <= x <= home["x"][1] and home["y"][0] <= y <= home["y"][1]
        starts[intent.phase, at_home] += 1
        if intent.phase == "prepare_handover":
            assert ws.robot_state("diablo")[-1] == 0.0  # monitoring moved nothing: the basket is still empty
    assert starts["monitoring", False] == 0  # monitoring itself always starts at home
    assert starts["prepare_handover", False] > 5 and starts["prepare_handover", True] > 5
    # Robots that do not monitor, or only monitor, start at home as before.
    for k in range(20):
        ws, _ = world.sample_task("spark", np.random.default_rng(k))
        spark_home = world.entry("spark").home
        x, y = ws.robot_state("spark")[:2]
        parked = any(np.hypot(x - sx, y - sy) < 0.1 for sx, sy in (world.entry(a).handover_spot for a in world.arms))
        at_home = spark_home["x"][0] <= x <= spark_home["x"][1] and spark_home["y"][0] <= y <= spark_home["y"][1]
        assert parked or at_home


def test_pepper_delivers_some_items_from_where_its_own_pick_left_them(world):
    """In a team task Pepper delivers what it has just picked, from its table: half of its delivery episodes start
    where its picking expert ends, holding that item; the rest hold an item at home. Either way the episode delivers
    the item in its hand, and the expert can do it."""
    home = world.entry("pepper").home
    starts = Counter()
    for k in range(60):
        rng = np.random.default_rng(k)
        ws, intent = world.sample_task("pepper", rng)
        if intent.phase != "delivery":
            continue
        state = ws.robot_state("pepper")
        held = ws.held_by("pepper:hand")
        assert held is not None and world.catalogue.get(held.instance).ref() == intent.item
        at_home = home["x"][0] <= state[0] <= home["x"][1] and home["y"][0] <= state[1] <= home["y"][1]
        starts[at_home] += 1
        if not at_home:  # at the table of the area it picks from, the item taken from there
            assert held.place == "I1" and state[1] > home["y"][1]
        _, execution = world.expert_episode("pepper", ws, rng, intent)
        assert execution.intent.to_dict() == intent.to_dict()
    assert starts[False] > 5 and starts[True] > 5


@pytest.mark.parametrize("noisy", [False, True], ids=["noise-free", "noisy-tracking"])
def test_batched_execution_is_execute_run_after_run(world, noisy):
    """execute_batch steps all runs together, but each run must be exactly the one `execute` makes in turn (the same
    draws of noise from the same generator): states, outcome and reason. Expert plans bring grasps, handovers,
    deliveries and drops; perturbed and random ones collisions and nothing achieved."""
    rng = np.random.default_rng(12)
    phases = Counter()
    for robot in world.robots:
        limits = world.embodiments[robot].action_limits()
        tasks = [world.sample_task(robot, rng) for _ in range(3)]
        plans = [world.expert_episode(robot, ws, rng, intent)[0].action.astype(float) for ws, intent in tasks]
        plan = plans[0]
        perturbed = plan + rng.normal(size=plan.shape) * limits * 0.1
        batch = np.stack([plan, perturbed, rng.uniform(-1, 1, plan.shape) * limits, *plans[1:]])
        ws = tasks[0][0]
        batched = world.execute_batch(robot, ws, batch, np.random.default_rng(5) if noisy else None)
        one_rng = np.random.default_rng(5) if noisy else None
        for k, actions in enumerate(batch):
            single = world.execute(robot, ws, actions, one_rng)
            np.testing.assert_array_equal(batched.states[k], single.states, err_msg=f"{robot} run {k}")
            assert (batched.intents[k], batched.reasons[k]) == (single.intent, single.reason), (robot, k)
            phases[single.intent.phase] += 1
        if noisy:  # every plan under one draw of noise, as `execute` makes it from a fresh generator of the seed
            alike = world.execute_alike(robot, ws, batch, 7)
            for k, actions in enumerate(batch):
                single = world.execute(robot, ws, actions, np.random.default_rng(7))
                np.testing.assert_array_equal(alike.states[k], single.states, err_msg=f"{robot} run {k}")
                assert (alike.intents[k], alike.reasons[k]) == (single.intent, single.reason), (robot, k)
    assert {"picking", "delivery", "monitoring", "invalid", "none"} <= set(phases), phases
    with pytest.raises(SimError, match=r"execute_batch wants \(B, \d+, 4\)"):
        world.execute_batch("tello", world.initial_state(rng), np.zeros((2, 40, 3)))
    with pytest.raises(SimError, match=r"execute_alike wants \(B, \d+, 4\)"):
        world.execute_alike("tello", world.initial_state(rng), np.zeros((2, 40, 3)), 7)
