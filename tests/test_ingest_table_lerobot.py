"""Table (CSV / Parquet) and LeRobot v3 input through the committed example contracts; every frame is checked."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from iail_data.dataset_writer import Episode, write_episodes
from iail_data.episode_metadata import read_episode_metadata
from iail_data.paths import PROJECT_ROOT
from iail_data.robot_spec import get_robot_spec, load_robot_spec
from tests.cli_runner import run_iail

CONTRACTS = PROJECT_ROOT / "datasets" / "contracts"


def flight_table(rows_per_flight=(50, 44, 10)) -> pd.DataFrame:
    """Flights sampled at 20 Hz (t = 0.05 i); the third is too short for the spec's 20-step horizon at 10 fps."""
    parts = []
    for f, n in enumerate(rows_per_flight):
        i = np.arange(n)
        parts.append(
            pd.DataFrame(
                {
                    "flight": f"flight-{f}",
                    "t": 0.05 * i,
                    "pos_x": np.sin(0.1 * i) + f,
                    "pos_y": np.cos(0.1 * i),
                    "pos_z": 1.0 + 0.01 * i,
                    "yaw_deg": 3.0 * i,
                    "cmd_vx": 0.1 * i,
                    "cmd_vy": -0.2 * i,
                    "cmd_vz": 0.0 * i + f,
                    "cmd_yaw_rate": 0.5 * np.ones(n),
                }
            )
        )
    return pd.concat(parts, ignore_index=True)


def expected_from_table(df: pd.DataFrame, flight: str) -> tuple[np.ndarray, np.ndarray]:
    """At 10 fps over 20 Hz rows the row at or before each tick is every second row, starting with the first."""
    rows = df[df.flight == flight].iloc[::2]
    state = np.stack([rows.pos_x, rows.pos_y, rows.pos_z, np.deg2rad(rows.yaw_deg)], axis=1)
    action = rows[["cmd_vx", "cmd_vy", "cmd_vz", "cmd_yaw_rate"]].to_numpy()
    return state.astype(np.float32), action.astype(np.float32)


def read_frames(root: Path) -> pd.DataFrame:
    files = sorted((root / "data").glob("**/*.parquet"))
    return pd.concat([pd.read_parquet(f) for f in files]).sort_values("index").reset_index(drop=True)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_table_ingest_every_frame(tmp_path, suffix):
    df = flight_table()
    path = tmp_path / f"flights{suffix}"
    df.to_csv(path, index=False) if suffix == ".csv" else df.to_parquet(path, index=False)
    out = tmp_path / "tello_ds"
    result = run_iail("ingest", "table", CONTRACTS / "tello_table.yaml", path, "--out", out, "--json")
    assert result.exit_code == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["episodes"] == 2 and report["short_skipped"] == 1
    frames = read_frames(out)
    state = np.stack(frames["observation.state"])
    action = np.stack(frames["action"])
    s0, a0 = expected_from_table(df, "flight-0")
    s1, a1 = expected_from_table(df, "flight-1")
    np.testing.assert_allclose(state, np.concatenate([s0, s1]), rtol=0, atol=1e-6)
    np.testing.assert_allclose(action, np.concatenate([a0, a1]), rtol=0, atol=1e-6)
    meta = read_episode_metadata(out)
    assert [m["source_episode"] for m in meta] == ["flight-0", "flight-1"]
    assert all(m["source_file"] == str(path) for m in meta)


def test_table_dry_run_writes_nothing(tmp_path):
    path = tmp_path / "flights.csv"
    flight_table().to_csv(path, index=False)
    result = run_iail("ingest", "table", CONTRACTS / "tello_table.yaml", path, "--dry-run")
    assert result.exit_code == 0, result.stderr
    assert "would write 2 episode(s), 47 frames of robot tello" in result.stdout.replace("\n", " ")
    assert [p.name for p in tmp_path.iterdir() if p.name not in ("iail-home", "lerobot-home")] == ["flights.csv"]


@pytest.mark.parametrize(
    ("mutate", "needles"),
    [
        (lambda df: df.drop(columns=["cmd_vy"]), ["column 'cmd_vy'", "not in the table"]),
        (lambda df: df.assign(pos_z=df.pos_z.where(df.index != 7, np.nan)), ["column 'pos_z'", "nan", "row 7"]),
        (lambda df: df.assign(t=df.t.where(df.index != 5, 0.0)), ["flight-0", "time goes backwards", "row 5"]),
    ],
    ids=["missing-column", "nan", "time-backwards"],
)
def test_table_bad_input(tmp_path, mutate, needles):
    path = tmp_path / "flights.csv"
    mutate(flight_table()).to_csv(path, index=False)
    out = tmp_path / "out" / "ds"
    result = run_iail("ingest", "table", CONTRACTS / "tello_table.yaml", path, "--out", out)
    assert result.exit_code == 2
    line = [ln for ln in result.stderr.strip().splitlines() if not ln.startswith("ingest ")]
    assert len(line) == 1 and line[0].startswith("error: ")
    for needle in needles:
        assert needle in line[0], line[0]
    assert not out.exists()


SOURCE_SPEC = {
    "name": "other_quad",
    "embodiment": "drone",
    "fps": 20,
    "horizon": 10,
    "state": {"names": ["battery", "heading", "pos_z", "pos_y", "pos_x"]},
    "action": {"names": ["heading_rate", "vel_z", "vel_y", "vel_x"]},
}


def write_source_dataset(root: Path, tmp_path: Path) -> tuple[list[Episode], int]:
    """Another lab's 20 fps quadrotor dataset with its own ordering of state and action and a task per episode."""
    spec_path = tmp_path / "specs" / "other_quad.yaml"
    spec_path.parent.mkdir(parents=True, exist_ok=True)
    spec_path.write_text(yaml.safe_dump(SOURCE_SPEC))
    spec = load_robot_spec(spec_path)
    rng = np.random.default_rng(0)
    tasks = ["hover near the door", "fly to the blue box on the shelf and face it"]
    episodes = [
        Episode(state=rng.normal(size=(n, 5)), action=rng.normal(size=(n, 4)), task=task)
        for n, task in zip((60, 45), tasks, strict=True)
    ]
    write_episodes(spec, episodes, root, repo_id="otherlab/quad")
    return episodes, spec.fps


def check_lerobot_result(out: Path, episodes: list[Episode]) -> None:
    frames = read_frames(out)
    state = np.stack(frames["observation.state"])
    action = np.stack(frames["action"])
    # 20 fps -> 10 fps: the frame at or before each tick is every second source frame.
    want_state = np.concatenate([ep.state[::2][:, [4, 3, 2, 1]] for ep in episodes]).astype(np.float32)
    want_action = np.concatenate([ep.action[::2][:, [3, 2, 1, 0]] for ep in episodes]).astype(np.float32)
    np.testing.assert_array_equal(state, want_state)
    np.testing.assert_array_equal(action, want_action)
    meta = read_episode_metadata(out)
    assert [m["labels"] for m in meta] == [[ep.task] for ep in episodes]
    tasks = pd.read_parquet(out / "meta" / "tasks.parquet")
    assert set(tasks.index) == {ep.task for ep in episodes}
    assert [m["source_episode"] for m in meta] == [0, 1]


def test_lerobot_directory_ingest(tmp_path):
    src = tmp_path / "src_ds"
    episodes, _ = write_source_dataset(src, tmp_path)
    out = tmp_path / "tello_ds"
    result = run_iail("ingest", "lerobot", CONTRACTS / "tello_lerobot.yaml", src, "--out", out)
    assert result.exit_code == 0, result.stderr
    check_lerobot_result(out, episodes)
    assert get_robot_spec("tello").fps == 10


def test_lerobot_repo_id_from_the_local_cache(tmp_path, monkeypatch):
    cache = tmp_path / "lerobot-cache"
    monkeypatch.setenv("HF_LEROBOT_HOME", str(cache))
    episodes, _ = write_source_dataset(cache / "otherlab" / "quad", tmp_path)
    out = tmp_path / "tello_ds"
    result = run_iail("ingest", "lerobot", CONTRACTS / "tello_lerobot.yaml", "otherlab/quad", "--out", out)
    assert result.exit_code == 0, result.stderr
    check_lerobot_result(out, episodes)


def test_lerobot_bad_input(tmp_path):
    src = tmp_path / "src_ds"
    write_source_dataset(src, tmp_path)
    contract = yaml.safe_load((CONTRACTS / "tello_lerobot.yaml").read_text())
    contract["state"][3]["field"] = "observation.state[name=yaw]"
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(contract))
    out = tmp_path / "out"
    result = run_iail("ingest", "lerobot", bad, src, "--out", out)
    assert result.exit_code == 2
    assert "no element named 'yaw'" in result.stderr and str(src) in result.stderr
    result = run_iail("ingest", "lerobot", CONTRACTS / "tello_lerobot.yaml", "nobody/nothing", "--out", out)
    assert result.exit_code == 2 and "not in the local LeRobot cache" in result.stderr
    assert not out.exists()
