"""The team world (Fig. 3): seven robots, areas M1-M4, I1-I3, D1-D2 and a pool; outcomes from executed motion."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iail_data.intent import Intent
from iail_data.sim.geometry import Rect, rotation_2d, to_local_frame, wrap_angle
from iail_data.sim.perception import HELD_ITEM
from iail_data.sim.state import CARRIED, DELIVERED, HELD, PLACED, ItemState, WorldState
from iail_data.sim.team_demo import DemoStep, team_demonstration
from iail_data.sim.team_experts import team_controller
from iail_data.sim.team_tasks import sample_team_task, team_intents_in
from iail_data.sim.world import BatchExecution, Execution, Policy, SimError, World, invalid_intent, none_intent

GRASP_RADIUS = 0.06  # gripper centre to item centre when the fingers close
BASKET_RADIUS = 0.22  # horizontal distance from the basket centre for a release to land in it
BASKET_DEPTH = (0.0, 0.35)  # how far above the basket rim a release still lands in it
LIFT = 0.05
DROPPED = "dropped"


@dataclass(frozen=True)
class Hand:
    """A gripper of a robot: where its position, grip and holding flag sit in the state, and in which frame."""

    name: str
    pos: slice
    grip: int
    holding: int
    frame: str  # "base" (fixed arm) or "body" (mobile manipulator)
    shoulder: np.ndarray
    reach: float


class _Runs:
    """What the executor tracks per run besides its states: the world as its events left it, the items it grasped
    and handed over, and why it became invalid (the first reason)."""

    def __init__(self, ws: WorldState, n: int):
        self.worlds = [ws] * n  # a WorldState is immutable: an event replaces a run's entry
        self.grasped: list[list[str]] = [[] for _ in range(n)]
        self.handed: list[list[str]] = [[] for _ in range(n)]
        self.invalid: list[str | None] = [None] * n


class TeamWorld(World):
    """Steps one robot at a time through a shared world state; the others stand where the state says they are."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        f = self.file
        self.floor = Rect(*f.floor)
        self.obstacles = [(o.name, Rect(*o.rect, z_low=o.z[0], z_high=o.z[1]), o.water) for o in f.obstacles]
        self.monitor_points = {n: np.array(a.position) for n, a in f.areas.items() if a.kind == "monitoring"}
        self.item_areas = {n: a for n, a in f.areas.items() if a.kind == "items"}
        self.deliveries = {n: a for n, a in f.areas.items() if a.kind == "delivery"}
        self.basket_robots = [r for r, e in f.robots.items() if e.carrier == "basket"]
        self.arms = [r for r, e in f.robots.items() if e.handover_spot is not None]
        self.hands = {r: self._hands_of(r) for r in self.robots}
        # What is computed noise-free from the world file alone (scenarios and their expert chains, `scenarios.py`):
        # the copies `with_noise` and `with_driver` make share this dict, and the answers hold for them too.
        self.noise_free_memo: dict[tuple, object] = {}

    def _hands_of(self, robot: str) -> list[Hand]:
        emb = self.embodiments[robot]
        match emb.kind:
            case "mobile_manipulator":
                return [Hand("hand", slice(3, 6), 6, 7, "body", np.asarray(emb.shoulder), emb.reach)]
            case "fixed_arm":
                return [Hand("hand", slice(0, 3), 3, 4, "base", np.asarray(emb.shoulder), emb.reach)]
            case "dual_arm":
                return [
                    Hand("left", slice(0, 3), 3, 4, "base", np.asarray(emb.left_shoulder), emb.reach),
                    Hand("right", slice(5, 8), 8, 9, "base", np.asarray(emb.right_shoulder), emb.reach),
                ]
        return []

    # -- frames ----------------------------------------------------------------------------------------------------
    def base_pose(self, robot: str) -> np.ndarray:
        base = self.entry(robot).base
        if base is None:
            raise SimError(f"{robot}: has no fixed base in {self.path}")
        return np.asarray(base, dtype=float)

    def hand_world(self, robot: str, hand: Hand, state: np.ndarray) -> np.ndarray:
        local = state[hand.pos]
        if hand.frame == "base":
            bx, by, bz, byaw = self.base_pose(robot)
            xy = np.array([bx, by]) + rotation_2d(byaw) @ local[:2]
            return np.array([xy[0], xy[1], bz + local[2]])
        xy = state[:2] + rotation_2d(state[2]) @ local[:2]
        return np.array([xy[0], xy[1], local[2]])

    def world_to_hand_frame(self, robot: str, hand: Hand, point: np.ndarray, state: np.ndarray) -> np.ndarray:
        """A world point in the frame the hand is commanded in (base frame, or body frame for a mobile base)."""
        if hand.frame == "base":
            bx, by, bz, byaw = self.base_pose(robot)
            xy = to_local_frame(point[:2], np.array([bx, by]), byaw)
            return np.array([xy[0], xy[1], point[2] - bz])
        xy = to_local_frame(point[:2], state[:2], state[2])
        return np.array([xy[0], xy[1], point[2]])

    def basket_world(self, robot: str, state: np.ndarray) -> np.ndarray:
        return np.array([state[0], state[1], self.entry(robot).basket_height])

    def camera_world(self, robot: str, states: np.ndarray) -> np.ndarray:
        """Camera positions (..., 3) of the robot's sight camera at states (..., ds)."""
        entry = self.entry(robot)
        kind = self.embodiments[robot].kind
        states = np.asarray(states, dtype=float)
        shape = states.shape[:-1]
        if entry.base is not None:
            bx, by, bz, _ = self.base_pose(robot)
            return np.broadcast_to(np.array([bx, by, bz + entry.sight.height]), (*shape, 3)).copy()
        if kind == "drone":
            z = states[..., 2] + entry.sight.height
        elif kind in ("carrier_biped", "wheeled_biped"):
            z = states[..., 3] + entry.sight.height
        else:
            z = np.full(shape, entry.sight.height)
        return np.stack([states[..., 0], states[..., 1], z], -1)

    def headings(self, robot: str, states: np.ndarray) -> np.ndarray:
        states = np.asarray(states, dtype=float)
        if self.entry(robot).base is not None:
            return np.full(states.shape[:-1], self.base_pose(robot)[3])
        return states[..., 3] if self.embodiments[robot].kind == "drone" else states[..., 2]

    # -- geometry checks -------------------------------------------------------------------------------------------
    def collision(self, robot: str, state: np.ndarray) -> str | None:
        """Why this state is invalid (a collision, leaving the workspace), or None."""
        return next((reason for reason, hit in self._collision_tests(robot, np.asarray(state)[None]) if hit[0]), None)

    def _collision_tests(self, robot: str, states: np.ndarray) -> list[tuple[str, np.ndarray]]:
        """Each way states (B, ds) can be invalid, in the order `collision` names the first: (reason, which ones)."""
        entry = self.entry(robot)
        kind = self.embodiments[robot].kind
        if entry.base is not None or kind == "boat":
            return []  # bolted down, or held in the water by the pool walls
        xy = states[:, :2]
        if kind == "drone":
            z = states[:, 2]
            tests = [
                ("flew out of the room", ~self.floor.contains(xy)),
                ("hit the floor", z < 0.15),
                ("hit the ceiling", z > self.file.ceiling),
            ]
            return tests + [
                (f"collision with {name}", rect.contains(xy, entry.radius) & (z < rect.z_high + 0.1))
                for name, rect, water in self.obstacles
                if not water
            ]
        tests = []
        if entry.workspace is not None:
            tests.append(("left its workspace", ~Rect(*entry.workspace).contains(xy)))
        return tests + [
            ("drove into the pool" if water else f"collision with {name}", rect.contains(xy, entry.radius))
            for name, rect, water in self.obstacles
        ]

    def free_space(self, robot: str, xy: np.ndarray, margin: float = 0.05) -> np.ndarray:
        """Whether a mobile robot may stand at points xy (..., 2) (used by experts when planning paths)."""
        xy = np.asarray(xy, dtype=float)
        entry = self.entry(robot)
        ok = np.ones(xy.shape[:-1], dtype=bool)
        if entry.workspace is not None:
            ok &= Rect(*entry.workspace).contains(xy, margin=-margin)
        if self.embodiments[robot].kind == "drone":
            return ok & self.floor.contains(xy, margin=-margin)
        for _, rect, _ in self.obstacles:
            ok &= ~rect.contains(xy, entry.radius + margin)
        return ok

    def _walled(self, robot: str) -> bool:
        """Whether walls stop this robot's body (`constrain`): only the boat's hull, at the pool's."""
        return self.embodiments[robot].kind == "boat"

    def constrain(self, robot: str, state: np.ndarray) -> np.ndarray:
        """The boat's hull stops at the pool walls: it cannot leave the water. States (..., ds)."""
        if self._walled(robot):
            pool = Rect(*self.entry(robot).workspace)
            state = state.copy()
            state[..., :2] = pool.clip(state[..., :2], self.entry(robot).radius)
        return state

    def plan_states(self, robot: str, ws: WorldState, actions: np.ndarray) -> np.ndarray:
        return self._plan_states_all(robot, ws, np.asarray(actions)[None])[0]

    def _plan_states_all(self, robot: str, ws: WorldState, actions: np.ndarray) -> np.ndarray:
        """`plan_states` of B plans (B, H, da) at once: (B, H+1, ds)."""
        emb, dt = self.embodiments[robot], self.dt(robot)
        s0 = np.broadcast_to(ws.robot_state(robot), (len(actions), self.spec(robot).state_dim))
        if not self._walled(robot):
            return emb.rollout(s0, actions, dt)
        states = np.empty((len(actions), actions.shape[1] + 1, s0.shape[1]))
        states[:, 0] = s0
        for t in range(actions.shape[1]):  # step by step: the wall stops the hull before the next command
            states[:, t + 1] = self.constrain(robot, emb.step(states[:, t], actions[:, t], dt))
        return states

    def sees(self, robot: str, states: np.ndarray) -> dict[str, np.ndarray]:
        """Per monitoring point, whether it is in view at each of the states (..., ds): range, field of view."""
        sight = self.entry(robot).sight
        out: dict[str, np.ndarray] = {}
        if sight is None:
            return out
        cams = self.camera_world(robot, states)
        yaws = self.headings(robot, states)
        for name, p in self.monitor_points.items():
            d = p - cams
            dist = np.linalg.norm(d, axis=-1)
            bearing = np.abs(wrap_angle(np.arctan2(d[..., 1], d[..., 0]) - yaws))
            elevation = np.arctan2(d[..., 2], np.hypot(d[..., 0], d[..., 1]))
            out[name] = (dist <= sight.range) & (bearing <= sight.fov) & (np.abs(elevation + sight.pitch) <= sight.vfov)
        return out

    def arm_holding_near(self, ws: WorldState, basket_xyz: np.ndarray) -> tuple[str, ItemState] | None:
        """An arm in the world holding an item whose holding hand can reach this basket position."""
        for arm in self.arms:
            if arm not in ws.robots:
                continue
            state = ws.robot_state(arm)
            for hand in self.hands[arm]:
                if state[hand.holding] < 0.5:
                    continue
                local = self.world_to_hand_frame(arm, hand, basket_xyz + np.array([0, 0, 0.15]), state)
                if np.linalg.norm(local - hand.shoulder) <= hand.reach - 0.02:
                    item = ws.held_by(f"{arm}:{hand.name}")
                    if item is not None:
                        return arm, item
        return None

    def _delivery_area(self, xy: np.ndarray) -> str | None:
        for name, area in self.deliveries.items():
            if np.linalg.norm(xy - np.asarray(area.position[:2])) <= area.radius:
                return name
        return None

    # -- the executor and oracle ---------------------------------------------------------------------------------
    def _simulate(self, robot, ws, policy: Policy, rng, actuator_noise):
        emb = self.embodiments[robot]
        spec = self.spec(robot)
        dt = self.dt(robot)
        h = spec.horizon
        states = np.empty((h + 1, spec.state_dim))
        states[0] = ws.robot_state(robot)
        actions = np.empty((h, spec.action_dim))
        noise = self.actuator_noise_for(robot, rng, actions.shape, actuator_noise)
        runs = _Runs(ws, 1)
        for t in range(h):
            # Recorded as sent: a P-controller's 11 rad/s turn and the 3 rad/s the limit lets through do the same, and
            # a generator trained on the raw number would spend its capacity on values that have no effect.
            actions[t] = emb.saturate(policy(t, states[t]))
            applied = actions[t] if noise is None else actions[t] + noise[t]
            s = self.constrain(robot, emb.step(states[t][None], applied[None], dt)[0])
            s = self._run_events(robot, runs, 0, t, states[t], s)
            self._run_invalid(runs, 0, t, self.collision(robot, s))
            states[t + 1] = s
        return states, actions, self._finish(robot, ws, runs, 0, states)

    def execute_batch(self, robot, ws, actions, rng=None) -> BatchExecution:
        """Execute B sequences from one start, all B stepped together: the same numbers as B `execute` calls in turn,
        noise included (each run draws its noise from `rng` in the order `execute` would). Only the runs whose grip
        opens or closes in a frame, or whose body collides, go through per-run Python there; those are few."""
        actions = self._check_batch(robot, actions)
        noise, sensed = self._batch_noise(robot, len(actions), rng)
        return self._execute_all(robot, ws, actions, noise, sensed)

    def execute_alike(self, robot, ws, actions, seed: int) -> BatchExecution:
        """Execute B sequences, each as `execute` would with a fresh `np.random.default_rng(seed)`: alternative plans
        compared under one and the same disturbance. Stepped together, as `execute_batch`."""
        actions = self._check_batch(robot, actions, "execute_alike")
        noise, sensed = self._batch_noise(robot, 1, np.random.default_rng(seed))
        b = len(actions)
        if noise is not None:
            noise = np.broadcast_to(noise, (b, *noise.shape[1:]))
        if sensed is not None:
            sensed = np.broadcast_to(sensed, (b, *sensed.shape[1:]))
        return self._execute_all(robot, ws, actions, noise, sensed)

    def _check_batch(self, robot: str, actions: np.ndarray, method: str = "execute_batch") -> np.ndarray:
        actions = np.asarray(actions, dtype=float)
        spec = self.spec(robot)
        if actions.ndim != 3 or actions.shape[2] != spec.action_dim or actions.shape[1] < spec.horizon:
            raise SimError(f"{robot}: {method} wants (B, {spec.horizon}, {spec.action_dim}), got {actions.shape}")
        if not np.isfinite(actions).all():
            raise SimError(f"{robot}: actions contain non-finite values")
        return actions

    def _execute_all(self, robot, ws, actions, noise, sensed) -> BatchExecution:
        """The batched executor: runs (B, H, da) from `ws` with actuator noise (B, H, da) and, for a tracking driver,
        sensing noise (B, H, ds) (None: none)."""
        spec = self.spec(robot)
        h = spec.horizon
        b = len(actions)
        emb, dt = self.embodiments[robot], self.dt(robot)
        tracking = sensed is not None
        reference = self._plan_states_all(robot, ws, actions[:, :h]) if tracking else None
        states = np.empty((b, h + 1, spec.state_dim))
        states[:, 0] = ws.robot_state(robot)
        runs = _Runs(ws, b)
        for t in range(h):
            if tracking:
                command = emb.track(states[:, t] + sensed[:, t], reference[:, t], actions[:, t], dt, self.tracking_gain)
            else:
                command = actions[:, t]
            applied = emb.saturate(command)
            if noise is not None:
                applied = applied + noise[:, t]
            s = self.constrain(robot, emb.step(states[:, t], applied, dt))
            self._frame_events(robot, runs, t, states[:, t], s)
            states[:, t + 1] = s
        executions = [self._finish(robot, ws, runs, k, states[k]) for k in range(b)]
        return BatchExecution(robot, [e.intent for e in executions], states, [e.reason for e in executions])

    def _batch_noise(self, robot: str, b: int, rng) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Actuator noise (B, H, da) and, with a tracking driver, sensing noise (B, H, ds), drawn run by run in the
        order `execute` draws them (its actuator noise first, then one sensed state per frame), so that a batch's
        runs are the runs `execute` makes one after another."""
        spec = self.spec(robot)
        h = spec.horizon
        if rng is None or self.actuator_noise == 0:
            return None, None
        tracking = self.tracking_gain != 0
        sense = tracking and self.sensor_noise != 0
        noise = np.empty((b, h, spec.action_dim))
        sensed = np.zeros((b, h, spec.state_dim)) if tracking else None
        for k in range(b):
            noise[k] = self.actuator_noise_for(robot, rng, (h, spec.action_dim), self.actuator_noise)
            if sense:
                sensed[k] = rng.normal(scale=0.003 * self.sensor_noise, size=(h, spec.state_dim))
        return noise, sensed

    def _frame_events(self, robot: str, runs: _Runs, t: int, before: np.ndarray, after: np.ndarray) -> None:
        """Frame t's grasps, handovers, drops and collisions of every run (states (B, ds) before and after the step;
        `after` is updated in place where an event changes a run's state). Only the runs whose grip opened or closed,
        or whose body may collide, go through the per-run checks."""
        changed = np.zeros(len(after), dtype=bool)
        for hand in self.hands[robot]:
            changed |= (before[:, hand.grip] > 0.5) != (after[:, hand.grip] > 0.5)
        for k in np.flatnonzero(changed):
            after[k] = self._run_events(robot, runs, k, t, before[k], after[k])
        tests = self._collision_tests(robot, after)
        if tests:
            for k in np.flatnonzero(np.logical_or.reduce([hit for _, hit in tests])):
                self._run_invalid(runs, k, t, next(reason for reason, hit in tests if hit[k]))

    def _run_events(self, robot: str, runs: _Runs, k: int, t: int, before: np.ndarray, after: np.ndarray) -> np.ndarray:
        """Run k's grasp, handover or drop at frame t, if any (states (ds,) before and after the step): its state
        after the event."""
        runs.worlds[k], after, event = self._hand_events(robot, runs.worlds[k], before, after)
        if event is not None:
            kind, uid = event
            if kind == "grasp":
                runs.grasped[k].append(uid)
            elif kind == "handover":
                runs.handed[k].append(uid)
            else:
                self._run_invalid(runs, k, t, f"dropped the {runs.worlds[k].item(uid).instance}")
        return after

    @staticmethod
    def _run_invalid(runs: _Runs, k: int, t: int, reason: str | None) -> None:
        """Run k became invalid at frame t for `reason` (None: it did not); the first reason stays."""
        if reason is not None and runs.invalid[k] is None:
            runs.invalid[k] = f"{reason} at frame {t + 1}"

    def _finish(self, robot: str, start: WorldState, runs: _Runs, k: int, states: np.ndarray) -> Execution:
        """Run k's execution once its frames are done: held items follow the hands, and the oracle's verdict."""
        cur = self._carry_held_items(robot, runs.worlds[k].with_robot(robot, states[-1]), states[-1])
        intent, cur, reason = self._judge(robot, start, cur, states, runs.grasped[k], runs.handed[k], runs.invalid[k])
        return Execution(robot, intent, states, cur, reason)

    def _hand_events(self, robot: str, ws: WorldState, before: np.ndarray, after: np.ndarray):
        """Grip closing next to a free item picks it up; opening over an empty basket hands it over; else drops."""
        for hand in self.hands[robot]:
            was, now = before[hand.grip] > 0.5, after[hand.grip] > 0.5
            holder = f"{robot}:{hand.name}"
            if not was and now and after[hand.holding] < 0.5:
                p = self.hand_world(robot, hand, after)
                free = [it for it in ws.items if it.status == PLACED]
                if free:
                    d = [np.linalg.norm(np.asarray(it.position) - p) for it in free]
                    k = int(np.argmin(d))
                    if d[k] <= GRASP_RADIUS:
                        it = free[k]
                        ws = ws.with_item(ItemState(it.uid, it.instance, it.place, it.position, it.yaw, HELD, holder))
                        after = after.copy()
                        after[hand.holding] = 1.0
                        return ws, after, ("grasp", it.uid)
            elif was and not now and after[hand.holding] > 0.5:
                it = ws.held_by(holder)
                after = after.copy()
                after[hand.holding] = 0.0
                if it is None:
                    continue
                p = self.hand_world(robot, hand, after)
                for b in self.basket_robots:
                    if b == robot or b not in ws.robots:
                        continue
                    bstate = ws.robot_state(b)
                    basket = self.basket_world(b, bstate)
                    dz = p[2] - basket[2]
                    if (
                        np.linalg.norm(p[:2] - basket[:2]) <= BASKET_RADIUS
                        and BASKET_DEPTH[0] <= dz <= BASKET_DEPTH[1]
                        and bstate[-1] < 0.5
                    ):
                        bstate[-1] = 1.0
                        ws = ws.with_robot(b, bstate).with_item(
                            ItemState(it.uid, it.instance, it.place, tuple(basket), it.yaw, CARRIED, b)
                        )
                        return ws, after, ("handover", it.uid)
                ws = ws.with_item(ItemState(it.uid, it.instance, "floor", (p[0], p[1], 0.0), it.yaw, DROPPED, None))
                return ws, after, ("drop", it.uid)
        return ws, after, None

    def _carry_held_items(self, robot: str, ws: WorldState, state: np.ndarray) -> WorldState:
        for hand in self.hands[robot]:
            it = ws.held_by(f"{robot}:{hand.name}")
            if it is not None and it.status == HELD:
                p = self.hand_world(robot, hand, state)
                ws = ws.with_item(ItemState(it.uid, it.instance, it.place, tuple(p), it.yaw, HELD, it.holder))
        if self.entry(robot).carrier == "basket":
            it = ws.held_by(robot)
            if it is not None:
                ws = ws.with_item(
                    ItemState(
                        it.uid, it.instance, it.place, tuple(self.basket_world(robot, state)), it.yaw, CARRIED, robot
                    )
                )
        return ws

    def _judge(self, robot, start: WorldState, ws: WorldState, states, grasped, handed, invalid):
        entry = self.entry(robot)
        final = states[-1]
        if invalid is not None:
            return invalid_intent(), ws, invalid
        if handed:
            item = self.catalogue.get(ws.item(handed[-1]).instance).ref()
            return Intent(phase="complete_handover", item=item), ws, ""
        if entry.carrier is not None and entry.base is None:
            place = self._delivery_area(final[:2])
            if place is not None and self._delivery_area(states[0][:2]) != place:
                carried = ws.held_by(robot) if entry.carrier == "basket" else ws.held_by(f"{robot}:hand")
                # Arriving with nothing delivers nothing: counted as a delivery to the place, an empty-handed trip
                # was labelled "deliver the item to D2", lay beside real deliveries in the intention space, and won
                # the team's delivery step for a robot that held nothing (Fig. 3D: Diablo, while Pepper held the cup).
                if carried is None:
                    return none_intent(), ws, f"reached {place} carrying nothing"
                item = self.catalogue.get(carried.instance).ref()
                ws = ws.with_item(
                    ItemState(carried.uid, carried.instance, place, carried.position, carried.yaw, DELIVERED, None)
                )
                cleared = ws.robot_state(robot)
                cleared[-1] = 0.0  # basket_load or holding
                ws = ws.with_robot(robot, cleared)
                return Intent(phase="delivery", place=place, item=item), ws, ""
        for uid in reversed(grasped):
            it = ws.item(uid)
            if it.status == HELD and it.holder and it.holder.startswith(robot + ":"):
                slot_z = start.item(uid).position[2]
                if it.position[2] >= slot_z + LIFT:
                    ref = self.catalogue.get(it.instance).ref()
                    return Intent(phase="picking", place=it.place, item=ref), ws, ""
                return none_intent(), ws, "grasped but not lifted"
        if entry.carrier == "basket" and final[-1] < 0.5:
            basket = self.basket_world(robot, final)
            partner_end = self.arm_holding_near(ws, basket)
            partner_start = self.arm_holding_near(start, self.basket_world(robot, states[0]))
            if partner_end is not None and partner_start is None:
                item = self.catalogue.get(partner_end[1].instance).ref()
                return Intent(phase="prepare_handover", item=item), ws, ""
        seen = self.sees(robot, states[-self.file.hold_frames :])
        watched = [name for name, ok in seen.items() if ok.all()]
        if watched:
            cam = self.camera_world(robot, final)
            name = min(watched, key=lambda n: np.linalg.norm(self.monitor_points[n] - cam))
            return Intent(phase="monitoring", place=name), ws, ""
        return none_intent(), ws, "nothing achieved"

    # -- perception --------------------------------------------------------------------------------------------------
    def perceive(self, robot, ws, robot_state, rng, noise):
        return self.perceive_frames(robot, ws, np.asarray(robot_state, dtype=float)[None], rng, noise)[0]

    def perceive_frames(self, robot, ws, states, rng, noise):
        """The context blocks the robot's spec lists, at every state (T, ds) -> (T, context_dim)."""
        spec = self.spec(robot)
        t = len(states)
        blocks = []
        for block in spec.context:
            match block.name:
                case "items":
                    blocks.append(self._perceive_items(robot, ws, states, rng, noise))
                case "held_item" | "basket_item":
                    blocks.append(self._perceive_held(robot, ws, t, rng, noise))
                case "handover_partner":
                    blocks.append(self._perceive_partner(robot, ws, t, rng, noise))
                case "handover_partners":
                    blocks.append(self._perceive_spots(robot, ws, states, rng, noise))
                case other:
                    raise SimError(f"{robot}: the team world cannot perceive context block {other!r}")
        return np.concatenate(blocks, axis=1) if blocks else np.zeros((t, 0))

    def _local(self, robot: str, states: np.ndarray, points: np.ndarray) -> np.ndarray:
        """World points (n, 3) in the robot's base frame (fixed base) or body frame (mobile): (T, n, 3)."""
        if self.entry(robot).base is not None:
            bx, by, bz, byaw = self.base_pose(robot)
            xy = to_local_frame(points[:, :2], np.array([bx, by]), byaw)
            local = np.concatenate([xy, points[:, 2:3] - bz], axis=1)
            return np.broadcast_to(local, (len(states), *local.shape))
        xy = to_local_frame(points[None, :, :2], states[:, None, :2], states[:, None, 2])
        return np.concatenate([xy, np.broadcast_to(points[None, :, 2:3], (*xy.shape[:2], 1))], axis=-1)

    def _perceive_items(self, robot, ws, states, rng, noise):
        slots = []
        for area in self.entry(robot).sees:
            n = len(self.item_areas[area].slots)
            by_slot = {it.uid: it for it in ws.items if it.status == PLACED and it.place == area}
            for k in range(n):
                slots.append(by_slot.get(f"{area}/{k}"))
        xyz = np.array([it.position if it else (0.0, 0.0, 0.0) for it in slots], dtype=float)
        present = np.array([1.0 if it else 0.0 for it in slots])
        looks = np.array([self.catalogue.get(it.instance).appearance if it else np.zeros(6) for it in slots])
        camera = self.cameras[robot]
        t = len(states)
        pos = camera.positions(self._local(robot, states, xyz), rng, noise)
        look = camera.appearance(np.broadcast_to(looks, (t, *looks.shape)), rng, noise)
        block = np.concatenate([pos, look, np.ones((t, len(slots), 1))], axis=-1) * present[None, :, None]
        return block.reshape(t, -1)

    def _perceive_held(self, robot, ws, t, rng, noise):
        if self.entry(robot).carrier == "basket":
            it = ws.held_by(robot)
        else:
            it = next((x for h in self.hands[robot] if (x := ws.held_by(f"{robot}:{h.name}")) is not None), None)
        if it is None:
            return np.zeros((t, HELD_ITEM))
        look = self.cameras[robot].appearance(
            np.broadcast_to(self.catalogue.get(it.instance).appearance, (t, 6)), rng, noise
        )
        return np.concatenate([look, np.ones((t, 1))], axis=1)

    def _perceive_partner(self, robot, ws, t, rng, noise):
        reach = max(h.reach for h in self.hands[robot])
        bx, by, _, _ = self.base_pose(robot)
        for b in self.basket_robots:
            if b in ws.robots:
                basket = self.basket_world(b, ws.robot_state(b))
                if np.hypot(basket[0] - bx, basket[1] - by) <= reach + 0.3:
                    local = np.broadcast_to(self._local(robot, np.zeros((1, 3)), basket[None])[0, 0, :2], (t, 2))
                    if rng is not None and noise > 0:
                        local = local + rng.normal(scale=0.01 * noise, size=(t, 2))
                    return np.concatenate([local, np.ones((t, 1))], axis=1)
        return np.zeros((t, 3))

    def _perceive_spots(self, robot, ws, states, rng, noise):
        out = []
        t = len(states)
        for arm in self.arms:
            if arm not in ws.robots:
                out.append(np.zeros((t, 3)))
                continue
            spot = np.asarray(self.entry(arm).handover_spot, dtype=float)
            local = to_local_frame(spot[None], states[:, :2], states[:, 2])
            if rng is not None and noise > 0:
                local = local + rng.normal(scale=0.02 * noise, size=(t, 2))
            holding = any(ws.robot_state(arm)[h.holding] > 0.5 for h in self.hands[arm])
            out.append(np.concatenate([local, np.full((t, 1), 1.0 if holding else 0.0)], axis=1))
        return np.concatenate(out, axis=1)

    # -- start states ----------------------------------------------------------------------------------------------
    def home_state(self, robot: str, rng: np.random.Generator) -> np.ndarray:
        """A random start pose from the robot's home ranges that collides with nothing."""
        emb = self.embodiments[robot]
        entry = self.entry(robot)
        for _ in range(200):
            s = np.zeros(len(emb.state_names))
            for key, (lo, hi) in entry.home.items():
                s[emb.state_names.index(key)] = rng.uniform(lo, hi)
            if self.collision(robot, s) is None:
                return s
        raise SimError(f"{self.path}: robots.{robot}.home has no collision-free pose")

    def place_items(self, rng: np.random.Generator, chosen: dict[str, list[str]] | None = None) -> list[ItemState]:
        """Items on every item area: a fixed set (shuffled over the slots) or `count` drawn from the area's list."""
        items: list[ItemState] = []
        for name, area in self.item_areas.items():
            if chosen and name in chosen:
                names = list(chosen[name])
            elif area.count is None:
                names = list(rng.permutation(area.items))
            else:
                names = list(rng.choice(area.items, size=area.count, replace=False))
            for k, inst in enumerate(names):
                x, y, z = area.slots[k]
                jx, jy = rng.uniform(-area.jitter, area.jitter, 2)
                items.append(ItemState(f"{name}/{k}", str(inst), name, (x + jx, y + jy, z), float(rng.uniform(-1, 1))))
        return items

    def initial_state(self, rng, scenario=None) -> WorldState:
        """All robots at home with items drawn; with a scenario, the learner team and the scenario's items."""
        if scenario is not None:
            return scenario_world_state(self, scenario, rng, "learner")
        return WorldState(robots={r: self.home_state(r, rng) for r in self.robots}, items=tuple(self.place_items(rng)))

    def state_for(
        self,
        robots: list[str],
        rng: np.random.Generator,
        items: dict[str, list[str]] | None = None,
        info: dict | None = None,
    ) -> WorldState:
        return WorldState(
            robots={r: self.home_state(r, rng) for r in robots},
            items=tuple(self.place_items(rng, items)),
            info=dict(info or {}),
        )

    # -- experts -----------------------------------------------------------------------------------------------------
    def sample_task(self, robot, rng):
        return sample_team_task(self, robot, rng)

    # -- scenarios -----------------------------------------------------------------------------------------------
    def scenario_state(self, scenario, rng: np.random.Generator, team: str) -> WorldState:
        """The world a scenario sets up for one team: its robots (minus a removed learner), the scenario's items."""
        members = [r for r in self.file.teams[team] if r != getattr(scenario, "removed", None)]
        return self.state_for(members, rng, items=scenario.items, info={"scenario": scenario.id, "team": team})

    def demonstration(self, scenario, rng: np.random.Generator) -> list[DemoStep]:
        """The demonstrator team's five steps (monitor, pick, prepare handover, complete handover, deliver)."""
        return team_demonstration(self, scenario, rng)

    def intents_in(self, robot, ws):
        return team_intents_in(self, robot, ws)

    def controller(self, robot, ws, intent, rng) -> Policy:
        return team_controller(self, robot, ws, intent, rng)


def scenario_world_state(world: TeamWorld, scenario, rng: np.random.Generator, team: str) -> WorldState:
    """The world a scenario sets up for one team (see `TeamWorld.scenario_state`)."""
    return world.scenario_state(scenario, rng, team)
