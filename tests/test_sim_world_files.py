"""World files: they load, match the robot specs, and a wrong robot, area or item is one clear line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from iail_data.robot_spec import get_robot_spec
from iail_data.sim import list_worlds, load_world, load_world_from
from iail_data.sim.world_file import WorldFileError, worlds_dir
from tests.cli_runner import run_iail


def _variant(tmp_path: Path, name: str, edit) -> Path:
    raw = yaml.safe_load((worlds_dir() / f"{name}.yaml").read_text())
    edit(raw)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_three_worlds_with_the_papers_robots():
    assert list_worlds() == ["team", "monitoring", "picking"]
    assert load_world("team").robots == ["tello", "cuboat", "diablo", "spark", "pepper", "single_arm", "dual_arm"]
    assert load_world("monitoring").robots == ["monitor_pepper", "monitor_drone", "monitor_carter", "monitor_biped"]
    assert load_world("picking").robots == ["ur5_left", "ur5_center", "ur5_right"]


def test_every_world_robot_spec_matches_its_embodiment():
    for name in list_worlds():
        world = load_world(name)
        for robot in world.robots:
            spec = get_robot_spec(robot)
            emb = world.embodiments[robot]
            assert tuple(spec.state.names) == emb.state_names
            assert tuple(spec.action.names) == emb.action_names
            assert (spec.horizon, spec.fps) == (20, 10)


def test_unknown_robot_is_one_line(tmp_path):
    path = _variant(tmp_path, "team", lambda raw: raw["robots"].update({"wall_e": raw["robots"]["spark"]}))
    with pytest.raises(WorldFileError) as err:
        load_world_from(path)
    assert "robots.wall_e" in str(err.value) and "unknown robot 'wall_e'" in str(err.value)
    assert "\n" not in str(err.value)


def test_unknown_area_is_one_line(tmp_path):
    path = _variant(tmp_path, "team", lambda raw: raw["robots"]["cuboat"]["tasks"][0]["places"].append("M9"))
    with pytest.raises(WorldFileError, match=r"robots\.cuboat\.tasks\[0\]\.places: unknown area 'M9'"):
        load_world_from(path)


def test_unknown_item_is_one_line(tmp_path):
    path = _variant(tmp_path, "team", lambda raw: raw["areas"]["I2"]["items"].append("golden_hammer"))
    with pytest.raises(WorldFileError, match=r"areas\.I2\.items: unknown item 'golden_hammer'"):
        load_world_from(path)
    path = _variant(tmp_path, "picking", lambda raw: raw["robots"]["ur5_left"]["items"].append("rubber_duck"))
    with pytest.raises(WorldFileError, match=r"robots\.ur5_left\.items: unknown item 'rubber_duck'"):
        load_world_from(path)


def test_bad_embodiment_parameter_is_one_line(tmp_path):
    path = _variant(tmp_path, "team", lambda raw: raw["robots"]["tello"]["params"].update({"warp_drive": 9}))
    with pytest.raises(Exception, match="has no parameter 'warp_drive'"):
        load_world_from(path)


def test_cli_worlds_and_unknown_world():
    result = run_iail("sim", "worlds", "--json")
    assert result.exit_code == 0
    assert "single_arm" in result.stdout and "monitor_carter" in result.stdout
    rows = {row["world"]: row for row in json.loads(result.stdout)}
    assert rows["team"]["tracking_gain"] == 0.5 and rows["team"]["noise"]["actuator_std"] == 0.03
    bad = run_iail("sim", "generate", "--world", "mars", "-n", "1")
    assert bad.exit_code == 2
    assert bad.stderr.strip() == "error: unknown world 'mars' (known: team, monitoring, picking)"
