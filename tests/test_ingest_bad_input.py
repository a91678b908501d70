"""Every bad input the ingest can meet: one line naming file/topic/field/time, exit code 2, no dataset written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.cli_runner import run_iail
from tests.test_ingest_mcap import ArmRecording, arm_contract, install_arm_spec, write_arm_mcap, write_contract


@pytest.fixture
def arm_env(tmp_path, monkeypatch):
    return install_arm_spec(tmp_path, monkeypatch)


def _fails_cleanly(result, out: Path, *needles: str) -> str:
    assert result.exit_code == 2, (result.stdout, result.stderr)
    # Above the error there may be the progress bar's last state (stderr, not a terminal here); nothing else.
    lines = [ln for ln in result.stderr.strip().splitlines() if not ln.startswith("ingest ")]
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    assert not out.exists()
    assert not out.parent.exists() or not any(out.parent.iterdir()), list(out.parent.iterdir())
    return lines[0]


def _ingest(env: Path, rec: ArmRecording, contract: dict, *extra: str):
    mcap = write_arm_mcap(env / "arm.mcap", rec)
    out = env / "out" / "ds"
    return run_iail("ingest", "mcap", write_contract(env, contract), mcap, "--out", out, *extra), out, mcap


def test_truncated_mcap(arm_env):
    mcap = write_arm_mcap(arm_env / "arm.mcap", ArmRecording(seconds=1.0))
    data = mcap.read_bytes()
    cut = arm_env / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    out = arm_env / "out" / "ds"
    result = run_iail("ingest", "mcap", write_contract(arm_env, arm_contract()), cut, "--out", out)
    _fails_cleanly(result, out, str(cut))


def test_corrupt_mcap(arm_env):
    mcap = write_arm_mcap(arm_env / "arm.mcap", ArmRecording(seconds=1.0))
    data = bytearray(mcap.read_bytes())
    data[:8] = b"NOTMCAP!"
    bad = arm_env / "bad.mcap"
    bad.write_bytes(bytes(data))
    out = arm_env / "out" / "ds"
    result = run_iail("ingest", "mcap", write_contract(arm_env, arm_contract()), bad, "--out", out)
    _fails_cleanly(result, out, str(bad), "not a readable MCAP file")


def test_damaged_chunk(arm_env):
    mcap = write_arm_mcap(arm_env / "arm.mcap", ArmRecording(seconds=1.0))
    data = bytearray(mcap.read_bytes())
    data[len(data) // 3] ^= 0xFF  # inside the (compressed, CRC-checked) data chunk
    bad = arm_env / "damaged.mcap"
    bad.write_bytes(bytes(data))
    out = arm_env / "out" / "ds"
    result = run_iail("ingest", "mcap", write_contract(arm_env, arm_contract()), bad, "--out", out)
    _fails_cleanly(result, out, str(bad), "not a readable MCAP file")


def test_missing_topic(arm_env):
    contract = arm_contract()
    contract["topics"]["/arm/joints"] = contract["topics"].pop("/arm/joint_states")
    for feat in contract["state"]:
        feat["topic"] = "/arm/joints"
    result, out, mcap = _ingest(arm_env, ArmRecording(seconds=1.0), contract)
    _fails_cleanly(result, out, str(mcap), "topic /arm/joints", "not in the file")


def test_field_path_not_in_message(arm_env):
    contract = arm_contract()
    contract["action"][0]["field"] = "linear.q"
    result, out, _ = _ingest(arm_env, ArmRecording(seconds=1.0), contract)
    _fails_cleanly(result, out, "/arm/cmd_vel", "linear.q", "no 'q'", "log time")


def test_joint_name_not_in_joint_state(arm_env):
    rec = ArmRecording(seconds=1.0, joint_names=["shoulder_joint", "elbow_joint", "wrist"])
    result, out, _ = _ingest(arm_env, rec, arm_contract())
    _fails_cleanly(result, out, "/arm/joint_states", "wrist_joint", "not in the message's name list", "log time")


@pytest.mark.parametrize("value", ["nan", "inf"])
def test_non_finite_value(arm_env, value):
    rec = ArmRecording(seconds=1.0, nan_twist_at=5)
    if value == "inf":
        rec_msgs = rec.twist_msgs

        def with_inf():
            msgs = rec_msgs()
            t, v = msgs[5]
            msgs[5] = (t, [float("inf"), v[1]])
            return msgs

        rec.twist_msgs = with_inf  # type: ignore[method-assign]
    result, out, _ = _ingest(arm_env, rec, arm_contract())
    t5 = rec.twist_msgs()[5][0]
    _fails_cleanly(result, out, "/arm/cmd_vel", "linear.x", value, f"log time {t5} ns")


def test_timestamps_going_backwards(arm_env):
    rec = ArmRecording(seconds=1.0, backwards_stamp_at=30)
    result, out, _ = _ingest(arm_env, rec, arm_contract())
    log30 = rec.joint_msgs()[30][1]
    _fails_cleanly(result, out, "/arm/joint_states", "goes backwards", f"log time {log30} ns")


def test_short_episode_skipped_with_a_count_or_an_error_under_strict(arm_env):
    # A JointState gap at 1.5-2.0 s leaves ~14 frames before it and 3 after it: the spec's horizon is 5.
    rec = ArmRecording(seconds=2.3, joint_gap=(1.5, 2.0))
    result, out, _ = _ingest(arm_env, rec, arm_contract(), "--json")
    assert result.exit_code == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["short_skipped"] == 1 and report["episodes"] == 1
    assert report["dropped_ticks"]["short_episodes"] == 3
    assert out.exists()

    out2 = arm_env / "strict" / "ds"
    mcap = arm_env / "arm.mcap"
    result = run_iail("ingest", "mcap", write_contract(arm_env, arm_contract()), mcap, "--out", out2, "--strict")
    _fails_cleanly(result, out2, str(mcap), "3 frames", "horizon 5", "--strict")


def test_feature_sizes_that_do_not_match_the_spec(arm_env):
    contract = arm_contract()
    contract["state"] = contract["state"][:2]
    result, out, _ = _ingest(arm_env, ArmRecording(seconds=1.0), contract)
    _fails_cleanly(result, out, "contract.yaml", "field 'state'", "2 values mapped", "has 3")


def test_feature_names_that_do_not_match_the_spec(arm_env):
    contract = arm_contract()
    contract["action"][1]["name"] = "yaw"
    result, out, _ = _ingest(arm_env, ArmRecording(seconds=1.0), contract)
    _fails_cleanly(result, out, "contract.yaml", "field 'action.1.name'", "'yaw'", "'wz'")


def test_unknown_robot(arm_env):
    result, out, _ = _ingest(arm_env, ArmRecording(seconds=1.0), arm_contract(robot="nosuch"))
    _fails_cleanly(result, out, "contract.yaml", "field 'robot'", "unknown robot 'nosuch'")


def test_contract_field_errors_name_file_and_field(arm_env):
    contract = arm_contract()
    contract["topics"]["/arm/cmd_vel"]["time_base"] = "gps"
    result, out, _ = _ingest(arm_env, ArmRecording(seconds=1.0), contract)
    _fails_cleanly(result, out, "contract.yaml", "topics./arm/cmd_vel.time_base")


def test_needed_channel_that_cannot_be_decoded(arm_env):
    contract = arm_contract()
    contract["topics"]["/camera/blob"] = {"type": "vendor/Blob"}
    contract["context"][1] = {"name": "load", "topic": "/camera/blob", "field": "value"}
    del contract["topics"]["/arm/load"]
    result, out, _ = _ingest(arm_env, ArmRecording(seconds=1.0, extra_undecodable=True), contract)
    _fails_cleanly(result, out, "topic /camera/blob", "cannot be decoded", "x-vendor-blob")


def test_topic_of_another_type(arm_env):
    contract = arm_contract()
    contract["topics"]["/arm/cmd_vel"]["type"] = "geometry_msgs/msg/TwistStamped"
    result, out, _ = _ingest(arm_env, ArmRecording(seconds=1.0), contract)
    _fails_cleanly(result, out, "topic /arm/cmd_vel", "geometry_msgs/msg/Twist", "TwistStamped")


def test_clock_domains_are_not_mixed(arm_env):
    rec = ArmRecording(seconds=1.0, header_offset_s=-3600.0)  # header stamps from a clock an hour behind
    result, out, _ = _ingest(arm_env, rec, arm_contract())
    _fails_cleanly(result, out, "/arm/joint_states", "different clock domains")


def test_existing_output_is_left_alone(arm_env):
    out = arm_env / "out" / "ds"
    out.mkdir(parents=True)
    (out / "keep.txt").write_text("mine")
    mcap = write_arm_mcap(arm_env / "arm.mcap", ArmRecording(seconds=1.0))
    result = run_iail("ingest", "mcap", write_contract(arm_env, arm_contract()), mcap, "--out", out)
    assert result.exit_code == 2 and "already exists" in result.stderr
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


def test_bad_second_file_leaves_nothing(arm_env):
    good = write_arm_mcap(arm_env / "good.mcap", ArmRecording(seconds=1.0))
    bad = write_arm_mcap(arm_env / "bad.mcap", ArmRecording(seconds=1.0, nan_twist_at=3))
    out = arm_env / "out" / "ds"
    result = run_iail("ingest", "mcap", write_contract(arm_env, arm_contract()), good, bad, "--out", out)
    _fails_cleanly(result, out, str(bad), "nan")
