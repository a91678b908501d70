"""Generated expert datasets: lerobot loads them, they validate, carry structured intents, and are byte-reproducible."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from iail_data.dataset_inspect import validate_dataset
from iail_data.episode_metadata import read_episode_metadata
from iail_data.intent import Intent
from iail_data.sim import generate_datasets, load_world
from iail_data.sim.describe import describe_intent
from iail_data.trajectory import load_trajectories
from tests.cli_runner import run_iail


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and (p.suffix in (".parquet", ".json", ".jsonl"))
    }


def test_team_datasets_load_validate_and_carry_intents(tmp_path):
    world = load_world("team")
    summary = generate_datasets(world, 3, seed=7, out_dir=tmp_path / "team")
    assert [r.robot for r in summary.robots] == world.robots
    for r in summary.robots:
        spec = world.spec(r.robot)
        ds = LeRobotDataset(f"local/{r.robot}", root=r.root)
        assert ds.num_episodes == 3 and ds.meta.robot_type == r.robot
        frame = ds[0]
        assert tuple(frame["observation.state"].shape) == (spec.state_dim,)
        assert tuple(frame["action"].shape) == (spec.action_dim,)
        report = validate_dataset(r.root)
        assert report.ok, report.problems
        records = read_episode_metadata(r.root)
        tasks = ds.meta.tasks.index.tolist()
        for rec in records:
            intent = Intent.from_dict(rec["intent"])
            assert rec["achieved"] == rec["intent"] and rec["world"] == "team" and rec["robot"] == r.robot
            assert describe_intent(intent) in tasks
        traj = load_trajectories(r.root)
        assert traj.actions.shape == (3, spec.horizon, spec.action_dim)
        assert traj.states.shape == (3, spec.state_dim + spec.context_dim)


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path):
    a = generate_datasets("monitoring", 4, seed=3, out_dir=tmp_path / "a", robots=["monitor_drone", "monitor_biped"])
    b = generate_datasets("monitoring", 4, seed=3, out_dir=tmp_path / "b", robots=["monitor_drone", "monitor_biped"])
    c = generate_datasets("monitoring", 4, seed=4, out_dir=tmp_path / "c", robots=["monitor_drone"])
    for ra, rb in zip(a.robots, b.robots, strict=True):
        fa, fb = _files(ra.root), _files(rb.root)
        assert fa.keys() == fb.keys() and any(k.endswith(".parquet") for k in fa)
        assert fa == fb
    data = [k for k in _files(c.robots[0].root) if k.startswith("data/")]
    assert _files(c.robots[0].root)[data[0]] != _files(a.robots[0].root)[data[0]]


def test_a_robot_generated_alone_equals_it_generated_with_the_others(tmp_path):
    alone = generate_datasets("team", 2, seed=5, out_dir=tmp_path / "alone", robots=["spark"])
    pair = generate_datasets("team", 2, seed=5, out_dir=tmp_path / "pair", robots=["tello", "spark"])
    assert _files(alone.robots[0].root) == _files(pair.robots[1].root)


def test_cli_generate_and_bad_input_leaves_nothing(tmp_path):
    out = tmp_path / "picked"
    result = run_iail(
        "sim",
        "generate",
        "--world",
        "picking",
        "-n",
        "2",
        "--seed",
        "1",
        "--out",
        str(out),
        "--robot",
        "ur5_right",
        "--json",
    )
    assert result.exit_code == 0, result.stderr
    assert '"episodes": 2' in result.stdout
    assert validate_dataset(out / "ur5_right").ok
    bad = run_iail("sim", "generate", "--world", "picking", "-n", "2", "--out", str(tmp_path / "x"), "--robot", "r2d2")
    assert bad.exit_code == 2 and "no robot 'r2d2'" in bad.stderr
    assert not (tmp_path / "x").exists()
    again = run_iail("sim", "generate", "--world", "picking", "-n", "1", "--out", str(out), "--robot", "ur5_right")
    assert again.exit_code == 2 and "already exists" in again.stderr
    assert np.isclose(LeRobotDataset("local/ur5_right", root=out / "ur5_right").num_episodes, 2)


def test_parallel_workers_write_the_same_bytes(tmp_path):
    one = generate_datasets("team", 2, seed=9, out_dir=tmp_path / "one", robots=["tello", "cuboat"])
    two = generate_datasets("team", 2, seed=9, out_dir=tmp_path / "two", robots=["tello", "cuboat"], workers=2)
    for a, b in zip(one.robots, two.robots, strict=True):
        assert a.robot == b.robot and _files(a.root) == _files(b.root)
