"""Expert datasets: one LeRobot dataset per robot of a world, each episode carrying its executed intent."""

from __future__ import annotations

import zlib
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from iail_data.dataset_writer import Episode, TrajectoryDatasetWriter
from iail_data.intent import INTENT_METADATA_KEY, Intent
from iail_data.sim.describe import describe_intent
from iail_data.sim.loader import load_world
from iail_data.sim.world import SimError, World

MAX_ATTEMPTS = 20  # expert retries (fresh start state) before a world is declared broken for a robot


@dataclass
class RobotSummary:
    robot: str
    root: Path
    episodes: int
    frames: int
    attempts: int
    intents: dict[str, int] = field(default_factory=dict)


@dataclass
class GenerateSummary:
    world: str
    seed: int
    out_dir: Path
    robots: list[RobotSummary]

    @property
    def episodes(self) -> int:
        return sum(r.episodes for r in self.robots)


def robot_seed(seed: int, robot: str) -> list[int]:
    """A per-robot seed sequence that does not depend on which other robots are generated."""
    return [seed, zlib.crc32(robot.encode())]


def expert_dataset_episode(world: World, robot: str, seed: int, index: int) -> tuple[Episode, int]:
    """Episode `index` of a robot's expert dataset: the first attempt whose execution achieves what it set out to.

    Returns the episode (task and metadata describe the executed intent) and how many attempts it took."""
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng([*robot_seed(seed, robot), index, attempt])
        episode, execution = world.expert_episode(robot, None, rng, seed=seed)
        wanted = Intent.from_dict(episode.metadata[INTENT_METADATA_KEY])
        if execution.intent.to_dict() == wanted.to_dict():
            episode.metadata.update(
                {"episode_seed": [*robot_seed(seed, robot), index, attempt], "attempts": attempt + 1}
            )
            episode.task = describe_intent(execution.intent)
            return episode, attempt + 1
    raise SimError(f"{world.name}/{robot}: the expert failed {MAX_ATTEMPTS} times in a row (world file inconsistent?)")


def generate_robot_dataset(
    world: World, robot: str, episodes: int, seed: int, root: Path, progress: Callable[[int], None] | None = None
) -> RobotSummary:
    """One robot's expert dataset at `root`, written atomically."""
    spec = world.spec(robot)
    intents: Counter[str] = Counter()
    attempts = 0
    with TrajectoryDatasetWriter(spec, root) as writer:
        for i in range(episodes):
            episode, tries = expert_dataset_episode(world, robot, seed, i)
            attempts += tries
            intents[Intent.from_dict(episode.metadata[INTENT_METADATA_KEY]).key()] += 1
            writer.add_episode(episode)
            if progress is not None:
                progress(1)
        summary = writer.summary
    return RobotSummary(
        robot, root, summary.episodes_written, summary.frames_written, attempts, dict(sorted(intents.items()))
    )


def generate_datasets(
    world: World | str,
    episodes_per_robot: int,
    seed: int,
    out_dir: Path | str,
    robots: list[str] | None = None,
    progress: Callable[[int], None] | None = None,
    workers: int = 1,
) -> GenerateSummary:
    """Write out_dir/<robot> for every robot (or the given ones); each dataset appears atomically when complete.

    With workers > 1 robots are generated in parallel processes; every robot's bytes are the same either way
    (each robot draws from its own seed sequence)."""
    world = load_world(world) if isinstance(world, str) else world
    robots = robots or world.robots
    for r in robots:
        world.spec(r)  # unknown robot: one clear error before anything is written
    if episodes_per_robot < 1:
        raise SimError(f"episodes per robot must be at least 1, got {episodes_per_robot}")
    out_dir = Path(out_dir)
    for r in robots:
        if (out_dir / r).exists():
            raise SimError(f"{out_dir / r}: already exists (choose another --out or remove it)")
    if workers <= 1 or len(robots) == 1:
        summaries = [generate_robot_dataset(world, r, episodes_per_robot, seed, out_dir / r, progress) for r in robots]
    else:
        with ProcessPoolExecutor(max_workers=min(workers, len(robots))) as pool:
            futures = {
                r: pool.submit(generate_robot_dataset, world, r, episodes_per_robot, seed, out_dir / r) for r in robots
            }
            done = {}
            for future in as_completed(futures.values()):
                summary = future.result()
                done[summary.robot] = summary
                if progress is not None:
                    progress(summary.episodes)
        summaries = [done[r] for r in robots]
    return GenerateSummary(world.name, seed, out_dir, summaries)
