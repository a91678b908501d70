"""The monitoring world (Fig. 4): which box a robot watches is decided by its camera geometry and line of sight."""

from __future__ import annotations

import numpy as np

from iail_data.intent import Intent
from iail_data.sim.controllers import GoToGains, point_to, unicycle_to_pose
from iail_data.sim.geometry import Rect, segment_hits_box, to_local_frame, wrap_angle
from iail_data.sim.state import WorldState
from iail_data.sim.world import BatchExecution, Execution, Policy, SimError, World, invalid_intent, none_intent

_GOAL_CANDIDATES = 256


class MonitoringWorld(World):
    """Robots move around one table; the oracle asks which target stayed in view for the last `hold_frames` frames."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        f = self.file
        self.floor = Rect(*f.floor)
        self.obstacles = [Rect(*o.rect, z_low=o.z[0], z_high=o.z[1]) for o in f.obstacles]
        self.obstacle_names = [o.name for o in f.obstacles]
        self.target_names = list(f.targets)
        self.target_xyz = np.array([f.targets[t].position for t in self.target_names])

    # -- camera geometry --------------------------------------------------------------------------------------------
    def camera_pose(self, robot: str, states: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Camera positions (..., 3), yaw (...) and downward pitch (...) for robot states (..., ds)."""
        kind = self.embodiments[robot].kind
        sight = self.entry(robot).sight
        if sight is None:
            raise SimError(f"{robot}: has no sight camera in {self.path}")
        x, y, yaw = states[..., 0], states[..., 1], states[..., 2 if kind != "drone" else 3]
        pitch = np.full(x.shape, sight.pitch)
        if kind == "drone":
            z = states[..., 2] + sight.height
        elif kind == "wheeled_biped":
            z = states[..., 3] + sight.height
        else:
            z = np.full(x.shape, sight.height)
        if kind == "head_camera_base":
            pitch = pitch + states[..., 3]
        return np.stack([x, y, z], -1), yaw, pitch

    def visible(self, robot: str, states: np.ndarray) -> np.ndarray:
        """(..., n_targets) whether each target is in range, in the field of view and not occluded."""
        sight = self.entry(robot).sight
        cam, yaw, pitch = self.camera_pose(robot, states)
        d = self.target_xyz - cam[..., None, :]  # (..., T, 3)
        dist = np.linalg.norm(d, axis=-1)
        horiz = np.hypot(d[..., 0], d[..., 1])
        bearing = np.abs(wrap_angle(np.arctan2(d[..., 1], d[..., 0]) - yaw[..., None]))
        elevation = np.arctan2(d[..., 2], horiz)
        in_view = (dist <= sight.range) & (bearing <= sight.fov) & (np.abs(elevation + pitch[..., None]) <= sight.vfov)
        clear = np.ones(in_view.shape, dtype=bool)
        cam_b = np.broadcast_to(cam[..., None, :], d.shape)
        tgt_b = np.broadcast_to(self.target_xyz, d.shape)
        for box in self.obstacles:
            clear &= ~segment_hits_box(cam_b, tgt_b, box)
        return in_view & clear

    def collisions(self, robot: str, states: np.ndarray) -> tuple[np.ndarray, list[str]]:
        """(...,) index of the first thing each state collides with (-1 none) and the names those indices mean."""
        entry = self.entry(robot)
        kind = self.embodiments[robot].kind
        names = ["the room's walls"] + self.obstacle_names + (["the floor or ceiling"] if kind == "drone" else [])
        hit = np.full(states.shape[:-1], -1)
        xy = states[..., :2]
        inside_room = self.floor.contains(xy, margin=-entry.radius)
        checks = [~inside_room]
        for box in self.obstacles:
            inside = box.contains(xy, margin=entry.radius)
            if kind == "drone":
                inside &= states[..., 2] < box.z_high + 0.1
            checks.append(inside)
        if kind == "drone":
            checks.append((states[..., 2] < 0.15) | (states[..., 2] > self.file.ceiling))
        for i in reversed(range(len(checks))):
            hit = np.where(checks[i], i, hit)
        return hit, names

    # -- the oracle ------------------------------------------------------------------------------------------------
    def judge(self, robot: str, states: np.ndarray) -> tuple[list[Intent], list[str]]:
        """Intents of executed state sequences (B, H+1, ds)."""
        hold = self.file.hold_frames
        vis = self.visible(robot, states[:, -hold:])  # (B, hold, T)
        held = vis.all(axis=1)
        hit, names = self.collisions(robot, states)
        intents, reasons = [], []
        for b in range(states.shape[0]):
            frames = np.flatnonzero(hit[b] >= 0)
            if frames.size:
                intents.append(invalid_intent())
                reasons.append(f"collision with {names[hit[b, frames[0]]]} at frame {frames[0]}")
            elif held[b].any():
                target = self.target_names[int(np.argmax(held[b]))]
                intents.append(Intent(phase="monitoring", target=target))
                reasons.append("")
            else:
                intents.append(none_intent())
                reasons.append("no target stayed in view")
        return intents, reasons

    def execute_batch(self, robot, ws, actions, rng=None) -> BatchExecution:
        states = self.driven_batch(robot, ws, actions, rng)
        intents, reasons = self.judge(robot, states)
        return BatchExecution(robot, intents, states, reasons)

    def execute(self, robot, ws, actions, rng=None) -> Execution:
        """Execution through the vectorised rollout (the same numbers as a batch of one)."""
        actions = self._check_actions(robot, actions)
        batch = self.execute_batch(robot, ws, actions[None], rng)
        states = batch.states[0]
        return Execution(robot, batch.intents[0], states, ws.with_robot(robot, states[-1]), batch.reasons[0])

    def _simulate(self, robot, ws, policy: Policy, rng, actuator_noise):
        emb = self.embodiments[robot]
        h = self.spec(robot).horizon
        dt = self.dt(robot)
        states = np.empty((h + 1, self.spec(robot).state_dim))
        states[0] = ws.robot_state(robot)
        actions = np.empty((h, self.spec(robot).action_dim))
        noise = self.actuator_noise_for(robot, rng, actions.shape, actuator_noise)
        for t in range(h):
            # Recorded as sent: a P-controller's 11 rad/s turn and the 3 rad/s the limit lets through do the same, and
            # a generator trained on the raw number would spend its capacity on values that have no effect.
            actions[t] = emb.saturate(policy(t, states[t]))
            applied = actions[t] if noise is None else actions[t] + noise[t]
            states[t + 1] = emb.step(states[t][None], applied[None], dt)[0]
        intents, reasons = self.judge(robot, states[None])
        return states, actions, Execution(robot, intents[0], states, ws.with_robot(robot, states[-1]), reasons[0])

    # -- start states, perception ----------------------------------------------------------------------------------
    def _home_state(self, robot: str, rng: np.random.Generator) -> np.ndarray:
        """A random pose on a ring 2.2-3.0 m around the table, facing roughly toward it."""
        emb = self.embodiments[robot]
        entry = self.entry(robot)
        names = emb.state_names
        state = np.zeros(len(names))
        phi = rng.uniform(-np.pi, np.pi)
        r = rng.uniform(2.2, 3.0)
        state[0], state[1] = r * np.cos(phi), r * np.sin(phi)
        yaw_i = names.index("yaw") if "yaw" in names else 2
        state[yaw_i] = wrap_angle(phi + np.pi + rng.uniform(-0.8, 0.8))
        for key, (lo, hi) in entry.home.items():
            state[names.index(key)] = rng.uniform(lo, hi)
        return state

    def initial_state(self, rng: np.random.Generator, scenario: object | None = None) -> WorldState:
        return WorldState(robots={r: self._home_state(r, rng) for r in self.robots})

    def perceive(self, robot, ws, robot_state, rng, noise):
        return self.perceive_frames(robot, ws, np.asarray(robot_state)[None], rng, noise)[0]

    def perceive_frames(self, robot, ws, states, rng, noise):
        """Both boxes in the robot's frame at every state (T, ds) -> (T, 6)."""
        kind = self.embodiments[robot].kind
        yaw = states[:, 3] if kind == "drone" else states[:, 2]
        base_z = states[:, 2] if kind == "drone" else np.zeros(len(states))
        local = to_local_frame(self.target_xyz[None, :, :2], states[:, None, :2], yaw[:, None])  # (T, n, 2)
        local_xyz = np.concatenate([local, (self.target_xyz[None, :, 2] - base_z[:, None])[..., None]], axis=-1)
        return self.cameras[robot].positions(local_xyz, rng, noise).reshape(len(states), -1)

    # -- experts -----------------------------------------------------------------------------------------------------
    def intents_in(self, robot, ws):
        task = self.entry(robot).tasks[0]
        weights = task.weights or [1.0] * len(task.targets)
        return [(Intent(phase="monitoring", target=t), w) for t, w in zip(task.targets, weights, strict=True) if w > 0]

    def sample_task(self, robot, rng):
        ws = self.initial_state(rng)
        return ws, self.choose_intent(robot, ws, rng)

    def _goal_candidates(self, robot: str, start: np.ndarray, rng: np.random.Generator, target_xy: np.ndarray):
        emb = self.embodiments[robot]
        names = emb.state_names
        n = _GOAL_CANDIDATES
        phi0 = np.arctan2(start[1] - target_xy[1], start[0] - target_xy[0])
        phi = phi0 + rng.uniform(-0.9, 0.9, n)
        r = rng.uniform(0.8, 2.5, n)
        goals = np.tile(start, (n, 1))
        goals[:, 0] = target_xy[0] + r * np.cos(phi)
        goals[:, 1] = target_xy[1] + r * np.sin(phi)
        yaw_i = names.index("yaw") if "yaw" in names else 2
        goals[:, yaw_i] = wrap_angle(phi + np.pi + rng.uniform(-0.15, 0.15, n))
        if "z" in names:
            goals[:, names.index("z")] = rng.uniform(0.3, 2.0, n)
        if "height" in names:
            goals[:, names.index("height")] = rng.uniform(emb.min_height, emb.max_height, n)
        if "head_pitch" in names:
            goals[:, names.index("head_pitch")] = rng.uniform(emb.min_pitch, emb.max_pitch, n)
        return goals

    def choose_goal(self, robot: str, start: np.ndarray, target: str, rng: np.random.Generator) -> np.ndarray:
        """A pose from which the target is robustly visible and that is close enough to reach in time."""
        t_i = self.target_names.index(target)
        goals = self._goal_candidates(robot, start, rng, self.target_xyz[t_i, :2])
        score = np.zeros(len(goals))
        for dx, dy, dyaw in ((0, 0, 0), (0.08, 0, 0.05), (-0.08, 0, -0.05), (0, 0.08, 0.05), (0, -0.08, -0.05)):
            moved = goals.copy()
            moved[:, 0] += dx
            moved[:, 1] += dy
            moved[:, 3 if self.embodiments[robot].kind == "drone" else 2] += dyaw
            ok = self.visible(robot, moved)[:, t_i] & ~self.visible(robot, moved)[
                :, [i for i in range(len(self.target_names)) if i != t_i]
            ].any(axis=1)
            score += ok & (self.collisions(robot, moved)[0] < 0)
        # Travel time at the embodiment's top speed, plus the turn onto the path: the expert has ~1.4 s to arrive.
        emb = self.embodiments[robot]
        travel = np.linalg.norm(goals[:, :2] - start[:2], axis=1)
        yaw = start[3] if emb.kind == "drone" else start[2]
        path_turn = np.abs(wrap_angle(np.arctan2(goals[:, 1] - start[1], goals[:, 0] - start[0]) - yaw))
        turn = 0.0 if emb.kind == "drone" else path_turn / emb.max_turn_rate
        seconds = travel / emb.max_speed * 1.4 + turn
        best = np.flatnonzero(score == score.max())
        quick = best[seconds[best] < 1.1]
        pool = quick if quick.size else best[np.argsort(seconds[best])[: max(1, len(best) // 8)]]
        return goals[int(rng.choice(pool))]

    def controller(self, robot, ws, intent, rng) -> Policy:
        if intent.phase != "monitoring" or intent.target not in self.target_names:
            raise SimError(f"{robot}: the monitoring world has no expert for {intent.key()!r}")
        start = ws.robot_state(robot)
        goal = self.choose_goal(robot, start, intent.target, rng)
        kind = self.embodiments[robot].kind
        gains = GoToGains.sample(rng)
        lateral_first = rng.random() < 0.5  # a drone either climbs first or flies and climbs together
        target_xy = self.target_xyz[self.target_names.index(intent.target), :2]
        aim = rng.uniform(-0.1, 0.1)  # where in the image the expert keeps the target

        def facing(s: np.ndarray) -> float:
            return float(np.arctan2(target_xy[1] - s[1], target_xy[0] - s[0])) + aim

        def policy(t: int, s: np.ndarray) -> np.ndarray:
            if kind == "drone":
                v = point_to(goal[:3], s[:3], gains.k_dist)
                if lateral_first and t < 4:
                    v[:2] *= 0.3
                return np.array([*v, gains.k_turn * float(wrap_angle(facing(s) - s[3]))])
            v, w = unicycle_to_pose(s[0], s[1], s[2], goal[:2], facing(s), gains)
            extra = [gains.k_dist * (goal[3] - s[3])] if len(s) > 3 else []
            return np.array([v, w, *extra])

        return policy
