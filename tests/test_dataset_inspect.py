"""`iail dataset info|validate` on our datasets and on datasets written directly with lerobot's own API."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq

from iail_data.dataset_inspect import validate_dataset
from iail_data.dataset_writer import write_episodes
from iail_data.lerobot_io import LeRobotDataset, LeRobotDatasetMetadata
from iail_data.robot_spec import get_robot_spec
from tests.cli_runner import run_iail
from tests.test_dataset_writer import make_episodes


def _foreign_dataset(root):
    """Not ours: written with lerobot's API with features and a robot type no spec of ours has."""
    features = {
        "observation.state": {"dtype": "float32", "shape": (3,), "names": ["a", "b", "c"]},
        "action": {"dtype": "float32", "shape": (2,), "names": ["u", "v"]},
    }
    ds = LeRobotDataset.create(
        repo_id="someone/else", fps=30, features=features, root=root, robot_type="koch", use_videos=False
    )
    rng = np.random.default_rng(0)
    for e in range(3):
        for _ in range(12 + e):
            ds.add_frame(
                {
                    "observation.state": rng.random(3, dtype=np.float32),
                    "action": rng.random(2, dtype=np.float32),
                    "task": f"wave {e}",
                }
            )
        ds.save_episode()
    ds.finalize()
    return root


def _agrees_with_lerobot(root):
    meta = LeRobotDatasetMetadata("x/y", root=root)
    result = run_iail("dataset", "info", root, "--json")
    assert result.exit_code == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["robot_type"] == meta.robot_type
    assert info["fps"] == meta.fps
    assert info["episodes"] == meta.total_episodes
    assert info["frames"] == meta.total_frames
    assert info["tasks"] == meta.total_tasks
    shapes = {f["name"]: tuple(f["shape"]) for f in info["features"]}
    assert shapes == {k: tuple(v["shape"]) for k, v in meta.features.items()}
    assert info["label_coverage"] == 1.0
    return info


def test_info_agrees_with_lerobot_on_ours_and_theirs(tmp_path):
    spec = get_robot_spec("dual_arm")
    ours = tmp_path / "dual_arm"
    write_episodes(spec, make_episodes(spec, 4), ours)
    info = _agrees_with_lerobot(ours)
    assert info["has_iail_metadata"] is True
    theirs = _agrees_with_lerobot(_foreign_dataset(tmp_path / "koch"))
    assert theirs["robot_type"] == "koch" and theirs["has_iail_metadata"] is False

    human = run_iail("dataset", "info", ours)
    assert "dual_arm" in human.stdout and "observation.environment_state" in human.stdout


def test_validate_passes_on_good_datasets(tmp_path):
    spec = get_robot_spec("spark")
    ours = tmp_path / "spark"
    write_episodes(spec, make_episodes(spec, 3), ours)
    for root in (ours, _foreign_dataset(tmp_path / "koch")):
        result = run_iail("dataset", "validate", root)
        assert result.exit_code == 0, result.stdout
        assert validate_dataset(root).ok


def test_validate_reports_every_problem(tmp_path):
    spec = get_robot_spec("spark")
    root = tmp_path / "spark"
    write_episodes(spec, make_episodes(spec, 3, length=10), root)
    data = root / "data/chunk-000/file-000.parquet"
    table = pq.read_table(data)
    ts = table.column("timestamp").to_numpy().copy()
    ts[12] += 1.0  # episode 1, frame 2 off the fps grid
    state = np.stack(table.column("observation.state").to_numpy(zero_copy_only=False)).copy()
    state[25, 0] = np.nan  # a NaN in episode 2
    import pyarrow as pa

    table = table.set_column(table.schema.get_field_index("timestamp"), "timestamp", pa.array(ts, pa.float32()))
    flat = pa.FixedSizeListArray.from_arrays(pa.array(state.reshape(-1), pa.float32()), spec.state_dim)
    table = table.set_column(table.schema.get_field_index("observation.state"), "observation.state", flat)
    pq.write_table(table, data)
    (root / "meta/stats.json").unlink()

    report = validate_dataset(root)
    text = "\n".join(str(p) for p in report.problems)
    assert "episode 1: timestamp at frame 2 is off the 10 fps grid" in text
    assert "'observation.state' has NaN" in text
    assert "meta/stats.json" in text
    assert len(report.problems) == 3

    result = run_iail("dataset", "validate", root, "--json")
    assert result.exit_code == 1
    assert len(json.loads(result.stdout)["problems"]) == 3


def test_not_a_dataset_is_one_line(tmp_path):
    (tmp_path / "empty").mkdir()
    result = run_iail("dataset", "info", tmp_path / "empty")
    assert result.exit_code == 2
    assert result.stderr.strip() == f"error: {tmp_path / 'empty'}: not a LeRobot dataset (no meta/info.json)"
