"""The simulated world as executor of 'unknown' samples: rebuild each source episode's start, run, ask the oracle."""

from __future__ import annotations

from typing import Any

import numpy as np

from iail_data.annotation.store import AnnotationError
from iail_data.annotation.unknown import ExecutedSamples
from iail_data.intent import Intent
from iail_data.sim.loader import load_world
from iail_data.sim.world import World, WorldState

# A rebuilt start must match the dataset's recorded first state to within the world's sensor noise (0.003 x noise).
START_TOLERANCE = 0.05


class WorldExecutor:
    """Executes generated action sequences open loop from the world state their source episode started in.

    Expert episodes record the seed of their random stream (`episode_seed`); the world draws the start state from it
    first (`sample_task`), so the same call rebuilds it. The rebuilt robot state is checked against the dataset's
    first frame, so a world file changed since the dataset was generated is an error, not silently wrong labels.
    """

    def __init__(self, world: World | str, robot: str):
        self.world = load_world(world) if isinstance(world, str) else world
        self.robot = robot
        self.world.spec(robot)

    def start_state(self, metadata: dict[str, Any], state: np.ndarray) -> WorldState:
        seed = metadata.get("episode_seed")
        if seed is None:
            raise AnnotationError(
                f"episode {metadata.get('episode_index')}: no episode_seed in its metadata, so its simulated start "
                "cannot be rebuilt; use mode paper or novelty"
            )
        ws, _ = self.world.sample_task(self.robot, np.random.default_rng(seed))
        dim = self.world.spec(self.robot).state_dim
        rebuilt = ws.robot_state(self.robot)[:dim]
        off = float(np.max(np.abs(rebuilt - np.asarray(state[:dim], dtype=float))))
        if off > START_TOLERANCE:
            raise AnnotationError(
                f"episode {metadata.get('episode_index')}: the {self.world.name} world rebuilds a start {off:.3f} away "
                "from the recorded one (world file changed since the dataset was generated?)"
            )
        return ws

    def __call__(self, metadata: list[dict[str, Any]], states: np.ndarray, actions: np.ndarray) -> list[Intent]:
        """What each sequence achieved: `execute` without perceiving the context along the way."""
        return self.execute(metadata, states, actions, context=False).intents

    def execute(
        self, metadata: list[dict[str, Any]], states: np.ndarray, actions: np.ndarray, context: bool = True
    ) -> ExecutedSamples:
        """Execute each sequence (noise-free) from its source episode's start: outcomes, and the frames a recorder
        would store (the states before each action and, with `context`, what the robot perceives at them)."""
        m, h = len(metadata), actions.shape[1]
        outcomes: list[Intent | None] = [None] * m
        spec = self.world.spec(self.robot)
        state_frames = np.zeros((m, h, spec.state_dim), dtype=np.float32)
        perceived = np.zeros((m, h, spec.context_dim), dtype=np.float32) if context and spec.context_dim else None
        groups: dict[int, list[int]] = {}
        for k, md in enumerate(metadata):
            groups.setdefault(int(md.get("episode_index", -1 - k)), []).append(k)
        for members in groups.values():
            ws = self.start_state(metadata[members[0]], states[members[0]])
            batch = self.world.execute_batch(self.robot, ws, actions[members].astype(float))
            for k, intent in zip(members, batch.intents, strict=True):
                outcomes[k] = intent
            state_frames[members] = batch.states[:, :h]
            if perceived is not None:
                # One call for the group's frames: noise-free perception reads each state on its own, so the
                # sequences can go through as one long one (a call per sample was most of the labelling time).
                flat = batch.states[:, :h].reshape(-1, spec.state_dim)
                perceived[members] = self.world.perceive_frames(self.robot, ws, flat, None, 0.0).reshape(
                    len(members), h, -1
                )
        return ExecutedSamples([o for o in outcomes if o is not None], state_frames, perceived)
