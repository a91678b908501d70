"""Opening a dataset's metadata: `iail_data.dataset_meta` against lerobot's `LeRobotDatasetMetadata`, side by side in
one run, on one simulated team-world dataset (600 Pepper episodes, the default quickstart's size), and the whole
trajectory load that uses it."""

from __future__ import annotations

import shutil
import statistics
import tempfile
import time
from pathlib import Path

from iail_data.dataset_meta import open_dataset_meta
from iail_data.lerobot_io import LeRobotDatasetMetadata
from iail_data.sim.generate import generate_datasets
from iail_data.sim.loader import load_world
from iail_data.trajectory import load_trajectories

EPISODES, ROUNDS = 600, 7
NEEDED = ["episode_index", "tasks", "data/chunk_index", "data/file_index"]  # what the loader reads of the table


def _lerobot(root: Path) -> None:
    meta = LeRobotDatasetMetadata(f"local/{root.name}", root=root)
    table = meta.episodes.with_format("arrow")  # the quickest way to columns of lerobot's table
    for name in NEEDED:
        table[name].to_pylist()


def _ours(root: Path) -> None:
    meta = open_dataset_meta(root)
    for name in NEEDED:
        meta.column(name)


def _median_s(fn, root: Path) -> float:
    times = []
    for _ in range(ROUNDS):
        start = time.perf_counter()
        fn(root)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    tmp = Path(tempfile.mkdtemp(prefix="bench-open-"))
    try:
        generate_datasets(load_world("team"), EPISODES, 0, tmp, robots=["pepper"])
        root = tmp / "pepper"
        _lerobot(root), _ours(root)  # warm both (file cache, lazy imports)
        ours, theirs = [], []
        for _ in range(3):  # alternated, so that a noisy moment costs both alike
            ours.append(_median_s(_ours, root))
            theirs.append(_median_s(_lerobot, root))
        a, b = statistics.median(ours), statistics.median(theirs)
        print(
            f"metadata of {EPISODES} episodes: dataset_meta {a * 1e3:.1f} ms, LeRobotDatasetMetadata {b * 1e3:.1f} ms"
        )
        print(f"ratio LeRobotDatasetMetadata / dataset_meta: {b / a:.1f}x")
        print(f"whole load_trajectories: {_median_s(load_trajectories, root) * 1e3:.1f} ms")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
