"""`iail push model` / `iail pull model` against the Hub stand-in: the pulled version samples exactly like the original.

The public hub is out of reach from this machine, so these tests run against `tests/hub_standin.py` on 127.0.0.1.
"""

from __future__ import annotations

import json

import huggingface_hub
import numpy as np
import pytest

from iail_models.loading import GeneratorSampler
from iail_models.registry.lineage import dataset_content_hash
from iail_models.registry.models import ModelRegistry
from tests.cli_runner import run_iail
from tests.goal_datasets import write_goal_dataset
from tests.hub_standin import HubStandIn

TOKEN = "hf_standin_model_token_5678"
REPO = "lab/cuboat-generator"


@pytest.fixture
def hub(tmp_path, monkeypatch):
    server = HubStandIn(tmp_path / "hub-storage", tokens={TOKEN}).start()
    monkeypatch.setenv("HF_TOKEN", TOKEN)
    monkeypatch.setattr(huggingface_hub.constants, "HF_TOKEN_PATH", str(tmp_path / "no-stored-token"))
    yield server
    server.stop()


@pytest.fixture
def trained(tmp_path):
    data = write_goal_dataset(tmp_path / "cuboat-goals", "cuboat", 4, seed=3)
    out = run_iail("train", "generator", "--robot", "cuboat", "--data", data, "--steps", "10", "--batch-size", "16",
                   "--json")  # fmt: skip
    assert out.exit_code == 0, out.stderr
    return data, json.loads(out.stdout)["model"]


def test_push_then_pull_registers_a_version_that_samples_identically(hub, trained, isolated_home):
    data, ref = trained
    pushed = run_iail("push", "model", ref, "--repo-id", REPO, "--endpoint", hub.endpoint, "--json")
    assert pushed.exit_code == 0, pushed.stderr
    result = json.loads(pushed.stdout)
    assert result["repo_type"] == "model" and result["files_sent"] == 4
    files = hub.files(REPO, repo_type="model")
    assert sorted(files) == [".gitattributes", "README.md", "config.json", "lineage.json", "model.safetensors"]
    card = files["README.md"].decode()
    assert card.startswith("---\nlibrary_name: iail") and dataset_content_hash(data)[:16] in card

    pulled = run_iail("pull", "model", REPO, "--endpoint", hub.endpoint, "--alias", "from-hub", "--json")
    assert pulled.exit_code == 0, pulled.stderr
    info = json.loads(pulled.stdout)
    assert info["commit"] == result["commit"] and info["version"] == 2 and info["aliases"] == ["from-hub"]
    cached = isolated_home / "hub" / "models" / "lab" / "cuboat-generator" / result["commit"]
    assert (cached / "model.safetensors").read_bytes() == files["model.safetensors"]

    states = np.random.default_rng(0).normal(size=(3, 3)).astype(np.float32)
    original = GeneratorSampler.from_ref(ref).sample(states, 6, seed=11)
    again = GeneratorSampler.from_ref(f"{info['name']}@from-hub").sample(states, 6, seed=11)
    assert original.shape == (3, 6, 20, 2) and np.array_equal(original, again)
    tags = ModelRegistry().version_info(info["model"]).tags
    assert tags["iail.datasets"].endswith(dataset_content_hash(data)[:12])

    # Pushing the same version again changes nothing on the hub: one new commit at most, same files.
    assert run_iail("push", "model", ref, "--repo-id", REPO, "--endpoint", hub.endpoint).exit_code == 0
    assert hub.files(REPO, repo_type="model")["model.safetensors"] == files["model.safetensors"]
    for out in (pushed, pulled):
        assert TOKEN not in out.stdout + out.stderr


def test_model_errors_are_one_line(hub, isolated_home):
    bad_ref = run_iail("push", "model", "models:/nope@production", "--repo-id", REPO, "--endpoint", hub.endpoint)
    assert bad_ref.exit_code == 2 and bad_ref.stderr.count("\n") == 1
    missing = run_iail("pull", "model", "lab/nothing", "--endpoint", hub.endpoint)
    assert missing.exit_code == 2 and "lab/nothing" in missing.stderr
    assert missing.stderr.count("\n") == 1 and missing.stderr.startswith("error: ")
    hub.put_files("lab/not-a-model", {"config.json": b'{"kind": "something-else"}'}, repo_type="model")
    foreign = run_iail("pull", "model", "lab/not-a-model", "--endpoint", hub.endpoint)
    assert foreign.exit_code == 2 and "something-else" in foreign.stderr and foreign.stderr.count("\n") == 1
    assert not (isolated_home / "hub" / "models" / "lab" / "not-a-model").exists() or not any(
        (isolated_home / "hub" / "models" / "lab" / "not-a-model").iterdir()
    )
    endpoint = hub.endpoint
    hub.stop()
    down = run_iail("pull", "model", REPO, "--endpoint", endpoint)
    assert down.exit_code == 2 and "unreachable" in down.stderr and down.stderr.count("\n") == 1
