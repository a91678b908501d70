"""`iail viz episode`: the .rrd it writes holds the episode's curves, paths and labels, read back with RrdReader."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.experimental import RrdReader

from iail_data.annotation.store import Label, write_annotation_set
from iail_data.dataset_writer import Episode, write_episodes
from iail_data.robot_spec import get_robot_spec
from iail_models.viz.episode import load_episode, path_groups, save_episode_view
from tests.cli_runner import run_iail

RERUN = Path(sys.executable).with_name("rerun")


def _write(root: Path, robot: str, lengths: list[int], seed: int) -> list[Episode]:
    spec = get_robot_spec(robot)
    rng = np.random.default_rng(seed)
    episodes = [
        Episode(
            state=rng.normal(size=(n, spec.state_dim)),
            action=rng.normal(size=(n, spec.action_dim)),
            task=f"{robot} task {i}",
            context=rng.normal(size=(n, spec.context_dim)) if spec.context_dim else None,
            metadata={"intent": {"phase": "monitoring", "place": f"M{i}"}},
        )
        for i, n in enumerate(lengths)
    ]
    write_episodes(spec, episodes, root)
    return episodes


@pytest.fixture(scope="module")
def diablo(tmp_path_factory):
    """Two episodes of a wheeled biped (x/y path) with a three-level annotation set."""
    root = tmp_path_factory.mktemp("viz") / "diablo"
    episodes = _write(root, "diablo", [9, 12], seed=3)
    labels = {
        i: [
            Label(f"drive to the drawer and pick item {i}", 0, "sim", "world"),
            Label(f"pick item {i}", 1, "rule", "rules-v1"),
            Label("pick", 2, "human", "ana"),
        ]
        for i in range(2)
    }
    write_annotation_set(root, labels, note="test", created_at="2026-12-13T19:00:00Z")
    return root, episodes


def _chunks(path: Path) -> dict[str, list[pa.RecordBatch]]:
    out: dict[str, list[pa.RecordBatch]] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        out.setdefault(chunk.entity_path, []).append(chunk)
    return out


def _column(chunks, name: str) -> list:
    values = []
    for chunk in chunks:
        batch = chunk.to_record_batch()
        if name in batch.schema.names:
            values += batch.column(name).to_pylist()
    return values


def _flat(chunks, name: str) -> list:
    """A component's values over all rows (each row of a component column is a list)."""
    return [v for row in _column(chunks, name) for v in row]


def _views(path: Path) -> set[tuple[str, str]]:
    """(view class, origin) of every view in the recording's blueprint."""
    reader = RrdReader(path)
    views = set()
    for chunk in reader.stream(store=reader.blueprints()[0]).to_chunks():
        batch = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in batch.schema.names:
            kinds = [v for row in batch.column("ViewBlueprint:class_identifier").to_pylist() for v in row]
            origins = [v for row in batch.column("ViewBlueprint:space_origin").to_pylist() for v in row]
            views |= set(zip(kinds, origins, strict=True))
    return views


def _verify(path: Path) -> None:
    done = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "verified without error" in done.stderr + done.stdout


def test_episode_recording_holds_curves_path_and_every_label(diablo, tmp_path):
    root, episodes = diablo
    out = tmp_path / "ep1.rrd"
    summary = save_episode_view(root, 1, out)
    assert summary.path == out and summary.frames == 12 and summary.paths == ["base"]
    _verify(out)
    reader = RrdReader(out)
    assert [r.application_id for r in reader.recordings()] == ["iail_episode"]
    assert len(reader.blueprints()) == 1
    assert _views(out) == {
        ("TimeSeries", "/state"),
        ("TimeSeries", "/action"),
        ("3D", "/world"),
        ("TextLog", "/labels"),
        ("TextDocument", "/episode"),
    }
    chunks = _chunks(out)
    spec = get_robot_spec("diablo")
    expected = {f"/state/{n}" for n in spec.state.names} | {f"/action/{n}" for n in spec.action.names}
    expected |= {"/world/base/path", "/world/base/position", "/labels", "/episode"}
    assert expected <= set(chunks)

    ep = episodes[1]
    timestamps = np.arange(12) / spec.fps
    for j, name in enumerate(spec.state.names):
        entity = chunks[f"/state/{name}"]
        temporal = [c for c in entity if not c.is_static]
        assert {"frame", "time"} <= set(temporal[0].timeline_names)
        scalars = np.array([v[0] for v in _column(temporal, "Scalars:scalars")])
        np.testing.assert_allclose(scalars, ep.state[:, j].astype(np.float32), rtol=1e-6)
        assert _column(entity, "SeriesLines:names") == [[name]]
        assert _column(temporal, "frame") == list(range(12))
        seconds = [t.total_seconds() if hasattr(t, "total_seconds") else t / 1e9 for t in _column(temporal, "time")]
        np.testing.assert_allclose(seconds, timestamps, atol=1e-6)
    actions = np.array([v[0] for v in _column(chunks["/action/omega"], "Scalars:scalars")])
    np.testing.assert_allclose(actions, ep.action[:, 1].astype(np.float32), rtol=1e-6)

    positions = _column(chunks["/world/base/position"], "Points3D:positions")
    assert len(positions) == 12 and all(len(p) == 1 for p in positions)  # one point per frame
    np.testing.assert_allclose([p[0][:2] for p in positions], ep.state[:, :2], rtol=1e-6)
    assert [p[0][2] for p in positions] == [0.0] * 12  # a 2D robot drives on the floor
    strip = _column(chunks["/world/base/path"], "LineStrips3D:strips")
    assert len(strip) == 1 and len(strip[0][0]) == 12

    texts = _flat(chunks["/labels"], "TextLog:text")
    assert texts == [
        "[level 0] drive to the drawer and pick item 1  (sim, world)",
        "[level 1] pick item 1  (rule, rules-v1)",
        "[level 2] pick  (human, ana)",
    ]
    assert _flat(chunks["/labels"], "TextLog:level") == ["L0", "L1", "L2"]
    assert _column(chunks["/labels"], "frame") == [0, 0, 0]
    doc = _flat(chunks["/episode"], "TextDocument:text")[0]
    assert "annotation set: v0001" in doc and '"place": "M1"' in doc and "| 2 | pick | human | ana |" in doc


def test_two_arm_paths_in_3d_and_no_path_without_xy(tmp_path):
    arms = _write(tmp_path / "dual", "dual_arm", [7], seed=1)
    summary = save_episode_view(tmp_path / "dual", 0, tmp_path / "dual.rrd")
    assert summary.paths == ["left", "right"]
    chunks = _chunks(tmp_path / "dual.rrd")
    right = _column(chunks["/world/right/position"], "Points3D:positions")
    names = get_robot_spec("dual_arm").state.names
    cols = [names.index(f"right_{axis}") for axis in "xyz"]
    np.testing.assert_allclose([p[0] for p in right], arms[0].state[:, cols], rtol=1e-6)

    _write(tmp_path / "ur5", "ur5_center", [5], seed=2)
    summary = save_episode_view(tmp_path / "ur5", 0, tmp_path / "ur5.rrd")
    assert summary.paths == []
    chunks = _chunks(tmp_path / "ur5.rrd")
    assert not any(e.startswith("/world") for e in chunks)
    assert ("3D", "/world") not in _views(tmp_path / "ur5.rrd") and len(_views(tmp_path / "ur5.rrd")) == 4
    # Without annotations the episode's LeRobot task is its one label, at level 0 from the dataset.
    assert _flat(chunks["/labels"], "TextLog:text") == ["[level 0] ur5_center task 0  (dataset)"]
    _verify(tmp_path / "ur5.rrd")


def test_path_groups_need_x_and_y_with_a_shared_prefix():
    names = ["x", "y", "vx", "qx", "qy", "hand_x", "hand_y", "hand_z", "ee_x", "grip"]
    groups = path_groups(names)
    assert [(g.name, g.columns) for g in groups] == [("base", (0, 1)), ("hand", (5, 6, 7))]


def test_cli_saves_to_the_recordings_folder_by_default(diablo, isolated_home, tmp_path):
    root, _ = diablo
    out = run_iail("viz", "episode", root, "--episode", "0", "--json")
    assert out.exit_code == 0, out.stderr
    summary = json.loads(out.stdout)
    path = isolated_home / "recordings" / "diablo-episode-0.rrd"
    assert summary["path"] == str(path) and path.exists() and summary["frames"] == 9
    assert len(_flat(_chunks(path)["/labels"], "TextLog:text")) == 3
    human = run_iail("viz", "episode", root, "-e", "1", "--save", tmp_path / "x.rrd")
    assert human.exit_code == 0 and "12 frames" in human.stdout and "3 label(s)" in human.stdout
    assert [p.name for p in tmp_path.iterdir() if p.suffix == ".rrd"] == ["x.rrd"]  # no temp file left


def test_cli_errors_are_one_line(diablo, tmp_path):
    root, _ = diablo
    cases = [
        (("viz", "episode", root, "--episode", "5"), "no episode 5 (the dataset has episodes 0..1)"),
        (("viz", "episode", tmp_path / "nothing", "--episode", "0"), "no such dataset directory"),
        (("viz", "episode", root, "--save", tmp_path / "a.txt"), "must end in .rrd"),
        (("viz", "episode", root, "--save", tmp_path / "a.rrd", "--spawn"), "choose one of"),
    ]
    for args, needle in cases:
        out = run_iail(*args)
        assert out.exit_code == 2, out.stdout
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0], out.stderr
    assert not any(p.suffix == ".rrd" for p in tmp_path.iterdir())


def test_loaded_frames_equal_the_written_episode(diablo, tmp_path):
    root, episodes = diablo
    copy = Path(shutil.copytree(root, tmp_path / "copy"))
    frames = load_episode(copy, 0)
    np.testing.assert_array_equal(frames.state, episodes[0].state.astype(np.float32))
    np.testing.assert_array_equal(frames.action, episodes[0].action.astype(np.float32))
    assert frames.task == "drive to the drawer and pick item 0" and frames.annotation_set == "v0001"
    assert [lb.level for lb in frames.labels] == [0, 1, 2]
