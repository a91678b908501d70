"""Robot specs: the shipped ones load and fit their bodies; broken ones give one line naming file and field."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from iail_data.robot_spec import RobotSpecError, get_robot_spec, list_robot_specs, load_robot_spec
from tests.cli_runner import run_iail

PAPER_ROBOTS = {
    "team": {"tello", "dual_arm", "spark", "cuboat", "single_arm", "pepper", "diablo"},
    "monitoring": {"monitor_pepper", "monitor_drone", "monitor_carter", "monitor_biped"},
    "picking": {"ur5_left", "ur5_center", "ur5_right"},
}


def test_every_paper_robot_has_a_spec_in_its_world():
    by_world: dict[str, set[str]] = {}
    for spec in list_robot_specs():
        by_world.setdefault(spec.world or "", set()).add(spec.name)
    for world, robots in PAPER_ROBOTS.items():
        assert robots <= by_world.get(world, set()), world


def test_specs_fit_their_bodies():
    # A drone is not an arm with other names: different embodiments have different spaces.
    tello, dual, cuboat = get_robot_spec("tello"), get_robot_spec("dual_arm"), get_robot_spec("cuboat")
    assert {"x", "y", "z"} <= set(tello.state.names)
    assert tello.embodiment != dual.embodiment
    assert tello.state.names != dual.state.names
    assert "z" not in cuboat.state.names  # a boat stays on the water
    team_spaces = {
        (tuple(get_robot_spec(r).state.names), tuple(get_robot_spec(r).action.names)) for r in PAPER_ROBOTS["team"]
    }
    assert len(team_spaces) == len(PAPER_ROBOTS["team"])


def test_lerobot_features_follow_the_spec():
    spec = get_robot_spec("dual_arm")
    feats = spec.lerobot_features()
    assert feats["observation.state"]["shape"] == (spec.state_dim,)
    assert feats["action"]["names"] == list(spec.action.names)
    assert feats["observation.environment_state"]["shape"] == (spec.context_dim,)
    assert len(spec.context_names) == spec.context_dim
    assert spec.context_slice(spec.context[-1].name).stop == spec.context_dim


def _write(tmp_path: Path, name: str, body: dict) -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(body))
    return path


def _good(name: str = "probe") -> dict:
    return {
        "name": name,
        "embodiment": "drone",
        "fps": 10,
        "horizon": 20,
        "state": {"names": ["x", "y"]},
        "action": {"names": ["vx", "vy"]},
        "context": [{"name": "targets", "size": 3}],
    }


@pytest.mark.parametrize(
    ("mutate", "field_in_message"),
    [
        (lambda b: b.pop("fps"), "fps"),
        (lambda b: b.update(horizon="long"), "horizon"),
        (lambda b: b["state"].update(names=["x", "x"]), "state"),
        (lambda b: b["context"].append({"name": "targets", "size": 2}), "context"),
        (lambda b: b["context"][0].update(size=-3), "context.0.size"),
        (lambda b: b["action"].update(size=5), "action"),
    ],
    ids=[
        "missing-field",
        "wrong-type",
        "duplicate-state-names",
        "duplicate-context-names",
        "negative-size",
        "size-mismatch",
    ],
)
def test_broken_spec_is_one_clear_line_and_exit_2(tmp_path, mutate, field_in_message):
    body = _good()
    mutate(body)
    path = _write(tmp_path, "probe", body)
    with pytest.raises(RobotSpecError) as err:
        load_robot_spec(path)
    message = str(err.value)
    assert str(path) in message and field_in_message in message and "\n" not in message

    result = run_iail("robots", "validate", path)
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(path) in lines[0]


def test_name_must_match_file(tmp_path):
    path = _write(tmp_path, "other", _good("probe"))
    with pytest.raises(RobotSpecError, match="must match the file name"):
        load_robot_spec(path)


def test_cli_lists_and_shows_specs():
    listed = run_iail("robots", "list", "--json")
    assert listed.exit_code == 0
    import json

    rows = {r["name"]: r for r in json.loads(listed.stdout)}
    assert rows["tello"]["action_dim"] == get_robot_spec("tello").action_dim
    shown = run_iail("robots", "show", "pepper")
    assert shown.exit_code == 0 and "hand_x" in shown.stdout
    missing = run_iail("robots", "show", "wall_e")
    assert missing.exit_code == 2 and "unknown robot 'wall_e'" in missing.stderr
