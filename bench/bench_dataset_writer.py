"""Frames/s of our dataset writer against lerobot's plain add_frame/save_episode loop, same frames, same run."""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from iail_data.dataset_writer import Episode, write_episodes
from iail_data.episode_stats import episode_stats
from iail_data.lerobot_io import LeRobotDataset, compute_episode_stats
from iail_data.robot_spec import get_robot_spec

EPISODES, FRAMES = 200, 50


def _episodes(spec) -> list[Episode]:
    rng = np.random.default_rng(0)
    return [
        Episode(
            state=rng.normal(size=(FRAMES, spec.state_dim)).astype(np.float32),
            action=rng.normal(size=(FRAMES, spec.action_dim)).astype(np.float32),
            task=f"monitor M{i % 4 + 1}",
        )
        for i in range(EPISODES)
    ]


def _plain_lerobot(spec, episodes: list[Episode], root: Path) -> None:
    ds = LeRobotDataset.create(
        repo_id="bench/plain",
        fps=spec.fps,
        features=spec.lerobot_features(),
        root=root,
        robot_type=spec.name,
        use_videos=False,
    )
    for ep in episodes:
        for f in range(ep.length):
            ds.add_frame({"observation.state": ep.state[f], "action": ep.action[f], "task": ep.task})
        ds.save_episode()
    ds.finalize()


def _stats_per_episode_ms(spec, episodes: list[Episode]) -> tuple[float, float]:
    """Median ms of our episode stats and of lerobot's `compute_episode_stats` on the same columns, alternated."""
    from lerobot.utils.constants import DEFAULT_FEATURES

    features = {**spec.lerobot_features(), **DEFAULT_FEATURES}  # the index columns lerobot adds, as its metadata has
    columns = [
        {
            "observation.state": ep.state,
            "action": ep.action,
            "timestamp": np.arange(ep.length) / spec.fps,
            "frame_index": np.arange(ep.length, dtype=np.int64),
            "episode_index": np.full(ep.length, i, dtype=np.int64),
            "index": np.arange(i * ep.length, (i + 1) * ep.length, dtype=np.int64),
            "task_index": np.zeros(ep.length, dtype=np.int64),
        }
        for i, ep in enumerate(episodes[:50])
    ]
    ours, theirs = [], []
    for c in columns:
        t = time.perf_counter()
        episode_stats(c, features)
        ours.append(time.perf_counter() - t)
        t = time.perf_counter()
        compute_episode_stats(c, features)
        theirs.append(time.perf_counter() - t)
    return 1e3 * float(np.median(ours)), 1e3 * float(np.median(theirs))


def main() -> None:
    import datasets

    datasets.disable_progress_bars()  # lerobot's per-episode map() bars would drown the numbers
    spec = get_robot_spec("tello")  # no context, no images: the case the issue measures
    episodes = _episodes(spec)
    frames = EPISODES * FRAMES
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        # Alternate the two writers so that machine noise hits both alike; keep each one's best run.
        ours, theirs = [], []
        for rep in range(2):
            t = time.perf_counter()
            write_episodes(spec, episodes, tmp / f"ours{rep}")
            ours.append(time.perf_counter() - t)
            t = time.perf_counter()
            _plain_lerobot(spec, episodes, tmp / f"plain{rep}")
            theirs.append(time.perf_counter() - t)
        identical = LeRobotDataset("bench/ours", root=tmp / "ours0")[frames - 1]["action"].numpy()
        reference = LeRobotDataset("bench/plain", root=tmp / "plain0")[frames - 1]["action"].numpy()
        assert np.array_equal(identical, reference)
        shutil.rmtree(tmp / "ours1")
    ours_fps, plain_fps = frames / min(ours), frames / min(theirs)
    print(f"dataset: {EPISODES} episodes x {FRAMES} frames, robot {spec.name}, no images")
    print(f"iail writer      {ours_fps:10.0f} frames/s")
    print(f"lerobot loop     {plain_fps:10.0f} frames/s")
    print(f"ratio            {ours_fps / plain_fps:10.2f}x  (goal >= 1.0, stretch >= 5)")
    mine, lerobot = _stats_per_episode_ms(spec, episodes)
    print(
        f"episode stats    {mine:10.2f} ms per episode, lerobot's compute_episode_stats {lerobot:.2f} ms "
        f"({lerobot / mine:.1f}x; the same numbers, tests/test_episode_stats.py)"
    )


if __name__ == "__main__":
    main()
