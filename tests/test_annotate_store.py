"""Annotation sets inside a LeRobot dataset: lerobot sees the labels, versions stay readable, writes are atomic."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from iail_data.annotation import (
    Label,
    annotation_set_version,
    list_annotation_sets,
    read_episode_labels,
    write_annotation_set,
)
from iail_data.annotation.store import AnnotationError, dataset_lock, lock_path
from iail_data.dataset_inspect import validate_dataset
from iail_data.dataset_writer import Episode, write_episodes
from iail_data.lerobot_io import LeRobotDataset
from iail_data.robot_spec import get_robot_spec
from iail_data.trajectory import load_trajectories


def _dataset(tmp_path, n=4, length=6):
    spec = get_robot_spec("monitor_drone")
    rng = np.random.default_rng(3)
    episodes = [
        Episode(
            state=rng.normal(size=(length, 4)),
            action=rng.normal(size=(length, 4)),
            task=f"recorded task {i % 2}",
            context=rng.normal(size=(length, 6)),
            metadata={"intent": {"phase": "monitoring", "place": "M1", "target": "red_box"}},
        )
        for i in range(n)
    ]
    root = tmp_path / "monitor_drone"
    write_episodes(spec, episodes, root)
    return root


def _labels(n):
    return {
        i: [
            Label(f"monitor the red box from point {i}", 0, "sim", "sim-world", "2026-01-01T00:00:00Z"),
            Label("monitor the red box", 1, "sim", "sim-world", "2026-01-01T00:00:00Z"),
            Label("watch a box", 2, "sim", "sim-world", "2026-01-01T00:00:00Z"),
        ]
        for i in range(n)
    }


def test_unannotated_dataset_reads_its_tasks_as_level_zero(tmp_path):
    root = _dataset(tmp_path)
    labels = read_episode_labels(root)
    assert annotation_set_version(root) is None
    assert sorted(labels) == [0, 1, 2, 3]
    assert labels[1] == [Label("recorded task 1", 0, "dataset")]


def test_labels_reach_lerobot_language_column_and_task(tmp_path):
    root = _dataset(tmp_path)
    before = pq.read_table(root / "data/chunk-000/file-000.parquet")
    version = write_annotation_set(root, _labels(4), note="from sim")
    assert version == "v0001" and annotation_set_version(root) == "v0001"

    ds = LeRobotDataset("local/monitor_drone", root=root)
    item = ds[7]  # episode 1, frame 1
    assert int(item["episode_index"]) == 1
    rows = item["language_persistent"]
    assert [r["content"] for r in rows] == ["monitor the red box from point 1", "monitor the red box", "watch a box"]
    assert {r["style"] for r in rows} == {"task_aug"} and {r["role"] for r in rows} == {"user"}
    assert item["task"] == "monitor the red box from point 1"

    after = pq.read_table(root / "data/chunk-000/file-000.parquet")
    for name in before.column_names:
        if name != "task_index":
            assert after.column(name).equals(before.column(name)), name
    assert after.num_rows == before.num_rows
    assert validate_dataset(root).ok
    trajectories = load_trajectories(root)
    assert trajectories.tasks[3] == "monitor the red box from point 3"
    assert len(ds.meta.tasks) == 4


def test_versions_stay_readable_and_merge_keeps_untouched_episodes(tmp_path):
    root = _dataset(tmp_path)
    v1 = write_annotation_set(root, _labels(4), created_at="2026-01-01T00:00:00Z")
    v2 = write_annotation_set(root, {2: [Label("hover near the red box", 0, "human", "ana")]}, note="review")
    assert (v1, v2) == ("v0001", "v0002")
    current = read_episode_labels(root)
    assert current[2] == [Label("hover near the red box", 0, "human", "ana")]
    assert current[3] == _labels(4)[3]
    assert read_episode_labels(root, "v0001")[2] == _labels(4)[2]
    assert read_episode_labels(root, "v0000")[0] == [Label("recorded task 0", 0, "dataset")]
    sets = list_annotation_sets(root)
    assert [s.version for s in sets] == ["v0000", "v0001", "v0002"]
    assert sets[1].labels == 12 and sets[1].sources == {"sim": 12} and sets[2].note == "review"
    assert LeRobotDataset("local/monitor_drone", root=root)[12]["task"] == "hover near the red box"


def test_same_labels_give_the_same_bytes(tmp_path):
    a, b = _dataset(tmp_path / "a"), _dataset(tmp_path / "b")
    for root in (a, b):
        write_annotation_set(root, _labels(4), created_at="2026-01-01T00:00:00Z")
    for rel in ("meta/iail/annotations/v0001.jsonl", "meta/iail/annotations/index.json", "meta/tasks.parquet"):
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


def test_bad_labels_leave_the_dataset_as_it_was(tmp_path):
    root = _dataset(tmp_path)
    write_annotation_set(root, _labels(4))
    snapshot = {p.relative_to(root): p.read_bytes() for p in root.rglob("*") if p.is_file()}
    with pytest.raises(AnnotationError, match="episode 9 is not in the dataset"):
        write_annotation_set(root, {9: [Label("x")]})
    with pytest.raises(AnnotationError, match="episode 1 has an empty label"):
        write_annotation_set(root, {1: [Label("  ")]})
    with pytest.raises(AnnotationError, match="no labels given for episode 1"):
        write_annotation_set(root, {0: [Label("x")]}, merge=False)
    assert {p.relative_to(root): p.read_bytes() for p in root.rglob("*") if p.is_file()} == snapshot
    assert not list(root.parent.glob(f".{root.name}.*"))


def test_a_second_writer_is_refused_while_one_holds_the_lock(tmp_path):
    root = _dataset(tmp_path)
    with dataset_lock(root):
        with pytest.raises(AnnotationError, match="another annotation write"):
            write_annotation_set(root, _labels(4))
    assert not lock_path(root).exists()
    lock_path(root).write_text("999999999")  # a holder that no longer exists
    assert write_annotation_set(root, _labels(4)) == "v0001"


def test_task_index_stats_follow_the_new_tasks(tmp_path):
    root = _dataset(tmp_path)
    write_annotation_set(root, _labels(4))
    stats = json.loads((root / "meta/stats.json").read_text())["task_index"]
    assert stats["min"] == [0.0] and stats["max"] == [3.0] and stats["mean"] == [1.5]
