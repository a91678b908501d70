"""The World interface every simulated world implements: observe, execute + oracle, expert episodes, task states."""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from iail_data.episode import Episode
from iail_data.errors import IailError
from iail_data.intent import INTENT_METADATA_KEY, INVALID, NO_OUTCOME, Intent
from iail_data.robot_spec import RobotSpec
from iail_data.sim.describe import describe_intent
from iail_data.sim.embodiments import Embodiment, make_embodiment
from iail_data.sim.items import ItemCatalogue
from iail_data.sim.perception import CameraModel
from iail_data.sim.state import WorldState
from iail_data.sim.world_file import RobotEntry, WorldFile

Policy = Callable[[int, np.ndarray], np.ndarray]  # (frame, true state) -> command


class SimError(IailError):
    """A call into the simulated world names a robot, intent or action shape it does not have."""


@dataclass(frozen=True)
class Execution:
    """What executing one action sequence did: the achieved intent, per-frame states, and the world afterwards."""

    robot: str
    intent: Intent
    states: np.ndarray  # (H+1, state_dim): the start state, then the state after each action
    world_state: WorldState
    reason: str = ""  # why the outcome is invalid or none ("collision with table_I1"), empty for tasks

    @property
    def achieved(self) -> bool:
        return self.intent.is_task


@dataclass(frozen=True)
class BatchExecution:
    """Many sequences from one start: intents per sequence and the executed states (B, H+1, state_dim)."""

    robot: str
    intents: list[Intent]
    states: np.ndarray
    reasons: list[str] = field(default_factory=list)


def _batch_shaped(robot: str, actions: np.ndarray, method: str) -> np.ndarray:
    """`actions` as a float array of B sequences (B, H, action_dim); one line naming `method` otherwise."""
    actions = np.asarray(actions, dtype=float)
    if actions.ndim != 3:
        raise SimError(f"{robot}: {method} wants actions of shape (B, H, action_dim), got {actions.shape}")
    return actions


def _batch_of(robot: str, runs: list[Execution]) -> BatchExecution:
    return BatchExecution(robot, [r.intent for r in runs], np.stack([r.states for r in runs]), [r.reason for r in runs])


def none_intent() -> Intent:
    return Intent(phase=NO_OUTCOME)


def invalid_intent() -> Intent:
    return Intent(phase=INVALID)


class World(ABC):
    """One world file brought to life. Every method is a pure function of its arguments (rng included)."""

    def __init__(self, file: WorldFile, specs: dict[str, RobotSpec], catalogue: ItemCatalogue, path: Path):
        self.file = file
        self.path = path
        self.name = file.name
        self.catalogue = catalogue
        self._specs = specs
        self.embodiments: dict[str, Embodiment] = {
            r: make_embodiment(e.embodiment, e.params, f"{path}: robots.{r}.params") for r, e in file.robots.items()
        }
        self.cameras: dict[str, CameraModel] = {
            r: CameraModel(appearance_seed=f"{file.name}/{r}", **e.camera) for r, e in file.robots.items()
        }
        self.sensor_noise = file.noise.sensor
        self.actuator_noise = file.noise.actuator
        self.tracking_gain = file.driver.tracking_gain

    # -- description ------------------------------------------------------------------------------------------------
    @property
    def robots(self) -> list[str]:
        return list(self.file.robots)

    def spec(self, robot: str) -> RobotSpec:
        self._check_robot(robot)
        return self._specs[robot]

    def entry(self, robot: str) -> RobotEntry:
        self._check_robot(robot)
        return self.file.robots[robot]

    def dt(self, robot: str) -> float:
        return 1.0 / self.spec(robot).fps

    def _check_robot(self, robot: str) -> None:
        if robot not in self.file.robots:
            raise SimError(f"world {self.name!r} has no robot {robot!r} (robots: {', '.join(self.file.robots)})")

    def with_noise(self, sensor: float | None = None, actuator: float | None = None) -> World:
        """A copy of this world with other sensor/actuator noise multipliers (0 turns noise off)."""
        clone = copy.copy(self)  # shallow: the copy shares the world file, bodies and geometry
        if sensor is not None:
            clone.sensor_noise = sensor
        if actuator is not None:
            clone.actuator_noise = actuator
        return clone

    def with_driver(self, tracking_gain: float) -> World:
        """A copy of this world whose drivers track planned action sequences with this gain (0: open loop)."""
        if not 0 <= tracking_gain <= 1:
            raise SimError(f"tracking gain {tracking_gain} is outside [0, 1]")
        clone = copy.copy(self)
        clone.tracking_gain = tracking_gain
        return clone

    # -- the interface each world implements ----------------------------------------------------------------------
    @abstractmethod
    def initial_state(self, rng: np.random.Generator, scenario: object | None = None) -> WorldState:
        """A start state: robots at home poses, items placed (from the scenario when one is given)."""

    @abstractmethod
    def perceive(
        self, robot: str, ws: WorldState, robot_state: np.ndarray, rng: np.random.Generator | None, noise: float
    ) -> np.ndarray:
        """The robot's context vector at one of its states (its own sensor model, noise scaled by `noise`)."""

    @abstractmethod
    def _simulate(
        self, robot: str, ws: WorldState, policy: Policy, rng: np.random.Generator | None, actuator_noise: float
    ) -> tuple[np.ndarray, np.ndarray, Execution]:
        """Run a policy for one horizon: (states (H+1, ds), commanded actions (H, da), execution with the oracle)."""

    @abstractmethod
    def sample_task(self, robot: str, rng: np.random.Generator) -> tuple[WorldState, Intent]:
        """A world state and an intent from the robot's repertoire whose preconditions that state meets."""

    @abstractmethod
    def intents_in(self, robot: str, ws: WorldState) -> list[tuple[Intent, float]]:
        """The repertoire intents whose preconditions `ws` meets, each with its relative frequency."""

    def choose_intent(self, robot: str, ws: WorldState, rng: np.random.Generator) -> Intent:
        options = self.intents_in(robot, ws)
        if not options:
            raise SimError(f"{robot}: nothing in its repertoire can be done from this world state")
        weights = np.array([w for _, w in options], dtype=float)
        return options[int(rng.choice(len(options), p=weights / weights.sum()))][0]

    @abstractmethod
    def controller(self, robot: str, ws: WorldState, intent: Intent, rng: np.random.Generator) -> Policy:
        """A scripted closed-loop expert for the intent, with its own random variation (path, pose, timing)."""

    def perceive_frames(
        self, robot: str, ws: WorldState, states: np.ndarray, rng: np.random.Generator | None, noise: float
    ) -> np.ndarray:
        """Context vectors (T, context_dim) along an episode's states (T, ds); worlds may vectorise this."""
        if self.spec(robot).context_dim == 0:
            return np.zeros((len(states), 0))
        return np.stack([self.perceive(robot, ws, s, rng, noise) for s in states])

    # -- shared behaviour -------------------------------------------------------------------------------------------
    def observe(self, robot: str, ws: WorldState, rng: np.random.Generator | None) -> tuple[np.ndarray, np.ndarray]:
        """(state, context) as the robot senses them now: the `s` a generator is conditioned on."""
        state = ws.robot_state(robot)
        noisy = self._noisy_state(robot, state, rng)
        return noisy.astype(np.float32), self.perceive(robot, ws, state, rng, self.sensor_noise).astype(np.float32)

    def _noisy_state(self, robot: str, state: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
        if rng is None or self.sensor_noise == 0:
            return state.copy()
        return state + rng.normal(scale=0.003 * self.sensor_noise, size=state.shape)

    def execute(
        self, robot: str, ws: WorldState, actions: np.ndarray, rng: np.random.Generator | None = None
    ) -> Execution:
        """Execute an action sequence (H, action_dim) from `ws` through the robot's driver (`driver` in the world file:
        open loop, or tracking what the plan does without noise); the oracle says what it achieved."""
        actions = self._check_actions(robot, actions)
        _, _, execution = self._simulate(robot, ws, self._driver(robot, ws, actions, rng), rng, self.actuator_noise)
        return execution

    def _driver(self, robot: str, ws: WorldState, actions: np.ndarray, rng: np.random.Generator | None) -> Policy:
        """The policy that sends a planned sequence: as it is, or tracking the states the plan reaches without noise
        from the states the robot senses. Without actuator noise both are the same, so noise-free runs stay exact."""
        if self.tracking_gain == 0 or rng is None or self.actuator_noise == 0:
            return lambda t, s: actions[t]
        reference = self.plan_states(robot, ws, actions)
        emb, dt, gain = self.embodiments[robot], self.dt(robot), self.tracking_gain

        def track(t: int, state: np.ndarray) -> np.ndarray:
            sensed = self._noisy_state(robot, state, rng)[None]
            return emb.track(sensed, reference[t][None], actions[t][None], dt, gain)[0]

        return track

    def plan_states(self, robot: str, ws: WorldState, actions: np.ndarray) -> np.ndarray:
        """The states (H+1, ds) a plan (H, da) reaches from `ws` without noise: what a tracking driver tracks. Here
        the body's kinematics alone; a world whose walls stop a body overrides this, so that the driver does not push
        against a wall. The world's events are left out: a grasp changes only passive state entries, which no driver
        tracks."""
        return self.embodiments[robot].rollout(ws.robot_state(robot)[None], actions[None], self.dt(robot))[0]

    def driven_rollout(
        self, robot: str, s0: np.ndarray, actions: np.ndarray, rng: np.random.Generator | None
    ) -> np.ndarray:
        """States (B, H+1, ds) of B planned sequences (B, H, da) run through the driver, for worlds whose runs are the
        embodiment's rollout alone (no walls or events change them)."""
        noise = self.actuator_noise_for(robot, rng, actions.shape, self.actuator_noise)
        return self.embodiments[robot].rollout(
            s0, actions, self.dt(robot), noise, self.tracking_gain, lambda s: self._noisy_state(robot, s, rng)
        )

    def driven_batch(
        self, robot: str, ws: WorldState, actions: np.ndarray, rng: np.random.Generator | None
    ) -> np.ndarray:
        """`driven_rollout` of B sequences (B, H, da) from `ws`, checked for shape first: what the worlds whose runs
        are the rollout alone execute a batch with."""
        actions = np.asarray(actions, dtype=float)
        if actions.ndim != 3 or actions.shape[2] != self.spec(robot).action_dim:
            raise SimError(f"{robot}: execute_batch wants (B, H, {self.spec(robot).action_dim}), got {actions.shape}")
        s0 = np.broadcast_to(ws.robot_state(robot), (actions.shape[0], self.spec(robot).state_dim))
        return self.driven_rollout(robot, s0, actions, rng)

    def execute_batch(
        self, robot: str, ws: WorldState, actions: np.ndarray, rng: np.random.Generator | None = None
    ) -> BatchExecution:
        """Execute B sequences (B, H, action_dim) from the same start; worlds override this with vectorised code."""
        actions = _batch_shaped(robot, actions, "execute_batch")
        return _batch_of(robot, [self.execute(robot, ws, a, rng) for a in actions])

    def execute_alike(self, robot: str, ws: WorldState, actions: np.ndarray, seed: int) -> BatchExecution:
        """Execute B sequences (B, H, action_dim), each as `execute` would with a fresh `np.random.default_rng(seed)`:
        alternative plans compared under one and the same disturbance. Worlds override this with vectorised code."""
        actions = _batch_shaped(robot, actions, "execute_alike")
        return _batch_of(robot, [self.execute(robot, ws, a, np.random.default_rng(seed)) for a in actions])

    def outcome(
        self, robot: str, ws: WorldState, actions: np.ndarray, rng: np.random.Generator | None = None
    ) -> Intent:
        """Only the oracle's verdict of executing `actions` from `ws`."""
        return self.execute(robot, ws, actions, rng).intent

    def _check_actions(self, robot: str, actions: np.ndarray) -> np.ndarray:
        spec = self.spec(robot)
        actions = np.asarray(actions, dtype=float)
        if actions.ndim != 2 or actions.shape[1] != spec.action_dim or actions.shape[0] < 1:
            raise SimError(f"{robot}: actions have shape {actions.shape}, want (H, {spec.action_dim})")
        if not np.isfinite(actions).all():
            raise SimError(f"{robot}: actions contain non-finite values")
        return actions

    def actuator_noise_for(
        self, robot: str, rng: np.random.Generator | None, shape: tuple[int, ...], scale: float
    ) -> np.ndarray | None:
        if rng is None or scale == 0:
            return None
        limits = self.embodiments[robot].action_limits()
        return rng.normal(size=shape) * limits * self.file.noise.actuator_std * scale

    def expert_episode(
        self,
        robot: str,
        ws: WorldState,
        rng: np.random.Generator,
        intent: Intent | None = None,
        seed: int | None = None,
    ) -> tuple[Episode, Execution]:
        """One scripted demonstration from `ws` of `intent`; without an intent, one its repertoire allows in `ws`;
        without a world state either, a repertoire task together with a start state that meets its preconditions."""
        self._check_robot(robot)
        if intent is None and ws is None:
            ws, intent = self.sample_task(robot, rng)
        elif intent is None:
            intent = self.choose_intent(robot, ws, rng)
        elif ws is None:
            ws = self.initial_state(rng)
        policy = self.controller(robot, ws, intent, rng)
        states, actions, execution = self._simulate(robot, ws, policy, rng, self.actuator_noise)
        h = actions.shape[0]
        frames = self._noisy_state(robot, states[:h], rng)
        context = self.perceive_frames(robot, ws, states[:h], rng, self.sensor_noise)
        metadata = {
            INTENT_METADATA_KEY: intent.to_dict(),
            "achieved": execution.intent.to_dict(),
            "world": self.name,
            "robot": robot,
            "seed": seed,
        }
        spec = self.spec(robot)
        episode = Episode(
            state=frames.astype(np.float32),
            action=actions.astype(np.float32),
            task=describe_intent(intent),
            context=context.astype(np.float32) if spec.context_dim > 0 else None,
            metadata=metadata,
        )
        return episode, execution

    def run_policy(self, robot: str, ws: WorldState, policy: Policy, rng: np.random.Generator | None) -> Execution:
        """Closed-loop execution of any policy (for evaluators that drive the world step by step)."""
        return self._simulate(robot, ws, policy, rng, self.actuator_noise)[2]
