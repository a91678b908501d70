"""`iail push dataset` / `iail pull dataset` against a Hub stand-in: round trip, revisions, card, clear errors.

The public hub is out of reach from this machine, so these tests run against `tests/hub_standin.py`, a server on
127.0.0.1 that speaks the HTTP huggingface_hub 1.x uses for create-repo, preupload, commit, refs/tags, tree and
file download.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import huggingface_hub
import numpy as np
import pytest

from iail_data.annotation.store import Label, annotation_set_version, read_episode_labels, write_annotation_set
from iail_data.dataset_writer import Episode, write_episodes
from iail_data.episode_metadata import read_episode_metadata
from iail_data.hub import pull_record
from iail_data.lerobot_io import LeRobotDataset
from iail_data.robot_spec import get_robot_spec
from tests.cli_runner import run_iail
from tests.hub_standin import HubStandIn

TOKEN = "hf_standin_secret_token_1234"
REPO = "lab/diablo-demos"


@pytest.fixture
def hub(tmp_path, monkeypatch):
    server = HubStandIn(tmp_path / "hub-storage", tokens={TOKEN}).start()
    monkeypatch.setenv("HF_TOKEN", TOKEN)
    # No token `hf auth login` may have stored on this machine can stand in for a missing one.
    monkeypatch.setattr(huggingface_hub.constants, "HF_TOKEN_PATH", str(tmp_path / "no-stored-token"))
    monkeypatch.delenv("HF_ENDPOINT", raising=False)
    yield server
    server.stop()


def _episodes(n: int, seed: int) -> list[Episode]:
    spec = get_robot_spec("diablo")
    rng = np.random.default_rng(seed)
    return [
        Episode(
            state=rng.normal(size=(8 + i, spec.state_dim)),
            action=rng.normal(size=(8 + i, spec.action_dim)),
            context=rng.normal(size=(8 + i, spec.context_dim)) if spec.context_dim else None,
            task=f"monitor point M{i + 1} from the pool edge",
            metadata={"intent": {"phase": "monitoring", "place": f"M{i + 1}"}},
        )
        for i in range(n)
    ]


@pytest.fixture(scope="module")
def annotated_source(tmp_path_factory):
    root = tmp_path_factory.mktemp("source") / "diablo"
    write_episodes(get_robot_spec("diablo"), _episodes(3, seed=0), root)
    labels = {
        i: [
            Label(f"monitor point M{i + 1} from the pool edge", level=0, source="sim", annotator="world"),
            Label(f"monitor M{i + 1}", level=1, source="rule", annotator="rules-v1"),
            Label("monitor", level=2, source="rule", annotator="rules-v1"),
        ]
        for i in range(3)
    }
    write_annotation_set(root, labels, note="sim intents", created_at="2026-12-13T19:00:00Z")
    return root


@pytest.fixture(scope="module")
def plain_source(tmp_path_factory):
    """Without an annotation set: the dataset writer cannot yet append to an annotated dataset."""
    root = tmp_path_factory.mktemp("source") / "plain"
    write_episodes(get_robot_spec("diablo"), _episodes(3, seed=0), root)
    return root


@pytest.fixture
def dataset(annotated_source, tmp_path):
    return Path(shutil.copytree(annotated_source, tmp_path / "diablo"))


@pytest.fixture
def plain(plain_source, tmp_path):
    return Path(shutil.copytree(plain_source, tmp_path / "plain"))


def _push(path, hub, *extra):
    return run_iail("push", "dataset", path, "--repo-id", REPO, "--endpoint", hub.endpoint, *extra)


def _frames(root):
    ds = LeRobotDataset(REPO, root=root)
    table = ds.hf_dataset.with_format("numpy")
    return ds, {k: np.asarray(table[k]) for k in ("observation.state", "action", "episode_index", "timestamp")}


def test_push_then_pull_gives_back_the_same_frames_labels_and_metadata(hub, dataset, isolated_home):
    pushed = _push(dataset, hub, "--json")
    assert pushed.exit_code == 0, pushed.stderr
    result = json.loads(pushed.stdout)
    assert result["episodes"] == 3 and result["tag"] == "v3.0"
    repo = hub.repo(REPO)
    assert repo.branches["main"] == result["commit"] and repo.tags["v3.0"] == result["commit"]
    assert [c.title for c in repo.commits.values()] == ["initial commit", "iail push: 3 episodes of diablo"]

    card = hub.files(REPO)["README.md"].decode()
    spec = get_robot_spec("diablo")
    assert f"robot **diablo**, a {spec.embodiment.replace('_', ' ')}" in card and spec.description.strip() in card
    assert ", ".join(f"`{n}`" for n in spec.state.names) in card
    assert "**Annotation set:** v0001" in card and "| v0001 (current) |" in card
    assert "level 0: 3, level 1: 3, level 2: 3" in card
    assert "rule: 6, sim: 3" in card and "rules-v1, world" in card
    assert "- level 1 (rule): monitor M1" in card
    assert card.startswith("---\n") and "- LeRobot" in card and "license: apache-2.0" in card

    pulled = run_iail("pull", "dataset", REPO, "--endpoint", hub.endpoint, "--json")
    assert pulled.exit_code == 0, pulled.stderr
    info = json.loads(pulled.stdout)
    root = isolated_home / "datasets" / "lab" / "diablo-demos"
    assert info["root"] == str(root) and info["commit"] == result["commit"] and info["episodes"] == 3
    assert not (root / ".cache").exists() and not (root / ".gitattributes").exists()
    assert pull_record(root) == {
        "repo_id": REPO,
        "endpoint": hub.endpoint,
        "revision": "main",
        "commit": result["commit"],
    }

    original_ds, original = _frames(dataset)
    pulled_ds, copy = _frames(root)
    assert pulled_ds.meta.robot_type == "diablo" and pulled_ds.num_frames == original_ds.num_frames == 27
    for key in original:
        np.testing.assert_array_equal(copy[key], original[key])
    assert read_episode_labels(root) == read_episode_labels(dataset)
    assert annotation_set_version(root) == "v0001"
    assert read_episode_metadata(root) == read_episode_metadata(dataset)
    for out in (pushed, pulled):
        assert TOKEN not in out.stdout + out.stderr


def test_pull_a_revision_and_a_repush_replaces_stale_files(hub, plain, tmp_path):
    first = json.loads(_push(plain, hub, "--json").stdout)
    write_episodes(get_robot_spec("diablo"), _episodes(2, seed=1), plain, append=True)
    (plain / "meta" / "iail" / "episodes.jsonl").rename(plain / "meta" / "iail" / "renamed.jsonl")
    second = json.loads(_push(plain, hub, "--json").stdout)
    assert second["episodes"] == 5 and second["files_deleted"] == 1 and second["commit"] != first["commit"]
    assert "meta/iail/episodes.jsonl" not in hub.files(REPO)
    assert hub.repo(REPO).tags["v3.0"] == second["commit"]

    old = run_iail(
        "pull", "dataset", REPO, "--revision", first["commit"], "-o", tmp_path / "old", "--endpoint", hub.endpoint
    )
    assert old.exit_code == 0, old.stderr
    assert "3 episodes" in old.stdout
    assert LeRobotDataset(REPO, root=tmp_path / "old").num_episodes == 3
    tagged = run_iail(
        "pull", "dataset", REPO, "--revision", "v3.0", "-o", tmp_path / "old", "--endpoint", hub.endpoint, "--json"
    )
    assert json.loads(tagged.stdout)["episodes"] == 5
    assert LeRobotDataset(REPO, root=tmp_path / "old").num_episodes == 5
    assert not any(p.name.endswith(".pull") for p in tmp_path.iterdir())
    # A directory that is not an earlier pull of this repo is never replaced.
    before = sorted(p.relative_to(plain) for p in plain.rglob("*"))
    refused = run_iail("pull", "dataset", REPO, "-o", plain, "--endpoint", hub.endpoint)
    assert refused.exit_code == 2 and "is not an earlier pull of lab/diablo-demos" in refused.stderr
    assert sorted(p.relative_to(plain) for p in plain.rglob("*")) == before
    # Re-pushing a pulled dataset does not upload the pull record.
    assert _push(tmp_path / "old", hub).exit_code == 0 and ".iail_hub.json" not in hub.files(REPO)


def test_hf_endpoint_environment_variable_picks_the_hub(hub, dataset, monkeypatch):
    monkeypatch.setenv("HF_ENDPOINT", hub.endpoint)
    out = run_iail("push", "dataset", dataset, "--repo-id", REPO)
    assert out.exit_code == 0, out.stderr
    assert f"{hub.endpoint}/datasets/{REPO}" in out.stdout


def _one_error_line(out, *needles):
    assert out.exit_code == 2, (out.stdout, out.stderr)
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), out.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    assert TOKEN not in out.stdout + out.stderr
    return lines[0]


def test_missing_token_is_one_line_and_sends_nothing(hub, dataset, monkeypatch):
    monkeypatch.delenv("HF_TOKEN")
    _one_error_line(_push(dataset, hub), "no Hugging Face token", "HF_TOKEN")
    assert hub.state.requests == []


def test_wrong_token_is_refused_without_echoing_it(hub, dataset, monkeypatch):
    monkeypatch.setenv("HF_TOKEN", "hf_wrong_token_999")
    line = _one_error_line(_push(dataset, hub), "refused the token", "401")
    assert "hf_wrong_token_999" not in line


@pytest.mark.parametrize("bad", ["diablo", "lab/x/y", "lab/-x", "lab/x..y", "/x"])
def test_repo_id_that_is_not_org_name(hub, tmp_path, bad):
    out = run_iail("push", "dataset", tmp_path, "--repo-id", bad, "--endpoint", hub.endpoint)
    _one_error_line(out, repr(bad))
    _one_error_line(run_iail("pull", "dataset", bad, "--endpoint", hub.endpoint), repr(bad))
    assert hub.state.requests == []


def test_stopped_hub_is_a_network_failure_not_a_traceback(hub, dataset, isolated_home):
    endpoint = hub.endpoint
    hub.stop()
    _one_error_line(_push(dataset, hub), "unreachable", endpoint)
    _one_error_line(run_iail("pull", "dataset", REPO, "--endpoint", endpoint), "unreachable", endpoint)
    assert not (isolated_home / "datasets" / "lab" / "diablo-demos").exists()


def test_a_failed_tag_is_reported_as_a_failed_push(hub, dataset):
    hub.fail_next("create_tag")
    line = _one_error_line(_push(dataset, hub), "(files pushed, tag not)", "500")
    assert "v3.0" in line and "v3.0" not in hub.repo(REPO).tags
    assert _push(dataset, hub).exit_code == 0  # pushing again completes it
    assert hub.repo(REPO).tags["v3.0"] == hub.repo(REPO).branches["main"]


def test_a_failed_commit_leaves_the_hub_as_it_was(hub, plain):
    assert _push(plain, hub).exit_code == 0
    before = dict(hub.repo(REPO).branches)
    write_episodes(get_robot_spec("diablo"), _episodes(1, seed=2), plain, append=True)
    hub.fail_next("commit")
    _one_error_line(_push(plain, hub), "answered 500")
    assert hub.repo(REPO).branches == before


def test_pull_refuses_a_dataset_that_is_not_lerobot_v3(hub, tmp_path, isolated_home):
    info = {"codebase_version": "v2.1", "fps": 10, "features": {}, "robot_type": "koch"}
    hub.put_files("someone/old-format", {"meta/info.json": json.dumps(info).encode(), "data/x.parquet": b"PAR1"})
    out = run_iail("pull", "dataset", "someone/old-format", "--endpoint", hub.endpoint)
    _one_error_line(out, "'v2.1'", "only LeRobot v3.0", "someone/old-format")
    hub.put_files("someone/not-lerobot", {"weights.bin": b"\0" * 10})
    _one_error_line(run_iail("pull", "dataset", "someone/not-lerobot", "--endpoint", hub.endpoint), "no meta/info.json")
    assert not (isolated_home / "datasets" / "someone").exists() or not any(
        (isolated_home / "datasets" / "someone").iterdir()
    )


def test_pull_of_a_missing_repo_or_revision(hub, dataset):
    _one_error_line(run_iail("pull", "dataset", "lab/nothing", "--endpoint", hub.endpoint), "no such repo")
    assert _push(dataset, hub).exit_code == 0
    out = run_iail("pull", "dataset", REPO, "--revision", "v9.9", "--endpoint", hub.endpoint)
    _one_error_line(out, "no such revision")


def test_push_refuses_a_directory_that_is_not_a_dataset(hub, tmp_path):
    (tmp_path / "empty").mkdir()
    _one_error_line(_push(tmp_path / "empty", hub), "not a LeRobot dataset")
    assert hub.state.requests == []
