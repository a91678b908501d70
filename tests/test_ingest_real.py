"""The real flight recording (../shared/data/mcap, read as it is) ingested through the committed cub1 contract."""

from __future__ import annotations

import bisect
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from iail_data.dataset_inspect import validate_dataset
from iail_data.episode_metadata import read_episode_metadata
from iail_data.lerobot_io import LeRobotDataset
from iail_data.paths import PROJECT_ROOT
from tests.cli_runner import run_iail

FLIGHT = "cub_stabilize_2025_11_13.mcap"
CONTRACT = PROJECT_ROOT / "datasets" / "contracts" / "cub1.yaml"


def shared_mcap_dir() -> Path:
    """`shared/` beside the repository (as CI lays it out), or wherever IAIL_SHARED_DIR points."""
    shared = Path(os.environ.get("IAIL_SHARED_DIR", Path(__file__).resolve().parents[2] / "shared"))
    return shared / "data" / "mcap"


@pytest.fixture(scope="module")
def flight() -> Path:
    path = shared_mcap_dir() / FLIGHT
    if not path.is_file():
        pytest.fail(f"real flight recording missing: expected {path} (set IAIL_SHARED_DIR to the shared/ folder)")
    return path


@pytest.fixture(scope="module")
def decoded(flight):
    """Every message decoded by mcap_ros2 itself: pose (header stamp, xyz, quaternion) and RC (log time, 5 channels)."""
    pose, rc = [], []
    with flight.open("rb") as fh:
        for _, channel, message, msg in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            if channel.topic == "/cub1/pose":
                p, q = msg.pose.position, msg.pose.orientation
                stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                pose.append((stamp, [p.x, p.y, p.z, q.x, q.y, q.z, q.w]))
            elif channel.topic == "/cub1/joy_serial_status":
                rc.append((message.log_time, list(msg.data)))
    pose.sort(key=lambda r: r[0])
    rc.sort(key=lambda r: r[0])
    return pose, rc


def test_flight_ingests_and_matches_the_decoded_messages(flight, decoded, tmp_path):
    out = tmp_path / "cub1"
    result = run_iail("ingest", "mcap", CONTRACT, flight, "--out", out)
    assert result.exit_code == 0, result.stderr

    contract = yaml.safe_load(CONTRACT.read_text())
    fps = contract["fps"]
    tol = {t: int(round(v["tolerance_s"] * 1e9)) for t, v in contract["topics"].items()}
    max_gap = int(round(contract["alignment"]["max_gap_s"] * 1e9))
    pose, rc = decoded
    assert len(pose) == 19703 and len(rc) == 1555
    pose_t, rc_t = [t for t, _ in pose], [t for t, _ in rc]
    assert max(b - a for a, b in zip(pose_t, pose_t[1:], strict=False)) < max_gap  # no gap long enough to split

    # The grid: from the first sample of either stream to the last, at the contract's fps; a tick is a frame when
    # both streams have a sample at or before it that is no older than the topic's tolerance.
    start, end = min(pose_t[0], rc_t[0]), max(pose_t[-1], rc_t[-1])
    frames = []
    k = 0
    while (tick := start + k * 10**9 // fps) <= end:
        k += 1
        i = bisect.bisect_right(pose_t, tick) - 1
        j = bisect.bisect_right(rc_t, tick) - 1
        fresh_pose = i >= 0 and tick - pose_t[i] <= tol["/cub1/pose"]
        if fresh_pose and j >= 0 and tick - rc_t[j] <= tol["/cub1/joy_serial_status"]:
            frames.append((tick, i, j, k - 1))
    assert frames[0][0] >= max(pose_t[0], rc_t[0])  # warm-up ticks were dropped, not filled
    assert all(b[3] - a[3] == 1 for a, b in zip(frames, frames[1:], strict=False))  # one unbroken run: one episode

    report = validate_dataset(out)
    assert report.ok, report.problems
    ds = LeRobotDataset("local/cub1", root=out)
    assert ds.meta.robot_type == "cub1" and ds.fps == fps
    assert ds.num_episodes == 1
    assert ds.num_frames == len(frames) == 1980
    data = ds.hf_dataset.with_format("numpy")
    state = np.stack(data["observation.state"])
    action = np.stack(data["action"])
    want_state = np.array([pose[i][1] for _, i, _, _ in frames], dtype=np.float32)
    want_action = np.array([[(v - 1500) / 500 for v in rc[j][1]] for _, _, j, _ in frames], dtype=np.float32)
    np.testing.assert_array_equal(state, want_state)
    np.testing.assert_allclose(action, want_action, atol=1e-6)
    item = ds[100]
    np.testing.assert_array_equal(item["observation.state"].numpy(), want_state[100])

    meta = read_episode_metadata(out)[0]
    assert meta["start_time_ns"] == frames[0][0] and meta["end_time_ns"] == frames[-1][0]
    assert meta["topics"]["/cub1/joy_serial_status"]["time_base"] == "log"
    assert meta["dropped_ticks"]["warm_up"] == sum(1 for n in range(k) if start + n * 10**9 // fps < rc_t[0])


def test_shared_dir_can_be_pointed_elsewhere(monkeypatch, tmp_path):
    monkeypatch.setenv("IAIL_SHARED_DIR", str(tmp_path))
    assert shared_mcap_dir() == tmp_path / "data" / "mcap"
    monkeypatch.delenv("IAIL_SHARED_DIR")
    assert shared_mcap_dir() == Path(__file__).resolve().parents[2] / "shared" / "data" / "mcap"
