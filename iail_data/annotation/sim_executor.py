"""The simulated world as executor of 'unknown' samples: rebuild each source episode's start, run, ask the oracle."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from iail_data.annotation.store import AnnotationError
from iail_data.annotation.unknown import ExecutedSamples
from iail_data.intent import INTENT_METADATA_KEY, Intent
from iail_data.sim.loader import load_world
from iail_data.sim.state import PLACED
from iail_data.sim.world import World, WorldState

# A rebuilt start must match the dataset's recorded first state to within the world's sensor noise (0.003 x noise).
START_TOLERANCE = 0.05


class WorldExecutor:
    """Executes generated action sequences without noise (so any driver gives the same) from the world state their
    source episode started in.

    Expert episodes record the seed of their random stream (`episode_seed`); the world draws the start state from it
    first (`sample_task`), so the same call rebuilds it. The rebuilt robot state is checked against the dataset's
    first frame, so a world file changed since the dataset was generated is an error, not silently wrong labels.
    """

    def __init__(self, world: World | str, robot: str):
        self.world = load_world(world) if isinstance(world, str) else world
        self.robot = robot
        self.world.spec(robot)
        # Each episode's start with its target taken away, rebuilt once: `take_away` senses it, `execute` runs from it.
        self._taken_away: dict[int, WorldState | None] = {}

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

    def without_target_class(self, metadata: dict[str, Any], state: np.ndarray) -> WorldState | None:
        """The episode's start with every placed item of its target's class taken away (the Fig. 3D world with no
        cup), or None when the episode's intent names no item lying at its place (only picks do)."""
        episode = metadata.get("episode_index")
        if episode is not None and int(episode) in self._taken_away:
            return self._taken_away[int(episode)]
        taken = self._without_target_class(metadata, state)
        if episode is not None:
            self._taken_away[int(episode)] = taken
        return taken

    def _without_target_class(self, metadata: dict[str, Any], state: np.ndarray) -> WorldState | None:
        intent = metadata.get(INTENT_METADATA_KEY)
        if not intent or not (intent.get("item") and intent.get("place")):
            return None
        ws = self.start_state(metadata, state)
        target = Intent.from_dict(intent)
        if not any(it.instance == target.item.instance for it in ws.items_at(target.place)):
            return None  # the episode acts on an item it holds (a delivery, a handover), not on one lying there
        wanted = target.item.item_class
        kept = tuple(
            it
            for it in ws.items
            if not (it.status == PLACED and self.world.catalogue.get(it.instance).item_class == wanted)
        )
        return replace(ws, items=kept)

    def take_away(self, metadata: dict[str, Any], state: np.ndarray, seed: int) -> np.ndarray | None:
        """The sample state `state` (body + context) as the robot would sense it with its target's class taken away:
        the recorded body, the context perceived afresh (with the world's sensor noise, seeded); None as above."""
        ws = self.without_target_class(metadata, state)
        if ws is None:
            return None
        dim = self.world.spec(self.robot).state_dim
        body = np.asarray(state[:dim], dtype=float)
        context = self.world.perceive(self.robot, ws, body, np.random.default_rng(seed), self.world.sensor_noise)
        return np.concatenate([state[:dim], context]).astype(np.float32)

    def __call__(self, metadata: list[dict[str, Any]], states: np.ndarray, actions: np.ndarray) -> list[Intent]:
        """What each sequence achieved: `execute` without perceiving the context along the way."""
        return self.execute(metadata, states, actions, context=False).intents

    def execute(
        self,
        metadata: list[dict[str, Any]],
        states: np.ndarray,
        actions: np.ndarray,
        context: bool = True,
        taken_away: bool = False,
    ) -> ExecutedSamples:
        """Execute each sequence (noise-free) from its source episode's start: outcomes, and the frames a recorder
        would store (the states before each action and, with `context`, what the robot perceives at them).
        `taken_away`: from the start with the target's class taken away (`take_away`), for every sequence."""
        m, h = len(metadata), actions.shape[1]
        outcomes: list[Intent | None] = [None] * m
        spec = self.world.spec(self.robot)
        state_frames = np.zeros((m, h, spec.state_dim), dtype=np.float32)
        perceived = np.zeros((m, h, spec.context_dim), dtype=np.float32) if context and spec.context_dim else None
        groups: dict[int, list[int]] = {}
        for k, md in enumerate(metadata):
            groups.setdefault(int(md.get("episode_index", -1 - k)), []).append(k)
        for members in groups.values():
            first = members[0]
            if taken_away:
                ws = self.without_target_class(metadata[first], states[first])
                if ws is None:
                    raise AnnotationError(f"episode {metadata[first].get('episode_index')}: no target to take away")
            else:
                ws = self.start_state(metadata[first], states[first])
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
