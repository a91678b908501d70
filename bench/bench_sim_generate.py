"""Simulated world speed: team-world dataset generation (goal: 7 robots x 300 episodes < 60 s) and oracle throughput."""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from iail_data.sim import generate_datasets, load_world
from iail_data.sim.generate import expert_dataset_episode

EPISODES = int(os.environ.get("IAIL_BENCH_SIM_EPISODES", "300"))


def _executions_per_minute(
    world_name: str, robot: str, tracking_gain: float | None = None, batch: int = 512, repeats: int = 4
) -> tuple[float, float]:
    """(batched, one-by-one) executions per minute on one core for random action sequences, through the world file's
    driver or one with `tracking_gain` (0: open loop)."""
    world = load_world(world_name)
    if tracking_gain is not None:
        world = world.with_driver(tracking_gain)
    rng = np.random.default_rng(0)
    ws = world.initial_state(rng)
    limits = world.embodiments[robot].action_limits()
    actions = rng.uniform(-1, 1, (batch, world.spec(robot).horizon, len(limits))) * limits
    start = time.perf_counter()
    for _ in range(repeats):
        world.execute_batch(robot, ws, actions, rng)
    batched = batch * repeats / (time.perf_counter() - start) * 60
    start = time.perf_counter()
    for a in actions[:64]:
        world.execute(robot, ws, a, rng)
    single = 64 / (time.perf_counter() - start) * 60
    return batched, single


def main() -> None:
    world = load_world("team")
    n_robots = len(world.robots)
    print(f"team world, {n_robots} robots x {EPISODES} episodes")
    start = time.perf_counter()
    for robot in world.robots:
        for i in range(EPISODES):
            expert_dataset_episode(world, robot, 0, i)
    sim_s = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        generate_datasets(world, EPISODES, 0, Path(tmp) / "team")
        total_s = time.perf_counter() - start
        start = time.perf_counter()
        generate_datasets(world, EPISODES, 0, Path(tmp) / "team2", workers=2)
        parallel_s = time.perf_counter() - start
    eps = n_robots * EPISODES
    print(f"  experts + oracle only:        {sim_s:7.1f} s  {eps / sim_s:7.1f} episodes/s")
    print(
        f"  generate_datasets (+writing): {total_s:7.1f} s  {eps / total_s:7.1f} episodes/s  "
        f"(goal < 60 s at 300 each: {'met' if total_s * 300 / EPISODES < 60 else 'NOT met'})"
    )
    print(
        f"  generate_datasets, 2 workers: {parallel_s:7.1f} s  {eps / parallel_s:7.1f} episodes/s  "
        f"(1 worker / 2 workers {total_s / parallel_s:.2f}x)"
    )
    print(f"  dataset writing share:        {max(total_s - sim_s, 0) / total_s:7.0%} of generate time")
    # Tello and Cuboat only drive; Pepper grasps and Dual-Arm hands over, which the batched team executor checks run
    # by run.
    runs = [("monitoring", "monitor_drone"), ("picking", "ur5_center")]
    runs += [("team", robot) for robot in ("tello", "cuboat", "pepper", "dual_arm")]
    for world_name, robot in runs:
        batched, single = _executions_per_minute(world_name, robot)
        print(
            f"  execute {world_name}/{robot}: {batched:10.0f}/min batched, {single:8.0f}/min one by one "
            f"(goal 40,000/min; batched/single {batched / single:.1f}x)"
        )
        # What the world file's tracking driver costs against sending the plan open loop, measured side by side.
        open_batched, open_single = _executions_per_minute(world_name, robot, tracking_gain=0.0)
        print(
            f"    open-loop driver: {open_batched:10.0f}/min batched, {open_single:8.0f}/min one by one "
            f"(tracking costs {open_batched / batched:.2f}x batched, {open_single / single:.2f}x one by one)"
        )


if __name__ == "__main__":
    if len(sys.argv) > 1:
        EPISODES = int(sys.argv[1])
    main()
