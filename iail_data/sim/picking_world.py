"""The picking world (Fig. 5): UR5 arms grasp items by forward kinematics, gripper timing and jaw alignment."""

from __future__ import annotations

import numpy as np

from iail_data.intent import Intent
from iail_data.sim.geometry import wrap_half_turn
from iail_data.sim.perception import item_slots_block
from iail_data.sim.state import PLACED, ItemState, WorldState
from iail_data.sim.ur5 import READY_POSE, forward_kinematics, inverse_kinematics, tool_yaw
from iail_data.sim.world import BatchExecution, Execution, Policy, SimError, World, invalid_intent, none_intent

GRASP_RADIUS = 0.03
GRASP_DZ = 0.025
JAW_TOLERANCE = 0.3  # radians between the jaws' axis and the item's grasp axis
LIFT = 0.05
TOOL_DOWN = -0.9  # tool z axis . world z


class PickingWorld(World):
    """Each arm owns a table (items in its base frame); the oracle reads grasps off the executed joint states."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        if self.file.table is None:
            raise SimError(f"{self.path}: a picking world needs a 'table' section")
        self.table = self.file.table
        self.grasp_z = self.table.surface_z + self.table.grasp_height

    def place(self, robot: str) -> str:
        return f"table_{robot}"

    # -- start states --------------------------------------------------------------------------------------------
    def _place_items(self, robot: str, rng: np.random.Generator, instances: list[str] | None = None) -> list[ItemState]:
        t = self.table
        items = instances or list(rng.choice(self.entry(robot).items, size=t.items_per_episode, replace=False))
        positions: list[np.ndarray] = []
        while len(positions) < len(items):
            p = np.array([rng.uniform(*t.x), rng.uniform(*t.y)])
            if all(np.linalg.norm(p - q) >= t.min_separation for q in positions):
                positions.append(p)
        return [
            ItemState(
                uid=f"{robot}/{k}",
                instance=str(inst),
                place=self.place(robot),
                position=(float(p[0]), float(p[1]), float(self.grasp_z)),
                yaw=float(rng.uniform(-np.pi / 2, np.pi / 2)),
            )
            for k, (inst, p) in enumerate(zip(items, positions, strict=True))
        ]

    def initial_state(self, rng: np.random.Generator, scenario: object | None = None) -> WorldState:
        """Every arm near its ready pose with four of its own items on its table; `scenario` may fix the items as
        {robot: [instance, ...]}."""
        robots, items = {}, []
        for r in self.robots:
            q = READY_POSE + rng.uniform(-0.2, 0.2, 6)
            robots[r] = np.concatenate([q, [0.0]])
            fixed = scenario.get(r) if isinstance(scenario, dict) else None
            items.extend(self._place_items(r, rng, fixed))
        return WorldState(robots=robots, items=tuple(items))

    # -- perception ----------------------------------------------------------------------------------------------
    def perceive(self, robot, ws, robot_state, rng, noise):
        items = [it for it in ws.items if it.place == self.place(robot)]
        camera = self.cameras[robot]
        n = self.table.items_per_episode
        xyz = np.zeros((n, 3))
        yaw = np.zeros(n)
        looks = np.zeros((n, 6))
        present = np.zeros(n)
        for k, it in enumerate(items[:n]):
            if it.status == PLACED:
                xyz[k], yaw[k], present[k] = it.position, it.yaw, 1.0
                looks[k] = self.catalogue.get(it.instance).appearance
        block = item_slots_block(camera, xyz, looks, present, rng, noise).reshape(n, -1)
        block[:, 2] = camera.yaws(yaw, rng, noise) * present  # (x, y, yaw): the table is flat, z carries no news
        return block.ravel()

    # -- oracle --------------------------------------------------------------------------------------------------
    def judge(self, robot: str, ws: WorldState, states: np.ndarray) -> tuple[list[Intent], list[str], list[int]]:
        """Intents of executed joint-state sequences (B, H+1, 7); also which item (index into its table) was lifted."""
        items = [it for it in ws.items if it.place == self.place(robot) and it.status == PLACED]
        pos, rot = forward_kinematics(states[..., :6])
        grip = states[..., 6] > 0.5
        closing = ~grip[:, :-1] & grip[:, 1:]  # (B, H)
        has_close = closing.any(axis=1)
        t_close = np.argmax(closing, axis=1) + 1
        b_idx = np.arange(states.shape[0])
        p_c, r_c = pos[b_idx, t_close], rot[b_idx, t_close]
        item_xyz = np.array([it.position for it in items]) if items else np.zeros((0, 3))
        item_yaw = np.array([it.yaw for it in items])
        d_xy = np.linalg.norm(p_c[:, None, :2] - item_xyz[None, :, :2], axis=-1)  # (B, n)
        d_z = np.abs(p_c[:, None, 2] - item_xyz[None, :, 2])
        jaw = np.abs(wrap_half_turn(tool_yaw(r_c)[:, None] - item_yaw[None]))
        down = r_c[:, 2, 2] < TOOL_DOWN
        ok = (d_xy < GRASP_RADIUS) & (d_z < GRASP_DZ) & (jaw < JAW_TOLERANCE) & down[:, None] & has_close[:, None]
        grasped = (
            np.where(ok.any(axis=1), np.argmin(np.where(ok, d_xy, np.inf), axis=1), -1)
            if items
            else np.full(len(b_idx), -1)
        )
        frames = np.arange(states.shape[1])[None]
        opened_after = (~grip & (frames > t_close[:, None])).any(axis=1)
        into_table = pos[..., 2] < self.table.surface_z - 0.005
        lifted = pos[:, -1, 2] >= self.grasp_z + LIFT
        intents, reasons, which = [], [], []
        for b in range(states.shape[0]):
            if into_table[b].any():
                intents.append(invalid_intent())
                reasons.append(f"gripper hit the table at frame {int(np.argmax(into_table[b]))}")
                which.append(-1)
            elif grasped[b] >= 0 and opened_after[b]:
                intents.append(invalid_intent())
                reasons.append(f"dropped the {items[grasped[b]].instance}")
                which.append(-1)
            elif grasped[b] >= 0 and lifted[b]:
                item = self.catalogue.get(items[grasped[b]].instance).ref()
                intents.append(Intent(phase="picking", item=item))
                reasons.append("")
                which.append(int(grasped[b]))
            else:
                intents.append(none_intent())
                reasons.append("grasped but not lifted" if grasped[b] >= 0 else "nothing grasped")
                which.append(-1)
        return intents, reasons, which

    def _after(self, robot: str, ws: WorldState, states: np.ndarray, which: int) -> WorldState:
        out = ws.with_robot(robot, states[-1])
        if which >= 0:
            items = [it for it in ws.items if it.place == self.place(robot) and it.status == PLACED]
            picked = items[which]
            out = out.with_item(
                ItemState(
                    picked.uid, picked.instance, picked.place, picked.position, picked.yaw, status="held", holder=robot
                )
            )
        return out

    def execute_batch(self, robot, ws, actions, rng=None) -> BatchExecution:
        states = self.driven_batch(robot, ws, actions, rng)
        intents, reasons, _ = self.judge(robot, ws, states)
        return BatchExecution(robot, intents, states, reasons)

    def execute(self, robot, ws, actions, rng=None) -> Execution:
        """Execution through the vectorised rollout (the same numbers as a batch of one)."""
        actions = self._check_actions(robot, actions)
        states = self.driven_rollout(robot, ws.robot_state(robot)[None], actions[None], rng)
        intents, reasons, which = self.judge(robot, ws, states)
        return Execution(robot, intents[0], states[0], self._after(robot, ws, states[0], which[0]), reasons[0])

    def _simulate(self, robot, ws, policy: Policy, rng, actuator_noise):
        emb = self.embodiments[robot]
        spec = self.spec(robot)
        states = np.empty((spec.horizon + 1, spec.state_dim))
        states[0] = ws.robot_state(robot)
        actions = np.empty((spec.horizon, spec.action_dim))
        noise = self.actuator_noise_for(robot, rng, actions.shape, actuator_noise)
        for t in range(spec.horizon):
            # Recorded as sent: a P-controller's 11 rad/s turn and the 3 rad/s the limit lets through do the same, and
            # a generator trained on the raw number would spend its capacity on values that have no effect.
            actions[t] = emb.saturate(policy(t, states[t]))
            applied = actions[t] if noise is None else actions[t] + noise[t]
            states[t + 1] = emb.step(states[t][None], applied[None], self.dt(robot))[0]
        intents, reasons, which = self.judge(robot, ws, states[None])
        return (
            states,
            actions,
            Execution(robot, intents[0], states, self._after(robot, ws, states, which[0]), reasons[0]),
        )

    # -- experts ---------------------------------------------------------------------------------------------------
    def intents_in(self, robot, ws):
        return [
            (Intent(phase="picking", item=self.catalogue.get(it.instance).ref()), 1.0)
            for it in ws.items_at(self.place(robot))
        ]

    def sample_task(self, robot, rng):
        ws = self.initial_state(rng)
        return ws, self.choose_intent(robot, ws, rng)

    def controller(self, robot, ws, intent, rng) -> Policy:
        items = [it for it in ws.items if it.place == self.place(robot) and it.status == PLACED]
        matches = [it for it in items if intent.item is not None and it.instance == intent.item.instance]
        if intent.phase != "picking" or not matches:
            raise SimError(f"{robot}: no {intent.key()!r} on its table to pick")
        item = matches[0]
        q0 = ws.robot_state(robot)[:6]
        jaw_yaw = item.yaw + (np.pi if rng.random() < 0.5 else 0.0)  # either way round: the jaws are symmetric
        grasp = np.array(item.position) + np.array([0.0, 0.0, rng.uniform(-0.008, 0.008)])
        above = grasp + np.array([0.0, 0.0, rng.uniform(0.07, 0.14)])
        lift = grasp + np.array([0.0, 0.0, rng.uniform(0.09, 0.15)])
        q_above, _ = inverse_kinematics(above, jaw_yaw, q0)
        q_grasp, _ = inverse_kinematics(grasp, jaw_yaw, q_above)
        q_lift, _ = inverse_kinematics(lift, jaw_yaw, q_grasp)
        h = self.spec(robot).horizon
        t_above = int(rng.integers(6, 9))
        t_grasp = t_above + int(rng.integers(3, 5))
        t_close = t_grasp + 2
        plan = [(t_above, q_above, 0.0), (t_grasp, q_grasp, 0.0), (t_close, q_grasp, 1.0), (h, q_lift, 1.0)]
        dt = self.dt(robot)

        def policy(t: int, s: np.ndarray) -> np.ndarray:
            for end, q_goal, grip in plan:
                if t < end:
                    vel = (q_goal - s[:6]) / (max(end - t, 1) * dt)
                    return np.concatenate([vel, [grip]])
            return np.concatenate([np.zeros(6), [1.0]])

        return policy
