"""Frames/s of our dataset writer against lerobot's plain add_frame/save_episode loop, same frames, same run."""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from iail_data.dataset_writer import Episode, write_episodes
from iail_data.lerobot_io import LeRobotDataset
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


if __name__ == "__main__":
    main()
