"""Scripted experts of the team world: monitor, pick, prepare and complete a handover, deliver; several ways each."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from iail_data.intent import Intent
from iail_data.sim.controllers import GoToGains, point_to, unicycle_to_pose
from iail_data.sim.geometry import Rect, wrap_angle
from iail_data.sim.state import PLACED
from iail_data.sim.world import Policy, SimError

if TYPE_CHECKING:
    from iail_data.sim.team_world import Hand, TeamWorld

_MOBILE_BASES = ("wheeled_transporter", "carrier_biped", "mobile_manipulator", "boat", "wheeled_base", "wheeled_biped")


def team_controller(world: TeamWorld, robot: str, ws, intent: Intent, rng: np.random.Generator) -> Policy:
    """The expert for `intent`, or SimError when the robot lacks the body part the task needs at all."""
    kind = world.embodiments[robot].kind
    entry = world.entry(robot)
    mobile = entry.base is None
    match intent.phase:
        case "monitoring" if entry.sight is not None and mobile and intent.place in world.monitor_points:
            return _monitor(world, robot, ws, intent.place, rng)
        case "picking" if world.hands[robot] and intent.item is not None:
            if kind == "mobile_manipulator":
                return _mobile_pick(world, robot, ws, intent, rng)
            return _arm_pick(world, robot, ws, intent, rng)
        case "complete_handover" if world.hands[robot] and entry.base is not None:
            return _arm_handover(world, robot, ws, rng)
        case "prepare_handover" if entry.carrier == "basket":
            return _prepare(world, robot, ws, intent, rng)
        case "delivery" if entry.carrier is not None and mobile and intent.place in world.deliveries:
            goal = np.asarray(world.deliveries[intent.place].position[:2], dtype=float)
            goal = goal + rng.uniform(-0.12, 0.12, 2)
            return _drive(world, robot, ws, goal, float(rng.uniform(-np.pi, np.pi)), rng)
    raise SimError(f"{robot}: has no body for {intent.key()!r} in the team world (an expert cannot even try)")


# -- paths -------------------------------------------------------------------------------------------------------------
def _paths_free(world: TeamWorld, robot: str, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether straight segments a -> b (..., 2) stay in free space (checked at 16 points each)."""
    f = np.linspace(0, 1, 16)[:, None]
    pts = a[..., None, :] + (b - a)[..., None, :] * f
    return world.free_space(robot, pts, margin=0.1).all(axis=-1)


def plan_waypoints(
    world: TeamWorld, robot: str, start: np.ndarray, goal: np.ndarray, rng: np.random.Generator
) -> list[np.ndarray]:
    """Straight to the goal when the way is free (sometimes through a side point: another way to go), otherwise
    through the shortest free intermediate point."""
    direct = bool(_paths_free(world, robot, start, goal))
    candidates = np.concatenate(
        [start + rng.uniform(-1.8, 1.8, (80, 2)), (start + goal) / 2 + rng.uniform(-0.8, 0.8, (40, 2))]
    )
    ok = (
        world.free_space(robot, candidates, margin=0.1)
        & _paths_free(world, robot, start, candidates)
        & _paths_free(world, robot, candidates, goal)
    )
    free = candidates[ok]
    length = np.linalg.norm(free - start, axis=1) + np.linalg.norm(goal - free, axis=1)
    straight = float(np.linalg.norm(goal - start))
    if direct:
        detours = free[length < straight * 1.15 + 0.1]
        if len(detours) and rng.random() < 0.3:
            return [detours[int(rng.integers(len(detours)))], goal]
        return [goal]
    if not len(free):
        return [goal]
    return [free[int(np.argmin(length))], goal]


class _Follower:
    """Follows waypoints with a unicycle controller and ends on the goal heading."""

    def __init__(self, waypoints: list[np.ndarray], goal_theta: float, gains: GoToGains):
        self.waypoints = waypoints
        self.goal_theta = goal_theta
        self.gains = gains
        self.i = 0

    def __call__(self, x: float, y: float, theta: float) -> tuple[float, float]:
        while self.i < len(self.waypoints) - 1 and np.hypot(*(self.waypoints[self.i] - (x, y))) < 0.3:
            self.i += 1
        wp = self.waypoints[self.i]
        if self.i < len(self.waypoints) - 1:
            nxt = self.waypoints[self.i + 1]
            heading = float(np.arctan2(nxt[1] - wp[1], nxt[0] - wp[0]))
            g = GoToGains(self.gains.k_dist * 2, self.gains.k_turn, self.gains.k_final_turn, 0.0)
            return unicycle_to_pose(x, y, theta, wp, heading, g)
        return unicycle_to_pose(x, y, theta, wp, self.goal_theta, self.gains)


def _base_command(world: TeamWorld, robot: str, v: float, w: float, s: np.ndarray, extra: dict) -> np.ndarray:
    """Turn (v, omega) plus body-specific extras into the robot's action vector."""
    emb = world.embodiments[robot]
    match emb.kind:
        case "boat":
            fwd, turn = v / emb.max_speed, w / emb.max_turn_rate
            return np.array([fwd - turn, fwd + turn])
        case "carrier_biped" | "wheeled_biped":
            return np.array([v, w, extra.get("dheight", 0.0)])
        case "mobile_manipulator":
            return np.array([v, w, *extra.get("hand", np.zeros(3)), extra.get("dgrip", 0.0)])
    return np.array([v, w])


def _drive(world: TeamWorld, robot: str, ws, goal: np.ndarray, goal_theta: float, rng) -> Policy:
    start = ws.robot_state(robot)
    route = plan_waypoints(world, robot, start[:2], goal, rng)
    follow = _Follower(route, goal_theta, GoToGains.sample(rng))
    height_goal = rng.uniform(0.5, 0.9)
    holding = start[-1] > 0.5

    def policy(t: int, s: np.ndarray) -> np.ndarray:
        v, w = follow(s[0], s[1], s[2])
        extra = {
            "dheight": 2.0 * (height_goal - s[3]) if len(s) > 4 else 0.0,
            "hand": np.zeros(3),
            "dgrip": 6.0 if holding else -6.0,
        }
        return _base_command(world, robot, v, w, s, extra)

    return policy


# -- monitoring --------------------------------------------------------------------------------------------------------
def _monitor(world: TeamWorld, robot: str, ws, place: str, rng: np.random.Generator) -> Policy:
    emb = world.embodiments[robot]
    start = ws.robot_state(robot)
    target = world.monitor_points[place]
    sight = world.entry(robot).sight
    n = 160
    phi = rng.uniform(-np.pi, np.pi, n)
    r = rng.uniform(0.4, sight.range * 0.8, n)
    goals = np.tile(start, (n, 1))
    goals[:, 0] = target[0] + r * np.cos(phi)
    goals[:, 1] = target[1] + r * np.sin(phi)
    yaw_i = 3 if emb.kind == "drone" else 2
    goals[:, yaw_i] = wrap_angle(phi + np.pi)
    if emb.kind == "drone":
        goals[:, 2] = rng.uniform(0.8, 2.0, n)
    if emb.kind in ("carrier_biped", "wheeled_biped"):
        goals[:, 3] = rng.uniform(emb.min_height, emb.max_height, n)
    if emb.kind == "boat":
        goals[:, :2] = Rect(*world.entry(robot).workspace).clip(goals[:, :2], world.entry(robot).radius + 0.05)
        goals[:, 2] = np.arctan2(target[1] - goals[:, 1], target[0] - goals[:, 0])
    score = np.zeros(n)
    for dx, dy, dyaw in ((0, 0, 0), (0.08, 0, 0.06), (-0.08, 0, -0.06), (0, 0.08, -0.06), (0, -0.08, 0.06)):
        p = goals.copy()
        p[:, 0] += dx
        p[:, 1] += dy
        p[:, yaw_i] += dyaw
        score += world.sees(robot, p)[place]
    if emb.kind != "boat":
        score = np.where(world.free_space(robot, goals[:, :2], margin=0.1), score, -1)
    travel = np.linalg.norm(goals[:, :2] - start[:2], axis=1)
    seconds = travel / emb.max_speed * 1.3
    if emb.kind != "drone":
        seconds += (
            np.abs(wrap_angle(np.arctan2(goals[:, 1] - start[1], goals[:, 0] - start[0]) - start[2]))
            / emb.max_turn_rate
        )
    best = np.flatnonzero(score == score.max())
    quick = best[seconds[best] < 1.2]
    pool = quick if quick.size else best[np.argsort(seconds[best])[: max(1, len(best) // 6)]]
    goal = goals[int(rng.choice(pool))]
    gains = GoToGains.sample(rng)
    aim = rng.uniform(-0.1, 0.1)

    def facing(s: np.ndarray) -> float:
        return float(np.arctan2(target[1] - s[1], target[0] - s[0])) + aim

    if emb.kind == "drone":
        climb_first = rng.random() < 0.5

        def fly(t: int, s: np.ndarray) -> np.ndarray:
            v = point_to(goal[:3], s[:3], gains.k_dist)
            if climb_first and t < 4:
                v[:2] *= 0.3
            return np.array([*v, gains.k_turn * float(wrap_angle(facing(s) - s[3]))])

        return fly
    route = plan_waypoints(world, robot, start[:2], goal[:2], rng) if emb.kind != "boat" else [goal[:2]]
    follow = _Follower(route, float(goal[2]), gains)

    def drive(t: int, s: np.ndarray) -> np.ndarray:
        follow.goal_theta = facing(s)
        v, w = follow(s[0], s[1], s[2])
        dheight = 2.0 * (goal[3] - s[3]) if emb.kind in ("carrier_biped", "wheeled_biped") else 0.0
        return _base_command(world, robot, v, w, s, {"dheight": dheight})

    return drive


# -- manipulation ------------------------------------------------------------------------------------------------------
def _find_item(ws, instance: str, place: str | None):
    for it in ws.items:
        if it.status == PLACED and it.instance == instance and (place is None or it.place == place):
            return it
    for it in ws.items:
        if it.status == PLACED and it.instance == instance:
            return it
    return None


def _reachable(world: TeamWorld, robot: str, hand: Hand, point: np.ndarray, state: np.ndarray) -> float:
    local = world.world_to_hand_frame(robot, hand, point, state)
    return float(np.linalg.norm(local - hand.shoulder) - hand.reach)


def _grip_cmd(world: TeamWorld, robot: str, close: bool) -> float:
    rate = world.embodiments[robot].grip_rate
    return rate if close else -rate


def _arm_action(world: TeamWorld, robot: str, velocities: dict[str, np.ndarray], grips: dict[str, float]) -> np.ndarray:
    out = []
    for hand in world.hands[robot]:
        out.extend([*velocities.get(hand.name, np.zeros(3)), grips.get(hand.name, 0.0)])
    return np.array(out)


def _segments_policy(world: TeamWorld, robot: str, hand: Hand, plan, start: np.ndarray) -> Policy:
    """Piecewise-linear end-effector targets: (end frame, target in the hand's frame, close?) per segment."""
    dt = world.dt(robot)
    others = {h.name: (start[h.grip] > 0.5) for h in world.hands[robot] if h.name != hand.name}

    def policy(t: int, s: np.ndarray) -> np.ndarray:
        for end, target, close in plan:
            if t < end:
                vel = (target - s[hand.pos]) / (max(end - t, 1) * dt)
                grips = {hand.name: _grip_cmd(world, robot, close)}
                grips.update({n: _grip_cmd(world, robot, c) for n, c in others.items()})
                return _arm_action(world, robot, {hand.name: vel}, grips)
        return _arm_action(world, robot, {}, {hand.name: _grip_cmd(world, robot, plan[-1][2])})

    return policy


def _frames_needed(world: TeamWorld, robot: str, a: np.ndarray, b: np.ndarray) -> int:
    """Frames an end effector needs from a to b at 90% of its top speed."""
    speed = world.embodiments[robot].max_ee_speed * 0.9 * world.dt(robot)
    return int(np.ceil(np.linalg.norm(np.asarray(b) - np.asarray(a)) / speed))


def _arm_pick(world: TeamWorld, robot: str, ws, intent: Intent, rng) -> Policy:
    state = ws.robot_state(robot)
    item = _find_item(ws, intent.item.instance, intent.place)
    if item is None:
        raise SimError(f"{robot}: no {intent.item.instance!r} lies anywhere to pick")
    p = np.asarray(item.position)
    free_hands = [h for h in world.hands[robot] if state[h.holding] < 0.5]
    if not free_hands:
        raise SimError(f"{robot}: every hand is already holding something")
    reach = [h for h in free_hands if _reachable(world, robot, h, p, state) < -0.03]
    hand = (
        reach[int(rng.integers(len(reach)))]
        if reach
        else min(free_hands, key=lambda h: _reachable(world, robot, h, p, state))
    )
    local = world.world_to_hand_frame(robot, hand, p, state)
    above = local + np.array([rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), rng.uniform(0.08, 0.16)])
    grasp = local + np.array([0.0, 0.0, rng.uniform(-0.01, 0.01)])
    lift = local + np.array([rng.uniform(-0.1, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(0.15, 0.25)])
    t_above = min(max(int(rng.integers(6, 10)), _frames_needed(world, robot, state[hand.pos], above)), 12)
    t_grasp = t_above + int(rng.integers(3, 5))
    plan = [
        (t_above, above, False),
        (t_grasp, grasp, False),
        (t_grasp + 2, grasp, True),
        (world.spec(robot).horizon, lift, True),
    ]
    return _segments_policy(world, robot, hand, plan, state)


def _arm_handover(world: TeamWorld, robot: str, ws, rng) -> Policy:
    state = ws.robot_state(robot)
    holding = [h for h in world.hands[robot] if state[h.holding] > 0.5]
    if not holding:
        raise SimError(f"{robot}: holds nothing to hand over")
    hand = holding[0]
    partners = [b for b in world.basket_robots if b in ws.robots and ws.robot_state(b)[-1] < 0.5]
    if partners:
        basket = min(
            (world.basket_world(b, ws.robot_state(b)) for b in partners),
            key=lambda q: _reachable(world, robot, hand, q, state),
        )
    else:  # nobody to receive it: the expert still reaches to where a transporter would wait
        basket = np.array([*world.entry(robot).handover_spot, 0.5])
    over = world.world_to_hand_frame(
        robot, hand, basket + np.array([*rng.uniform(-0.05, 0.05, 2), rng.uniform(0.12, 0.22)]), state
    )
    retreat = over + np.array([rng.uniform(-0.15, -0.05), 0.0, rng.uniform(0.08, 0.15)])
    t_over = min(max(int(rng.integers(8, 12)), _frames_needed(world, robot, state[hand.pos], over) + 1), 15)
    plan = [(t_over, over, True), (t_over + 2, over, False), (world.spec(robot).horizon, retreat, False)]
    return _segments_policy(world, robot, hand, plan, state)


def _prepare(world: TeamWorld, robot: str, ws, intent: Intent, rng) -> Policy:
    arms = [a for a in world.arms if a in ws.robots]
    holding = [a for a in arms if any(ws.robot_state(a)[h.holding] > 0.5 for h in world.hands[a])]
    if intent.item is not None:
        wanted = [
            a
            for a in holding
            if any(
                (it := ws.held_by(f"{a}:{h.name}")) is not None and it.instance == intent.item.instance
                for h in world.hands[a]
            )
        ]
        holding = wanted or holding
    choice = holding or arms or world.arms
    arm = choice[int(rng.integers(len(choice)))]
    spot = np.asarray(world.entry(arm).handover_spot, dtype=float) + rng.uniform(-0.05, 0.05, 2)
    return _drive(world, robot, ws, spot, float(rng.uniform(-np.pi, np.pi)), rng)


def _mobile_pick(world: TeamWorld, robot: str, ws, intent: Intent, rng) -> Policy:
    """Drive to a stand-off pose beside the item while pre-shaping the hand, then reach, grasp and lift."""
    start = ws.robot_state(robot)
    item = _find_item(ws, intent.item.instance, intent.place)
    if item is None:
        raise SimError(f"{robot}: no {intent.item.instance!r} lies anywhere to pick")
    p = np.asarray(item.position)
    hand = world.hands[robot][0]
    n = 200
    phi = rng.uniform(-np.pi, np.pi, n)
    d = rng.uniform(0.3, 0.65, n)
    poses = np.stack([p[0] - d * np.cos(phi), p[1] - d * np.sin(phi), phi + rng.uniform(-0.3, 0.3, n)], 1)
    pose_states = [np.array([*q, *start[3:]]) for q in poses]
    slack = np.array([_reachable(world, robot, hand, p, s) for s in pose_states])
    free = world.free_space(robot, poses[:, :2], margin=0.1)
    emb = world.embodiments[robot]
    path_dir = np.arctan2(poses[:, 1] - start[1], poses[:, 0] - start[0])
    seconds = (
        np.linalg.norm(poses[:, :2] - start[:2], axis=1) / emb.max_speed
        + (np.abs(wrap_angle(path_dir - start[2])) + np.abs(wrap_angle(poses[:, 2] - path_dir))) / emb.max_turn_rate
    )
    ok = np.flatnonzero(free & (slack < -0.15))
    if ok.size:
        k = int(rng.choice(ok[np.argsort(seconds[ok])[: max(1, ok.size // 8)]]))
    else:  # nowhere to reach it from: get as close as the floor allows (the oracle will say it failed)
        k = int(np.argmin(np.where(free, slack, np.inf))) if free.any() else int(np.argmin(slack))
    approach = poses[k]
    route = plan_waypoints(world, robot, start[:2], approach[:2], rng)
    follow = _Follower(route, float(approach[2]), GoToGains.sample(rng))
    dt = world.dt(robot)
    h = world.spec(robot).horizon
    t_arrive = int(rng.integers(10, 13))
    t_grasp = t_arrive + 3
    above_local = world.world_to_hand_frame(
        robot, hand, p + np.array([0, 0, rng.uniform(0.08, 0.14)]), np.array([*approach, *start[3:]])
    )
    lift_dz = rng.uniform(0.15, 0.22)

    def policy(t: int, s: np.ndarray) -> np.ndarray:
        if t < t_arrive:
            v, w = follow(s[0], s[1], s[2])
            hand_v = (above_local - s[3:6]) / ((t_arrive - t) * dt)
            return _base_command(world, robot, v, w, s, {"hand": hand_v, "dgrip": -6.0})
        v, w = follow(s[0], s[1], s[2])
        v *= 0.5
        grasp_local = world.world_to_hand_frame(robot, hand, p, s)
        if t < t_grasp:
            hand_v = (grasp_local - s[3:6]) / ((t_grasp - t) * dt)
            return _base_command(world, robot, v, w, s, {"hand": hand_v, "dgrip": -6.0})
        if t < t_grasp + 2:
            hand_v = (grasp_local - s[3:6]) / dt * 0.5
            return _base_command(world, robot, 0.0, w, s, {"hand": hand_v, "dgrip": 6.0})
        target = grasp_local + np.array([-0.05, 0.0, lift_dz])
        hand_v = (target - s[3:6]) / (max(h - t, 1) * dt)
        return _base_command(world, robot, 0.0, w, s, {"hand": hand_v, "dgrip": 6.0})

    return policy
