"""Small real datasets for model tests: robots that move towards one of K goals, the goal named in the episode task.

Written through the real dataset writer (the robot specs decide every size), so the models see what they will see
from the simulated worlds: initial state + context, an action sequence of the spec's horizon, a task string.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from iail_data.dataset_writer import Episode, write_episodes
from iail_data.robot_spec import get_robot_spec

GOALS = {
    "north": (0.0, 3.0),
    "east": (3.0, 0.0),
    "south": (0.0, -3.0),
    "west": (-3.0, 0.0),
}


def goal_task(goal: str) -> str:
    return f"go to the {goal} marker"


def goal_episode(spec, rng: np.random.Generator, goal: str, start: np.ndarray, speed_noise: float = 0.05) -> Episode:
    """Constant-velocity motion from `start` to the goal over the spec's horizon, with a little noise."""
    horizon = spec.horizon
    target = np.asarray(GOALS[goal])
    velocity = (target - start) / horizon * (1.0 + speed_noise * rng.standard_normal())
    action = 0.02 * rng.standard_normal((horizon, spec.action_dim))
    action[:, :2] += velocity
    state = 0.02 * rng.standard_normal((horizon, spec.state_dim))
    state[:, :2] = start + np.cumsum(np.vstack([np.zeros((1, 2)), action[:-1, :2]]), axis=0)
    context = None
    if spec.context_dim:
        context = np.tile(0.02 * rng.standard_normal(spec.context_dim), (horizon, 1))
    return Episode(
        state=state.astype(np.float32),
        action=action.astype(np.float32),
        task=goal_task(goal),
        context=None if context is None else context.astype(np.float32),
        metadata={"goal": goal},
    )


def write_goal_dataset(
    root: Path,
    robot: str,
    episodes_per_goal: int,
    goals: tuple[str, ...] = tuple(GOALS),
    seed: int = 0,
    start_spread: float = 0.5,
) -> Path:
    """Episodes for every goal from random starts near the origin."""
    spec = get_robot_spec(robot)
    rng = np.random.default_rng(seed)
    episodes = [
        goal_episode(spec, rng, goal, rng.uniform(-start_spread, start_spread, 2))
        for _ in range(episodes_per_goal)
        for goal in goals
    ]
    write_episodes(spec, episodes, root)
    return root


def write_split_dataset(root: Path, robot: str, n: int, major: str, minor: str, minor_share: float, seed: int = 0):
    """All episodes start at (nearly) the same state; a `minor_share` of them go to `minor`, the rest to `major`."""
    spec = get_robot_spec(robot)
    rng = np.random.default_rng(seed)
    n_minor = int(round(minor_share * n))
    goals = [minor] * n_minor + [major] * (n - n_minor)
    episodes = [goal_episode(spec, rng, g, rng.normal(0.0, 0.02, 2)) for g in rng.permutation(goals)]
    write_episodes(spec, episodes, root)
    return root


def nearest_goal(start_xy: np.ndarray, actions: np.ndarray) -> list[str]:
    """Which goal each action sequence (.., H, A) heads for: the goal nearest to start + summed displacement."""
    names = list(GOALS)
    targets = np.asarray([GOALS[g] for g in names])
    end = start_xy + actions[..., :2].sum(axis=-2)
    d = np.linalg.norm(end[..., None, :] - targets, axis=-1)
    return [names[i] for i in d.argmin(-1).reshape(-1)]


def outcome_labels(states: np.ndarray, actions: np.ndarray, radius: float = 0.6) -> list[str]:
    """Label sampled sequences by what executing them achieves: the goal they end within `radius` of, else unknown."""
    names = list(GOALS)
    targets = np.asarray([GOALS[g] for g in names])
    end = states[:, :2] + actions[..., :2].sum(axis=-2)
    d = np.linalg.norm(end[:, None, :] - targets, axis=-1)
    return [goal_task(names[i]) if d[k, i] < radius else "unknown" for k, i in enumerate(d.argmin(1))]


def write_sampled_dataset(root: Path, robot: str, states: np.ndarray, actions: np.ndarray, tasks: list[str]):
    """Generated action sequences from given initial states as a companion dataset, one task per sequence."""
    spec = get_robot_spec(robot)
    episodes = []
    for s0, a, task in zip(states, actions, tasks, strict=True):
        state = np.tile(s0[: spec.state_dim], (a.shape[0], 1))
        state[:, :2] = s0[:2] + np.cumsum(np.vstack([np.zeros((1, 2)), a[:-1, :2]]), axis=0)
        context = np.tile(s0[spec.state_dim :], (a.shape[0], 1)) if spec.context_dim else None
        episodes.append(
            Episode(state=state.astype(np.float32), action=a.astype(np.float32), task=task, context=context)
        )
    write_episodes(spec, episodes, root)
    return root
