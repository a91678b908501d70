"""MCAP ingest on files written here with the mcap writers: every frame equals values computed in the test."""

from __future__ import annotations

import bisect
import itertools
import json
import math
import random
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from google.protobuf.wrappers_pb2 import DoubleValue
from mcap.writer import Writer as McapWriter
from mcap_protobuf.schema import register_schema as register_protobuf_schema
from mcap_ros2._dynamic import serialize_dynamic

from iail_data.episode_metadata import read_episode_metadata
from iail_data.ingest.contract import load_contract
from iail_data.ingest.mcap_source import header_stamps, read_mcap
from iail_data.ingest.pipeline import IngestOptions, ingest_mcap
from tests.cli_runner import run_iail

T0 = 1_700_000_000 * 10**9
MS = 1_000_000
JOINTS = ["shoulder_joint", "elbow_joint", "wrist_joint"]
JSON_STAMP_LEAD = 2 * MS  # the JSON channel's header stamps lie 2 ms before its log times

TIME_DEF = "int32 sec\nuint32 nanosec\n"
HEADER_DEF = "builtin_interfaces/Time stamp\nstring frame_id\n"
JOINT_STATE_DEF = (
    "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n"
    f"{'=' * 80}\nMSG: std_msgs/Header\n{HEADER_DEF}{'=' * 80}\nMSG: builtin_interfaces/Time\n{TIME_DEF}"
)
VECTOR3_DEF = "float64 x\nfloat64 y\nfloat64 z\n"
TWIST_DEF = f"Vector3 linear\nVector3 angular\n{'=' * 80}\nMSG: geometry_msgs/Vector3\n{VECTOR3_DEF}"
STRING_DEF = "string data\n"
BOOL_DEF = "bool data\n"


def joint_value(joint: int, i: int) -> float:
    return math.sin(0.1 * i + joint) + 0.5 * joint


def twist_value(which: int, j: int) -> float:
    return 0.3 * math.cos(0.2 * j) if which == 0 else -0.05 * j


def json_value(k: int) -> float:
    return 0.01 * k


def proto_value(m: int) -> float:
    return 100.0 + m


@dataclass
class ArmRecording:
    """What a synthetic recording holds, as plain lists the expected frames are computed from."""

    seconds: float = 4.0
    joint_names: list[str] = field(default_factory=lambda: list(JOINTS))
    nan_twist_at: int | None = None
    backwards_stamp_at: int | None = None
    joint_gap: tuple[float, float] | None = None  # (from s, to s) with no JointState messages
    stamp_jump_at: int | None = None  # header stamps jump forward by 10 s from this message on
    markers: list[tuple[float, object]] = field(default_factory=list)  # (s, "start"/"end" or True/False)
    marker_kind: str = "string"
    labels: list[tuple[float, str]] = field(default_factory=list)
    extra_undecodable: bool = False
    header_offset_s: float = 0.0  # header stamps this far from log time (another clock domain)

    def joint_msgs(self) -> list[tuple[int, int, list[float]]]:
        """(header stamp, log time, positions in JOINTS order) at 50 Hz."""
        out = []
        for i in range(int(self.seconds * 50)):
            stamp = T0 + MS + 20 * MS * i
            if self.joint_gap and self.joint_gap[0] <= (stamp - T0) / 1e9 < self.joint_gap[1]:
                continue
            log = stamp + 3 * MS
            stamp += int(self.header_offset_s * 1e9)
            if self.stamp_jump_at is not None and i >= self.stamp_jump_at:
                stamp += 10 * 10**9
            if self.backwards_stamp_at == i:
                stamp -= 500 * MS
            out.append((stamp, log, [joint_value(j, i) for j in range(3)]))
        return out

    def twist_msgs(self) -> list[tuple[int, list[float]]]:
        out = []
        for j in range(int(self.seconds * 10)):
            vals = [twist_value(0, j), twist_value(1, j)]
            if self.nan_twist_at == j:
                vals[0] = float("nan")
            out.append((T0 + 35 * MS + 100 * MS * j, vals))
        return out

    def json_msgs(self) -> list[tuple[int, float]]:
        return [(T0 + 10 * MS + 50 * MS * k, json_value(k)) for k in range(int(self.seconds * 20))]

    def proto_msgs(self) -> list[tuple[int, float]]:
        return [(T0 + 5 * MS + 200 * MS * m, proto_value(m)) for m in range(int(self.seconds * 5))]


def write_arm_mcap(path: Path, rec: ArmRecording, seed: int = 0) -> Path:
    """One file with ROS 2 (CDR) JointState + Twist, a JSON and a protobuf channel, written in log-time order.

    mcap's own Writer holds every channel; ROS 2 messages are encoded by mcap_ros2's serializer (the one its
    Writer uses), protobuf ones by the message class with mcap_protobuf's schema helper.
    """
    rng = random.Random(seed)
    records: list[tuple[int, str, bytes]] = []
    enc_js = serialize_dynamic("sensor_msgs/msg/JointState", JOINT_STATE_DEF)["sensor_msgs/msg/JointState"]
    enc_tw = serialize_dynamic("geometry_msgs/msg/Twist", TWIST_DEF)["geometry_msgs/msg/Twist"]
    enc_str = serialize_dynamic("std_msgs/msg/String", STRING_DEF)["std_msgs/msg/String"]
    enc_bool = serialize_dynamic("std_msgs/msg/Bool", BOOL_DEF)["std_msgs/msg/Bool"]
    for stamp, log, pos in rec.joint_msgs():
        order = list(range(3))
        rng.shuffle(order)  # joint order differs from message to message
        names = [rec.joint_names[j] for j in order]
        msg = {
            "header": {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9}, "frame_id": "base"},
            "name": names,
            "position": [pos[j] for j in order],
            "velocity": [],
            "effort": [],
        }
        records.append((log, "/arm/joint_states", enc_js(msg)))
    for log, (lx, az) in rec.twist_msgs():
        msg = {"linear": {"x": lx, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": az}}
        records.append((log, "/arm/cmd_vel", enc_tw(msg)))
    for log, width in rec.json_msgs():
        stamp = log - JSON_STAMP_LEAD
        header = {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9}}
        records.append((log, "/arm/gripper", json.dumps({"header": header, "gripper": {"width": width}}).encode()))
    for log, value in rec.proto_msgs():
        records.append((log, "/arm/load", DoubleValue(value=value).SerializeToString()))
    for t, value in rec.markers:
        enc = enc_bool if rec.marker_kind == "bool" else enc_str
        records.append((T0 + int(t * 1e9), "/arm/episode", enc({"data": value})))
    for t, text in rec.labels:
        records.append((T0 + int(t * 1e9), "/arm/label", enc_str({"data": text})))
    if rec.extra_undecodable:
        records.append((T0 + 2 * MS, "/camera/blob", b"\x00\x01\x02"))
    records.sort(key=lambda r: r[0])

    with path.open("wb") as fh:
        writer = McapWriter(fh)
        writer.start(profile="ros2", library="iail-tests")
        ids = {
            "/arm/joint_states": (
                "cdr",
                writer.register_schema("sensor_msgs/msg/JointState", "ros2msg", JOINT_STATE_DEF.encode()),
            ),
            "/arm/cmd_vel": ("cdr", writer.register_schema("geometry_msgs/msg/Twist", "ros2msg", TWIST_DEF.encode())),
            "/arm/gripper": ("json", writer.register_schema("arm.Gripper", "jsonschema", b'{"type": "object"}')),
            "/arm/load": ("protobuf", register_protobuf_schema(writer, DoubleValue)),
            "/arm/episode": (
                "cdr",
                writer.register_schema(
                    "std_msgs/msg/Bool" if rec.marker_kind == "bool" else "std_msgs/msg/String",
                    "ros2msg",
                    (BOOL_DEF if rec.marker_kind == "bool" else STRING_DEF).encode(),
                ),
            ),
            "/arm/label": ("cdr", writer.register_schema("std_msgs/msg/String", "ros2msg", STRING_DEF.encode())),
            "/camera/blob": ("x-vendor-blob", writer.register_schema("vendor/Blob", "x-vendor", b"")),
        }
        channels = {t: writer.register_channel(t, enc, sid) for t, (enc, sid) in ids.items()}
        for log, topic, data in records:
            writer.add_message(channels[topic], log_time=log, data=data, publish_time=log)
        writer.finish()
    return path


ARM_SPEC = {
    "name": "test_arm",
    "embodiment": "arm",
    "fps": 10,
    "horizon": 5,
    "state": {"names": ["shoulder", "elbow", "wrist"]},
    "action": {"names": ["vx", "wz"]},
    "context": [{"name": "tool", "size": 2, "names": ["gripper_width", "load"]}],
}


def arm_contract(**changes) -> dict:
    contract = {
        "robot": "test_arm",
        "source": "mcap",
        "fps": 10,
        "default_task": "move the arm",
        "topics": {
            "/arm/joint_states": {"type": "sensor_msgs/msg/JointState", "time_base": "header", "tolerance_s": 0.05},
            "/arm/cmd_vel": {"type": "geometry_msgs/msg/Twist", "time_base": "log", "tolerance_s": 0.15},
            "/arm/gripper": {"type": "arm.Gripper", "time_base": "log", "tolerance_s": 0.1},
            "/arm/load": {"type": "google.protobuf.DoubleValue", "time_base": "log", "tolerance_s": 0.25},
        },
        "alignment": {"max_gap_s": 0.3},
        "state": [
            {"name": "shoulder", "topic": "/arm/joint_states", "field": "position[name=shoulder_joint]"},
            {"name": "elbow", "topic": "/arm/joint_states", "field": "position[name=elbow_joint]"},
            {
                "name": "wrist",
                "topic": "/arm/joint_states",
                "field": "position[name=wrist_joint]",
                "scale": 2.0,
                "offset": -1.0,
            },
        ],
        "action": [
            {"name": "vx", "topic": "/arm/cmd_vel", "field": "linear.x"},
            {"name": "wz", "topic": "/arm/cmd_vel", "field": "angular.z"},
        ],
        "context": [
            {"name": "gripper_width", "topic": "/arm/gripper", "field": "gripper.width", "scale": 1000.0},
            {"name": "load", "topic": "/arm/load", "field": "value"},
        ],
    }
    for key, value in changes.items():
        contract[key] = value
    return contract


def install_arm_spec(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A descriptions folder holding the test robot's spec (so the shipped specs stay untouched)."""
    desc = tmp_path / "descriptions"
    (desc / "robots").mkdir(parents=True)
    (desc / "robots" / "test_arm.yaml").write_text(yaml.safe_dump(ARM_SPEC))
    monkeypatch.setenv("IAIL_DATASETS_DIR", str(desc))
    return tmp_path


@pytest.fixture
def arm_env(tmp_path, monkeypatch):
    return install_arm_spec(tmp_path, monkeypatch)


def write_contract(tmp_path: Path, contract: dict, name: str = "contract.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(contract, sort_keys=False))
    return path


def expected_frames(
    rec: ArmRecording, fps: int = 10, tolerance_ms=(50, 150, 100, 250), max_gap_ms: int = 300, json_header=False
):
    """The frames an ingest must produce, by plain loops over the message lists (no code shared with the ingest).

    Returns a list of episodes, each a list of (tick ns, state, action, context).
    """
    streams = [
        ([s for s, _, _ in rec.joint_msgs()], [p for _, _, p in rec.joint_msgs()]),
        ([t for t, _ in rec.twist_msgs()], [v for _, v in rec.twist_msgs()]),
        ([t - (JSON_STAMP_LEAD if json_header else 0) for t, _ in rec.json_msgs()], [[v] for _, v in rec.json_msgs()]),
        ([t for t, _ in rec.proto_msgs()], [[v] for _, v in rec.proto_msgs()]),
    ]
    start = min(times[0] for times, _ in streams)
    end = max(times[-1] for times, _ in streams)
    episodes, current, last_key = [], [], None
    k = 0
    while True:
        tick = start + k * 10**9 // fps
        if tick > end:
            break
        k += 1
        ok, picks, key = True, [], []
        for (times, vals), tol in zip(streams, tolerance_ms, strict=True):
            i = bisect.bisect_right(times, tick) - 1
            if i < 0 or tick - times[i] > tol * MS:
                ok = False
                break
            if i + 1 < len(times) and times[i + 1] - times[i] > max_gap_ms * MS and tick > times[i]:
                ok = False
                break
            key.append(sum(1 for a, b in itertools.pairwise(times) if b - a > max_gap_ms * MS and b <= times[i]))
            picks.append(vals[i])
        if not ok:
            if current:
                episodes.append(current)
            current, last_key = [], None
            continue
        if last_key is not None and key != last_key and current:
            episodes.append(current)
            current = []
        last_key = key
        j, tw, gw, ld = picks
        state = [j[0], j[1], 2.0 * j[2] - 1.0]
        current.append((tick, state, list(tw), [1000.0 * gw[0], ld[0]]))
    if current:
        episodes.append(current)
    return episodes


def read_frames(root: Path) -> pd.DataFrame:
    files = sorted((root / "data").glob("**/*.parquet"))
    return pd.concat([pd.read_parquet(f) for f in files]).sort_values("index").reset_index(drop=True)


def test_every_frame_matches_independent_values(arm_env):
    rec = ArmRecording()
    mcap = write_arm_mcap(arm_env / "arm.mcap", rec, seed=3)
    out = arm_env / "out" / "arm_ds"
    result = run_iail("ingest", "mcap", write_contract(arm_env, arm_contract()), mcap, "--out", out, "--json")
    assert result.exit_code == 0, result.stderr
    report = json.loads(result.stdout)
    expected = expected_frames(rec)
    assert len(expected) == 1
    frames = read_frames(out)
    assert report["frames"] == len(frames) == len(expected[0])
    want_state = np.array([f[1] for f in expected[0]], dtype=np.float32)
    want_action = np.array([f[2] for f in expected[0]], dtype=np.float32)
    want_context = np.array([f[3] for f in expected[0]], dtype=np.float32)
    np.testing.assert_array_equal(np.stack(frames["observation.state"]), want_state)
    np.testing.assert_array_equal(np.stack(frames["action"]), want_action)
    np.testing.assert_array_equal(np.stack(frames["observation.environment_state"]), want_context)
    # Tick 0 (the first JointState stamp) comes before the first Twist: warm-up, dropped rather than zero-filled.
    assert report["dropped_ticks"]["warm_up"] == 1
    meta = read_episode_metadata(out)[0]
    assert meta["start_time_ns"] == expected[0][0][0] and meta["end_time_ns"] == expected[0][-1][0]
    assert meta["source_file"] == str(mcap)
    assert set(meta["topics"]) == {"/arm/joint_states", "/arm/cmd_vel", "/arm/gripper", "/arm/load"}
    assert meta["topics"]["/arm/joint_states"]["messages"] == 200
    assert meta["dropped_ticks"]["warm_up"] == 1
    assert meta["labels"] == []


def test_header_stamps_from_bytes_equal_the_decoder(arm_env):
    rec = ArmRecording(seconds=1.0)
    mcap = write_arm_mcap(arm_env / "arm.mcap", rec)
    tm = read_mcap(mcap, {"/arm/joint_states": None}).topics["/arm/joint_states"]
    from_decoder = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in map(tm.decoder, tm.data)]
    assert header_stamps(tm).tolist() == from_decoder == [s for s, _, _ in rec.joint_msgs()]


def test_gap_ends_the_episode(arm_env):
    rec = ArmRecording(seconds=4.0, joint_gap=(1.5, 2.0))
    mcap = write_arm_mcap(arm_env / "arm.mcap", rec)
    contract, spec = load_contract(write_contract(arm_env, arm_contract()))
    report = ingest_mcap(contract, spec, [mcap], IngestOptions(dry_run=True))
    expected = expected_frames(rec)
    assert len(expected) == 2
    assert [e.frames for e in report.sources[0].episodes] == [len(e) for e in expected]
    assert [e.start_time_ns for e in report.sources[0].episodes] == [e[0][0] for e in expected]
    assert report.sources[0].dropped_ticks["gap"] + report.sources[0].dropped_ticks["stale"] > 0


def test_clock_jump_ends_the_episode(arm_env):
    rec = ArmRecording(seconds=4.0, stamp_jump_at=100)
    mcap = write_arm_mcap(arm_env / "arm.mcap", rec)
    contract, spec = load_contract(write_contract(arm_env, arm_contract()))
    report = ingest_mcap(contract, spec, [mcap], IngestOptions(dry_run=True))
    episodes = report.sources[0].episodes
    # JointState 99 (stamp 1.981 s) is the last before its clock steps 10 s ahead: it is not held past its own time
    # across the jump, so the episode ends at the tick 1.901 s, and after the jump no tick has every stream fresh.
    assert len(episodes) == 1
    assert episodes[0].end_time_ns == T0 + MS + 19 * 100 * MS
    assert episodes[0].frames == len([f for f in expected_frames(ArmRecording(seconds=2.0))[0]])


def test_fixed_windows(arm_env):
    rec = ArmRecording(seconds=4.0)
    mcap = write_arm_mcap(arm_env / "arm.mcap", rec)
    contract, spec = load_contract(
        write_contract(arm_env, arm_contract(segmentation={"mode": "windows", "window_s": 1.0}))
    )
    report = ingest_mcap(contract, spec, [mcap], IngestOptions(dry_run=True))
    total = len(expected_frames(rec)[0])
    full, rest = divmod(total, 10)
    lengths = [e.frames for e in report.sources[0].episodes]
    assert lengths == [10] * full + ([rest] if rest >= spec.horizon else [])
    assert report.short_skipped == (1 if 0 < rest < spec.horizon else 0)


@pytest.mark.parametrize("kind", ["string", "bool"])
def test_marker_topic_and_labels(arm_env, kind):
    on, off = ("start", "end") if kind == "string" else (True, False)
    rec = ArmRecording(
        seconds=4.0,
        markers=[(0.5, on), (1.6, off), (2.05, on), (3.5, off)],
        marker_kind=kind,
        labels=[(0.4, "reach"), (0.9, "reach for the red cup on the left"), (2.0, "wave")],
    )
    mcap = write_arm_mcap(arm_env / "arm.mcap", rec)
    seg = {"mode": "marker", "marker_topic": "/arm/episode", "label_topic": "/arm/label"}
    out = arm_env / "marked"
    result = run_iail("ingest", "mcap", write_contract(arm_env, arm_contract(segmentation=seg)), mcap, "--out", out)
    assert result.exit_code == 0, result.stderr
    ticks = [f[0] for f in expected_frames(rec)[0]]
    want = [
        [t for t in ticks if T0 + 500 * MS <= t <= T0 + 1600 * MS],
        [t for t in ticks if T0 + 2050 * MS <= t <= T0 + 3500 * MS],
    ]
    meta = read_episode_metadata(out)
    assert [(m["start_time_ns"], m["end_time_ns"]) for m in meta] == [(w[0], w[-1]) for w in want]
    assert meta[0]["labels"] == ["reach", "reach for the red cup on the left"]
    assert meta[1]["labels"] == ["wave"]
    frames = read_frames(out)
    assert len(frames) == sum(len(w) for w in want)
    tasks = pd.read_parquet(out / "meta" / "tasks.parquet")
    assert set(tasks.index) == {"reach for the red cup on the left", "wave"}


def test_undecodable_unneeded_channel_is_skipped_with_a_warning(arm_env):
    mcap = write_arm_mcap(arm_env / "arm.mcap", ArmRecording(seconds=2.0, extra_undecodable=True))
    result = run_iail("ingest", "mcap", write_contract(arm_env, arm_contract()), mcap, "--dry-run")
    assert result.exit_code == 0, result.stderr
    assert "skipping topic /camera/blob" in result.stderr
    assert "would write 1 episode(s)" in result.stdout
    assert not (arm_env / "out").exists()


def test_several_files_one_dataset(arm_env):
    files = [write_arm_mcap(arm_env / f"arm{i}.mcap", ArmRecording(seconds=2.0), seed=i) for i in range(2)]
    out = arm_env / "two"
    result = run_iail("ingest", "mcap", write_contract(arm_env, arm_contract()), *files, "--out", out, "--json")
    assert result.exit_code == 0, result.stderr
    meta = read_episode_metadata(out)
    assert [m["source_file"] for m in meta] == [str(f) for f in files]
    assert json.loads(result.stdout)["episodes"] == 2


def test_json_header_time_base_and_dry_run_listing(arm_env):
    rec = ArmRecording(seconds=3.0, extra_undecodable=True)
    mcap = write_arm_mcap(arm_env / "arm.mcap", rec)
    contract = arm_contract()
    contract["topics"]["/arm/gripper"]["time_base"] = "header"
    path = write_contract(arm_env, contract)
    result = run_iail("ingest", "mcap", path, mcap, "--dry-run")
    assert result.exit_code == 0, result.stderr
    text = " ".join(result.stdout.split())
    assert "topic /arm/joint_states sensor_msgs/msg/JointState 150 messages 50.00 Hz header time" in text
    assert "topic /arm/cmd_vel geometry_msgs/msg/Twist 30 messages 10.00 Hz log time" in text
    assert "not read: /arm/episode" in text and "/camera/blob (vendor/Blob, 1)" in text
    assert "'warm_up': 1" in text
    expected = expected_frames(rec, json_header=True)[0]
    assert f"would write 1 episode(s), {len(expected)} frames" in text
    assert not any(p.name == "out" for p in arm_env.iterdir())

    out = arm_env / "json_header"
    assert run_iail("ingest", "mcap", path, mcap, "--out", out).exit_code == 0
    frames = read_frames(out)
    np.testing.assert_array_equal(
        np.stack(frames["observation.environment_state"]), np.array([f[3] for f in expected], dtype=np.float32)
    )


def test_help_of_every_ingest_command():
    for command in ("mcap", "table", "lerobot"):
        result = run_iail("ingest", command, "--help")
        assert result.exit_code == 0 and "--dry-run" in result.stdout and "--out" in result.stdout


def test_append_adds_episodes_to_an_existing_dataset(arm_env):
    contract = write_contract(arm_env, arm_contract())
    first = write_arm_mcap(arm_env / "a.mcap", ArmRecording(seconds=2.0), seed=1)
    second = write_arm_mcap(arm_env / "b.mcap", ArmRecording(seconds=3.0), seed=2)
    out = arm_env / "grow"
    assert run_iail("ingest", "mcap", contract, first, "--out", out).exit_code == 0
    result = run_iail("ingest", "mcap", contract, second, "--out", out, "--append", "--json")
    assert result.exit_code == 0, result.stderr
    written = json.loads(result.stdout)["written"]
    lengths = [len(expected_frames(ArmRecording(seconds=s))[0]) for s in (2.0, 3.0)]
    assert written["total_episodes"] == 2 and written["total_frames"] == sum(lengths)
    assert [m["source_file"] for m in read_episode_metadata(out)] == [str(first), str(second)]
