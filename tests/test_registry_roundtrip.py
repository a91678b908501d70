"""Registry round trip: train through the CLI, alias, load by alias, lineage back to the dataset hash, other process."""

from __future__ import annotations

import json
import multiprocessing
import os
import subprocess
import sys

import numpy as np
import pytest

from iail_data.paths import PROJECT_ROOT
from iail_models.generator import Generator
from iail_models.loading import GeneratorSampler, load_generator
from iail_models.registry.lineage import dataset_content_hash
from iail_models.registry.models import ModelRegistry
from tests.cli_runner import run_iail
from tests.goal_datasets import write_goal_dataset


@pytest.fixture(scope="module")
def registry_uri(tmp_path_factory):
    """One registry for the module: creating MLflow's SQLite schema is the slowest step, so do it once."""
    return f"sqlite:///{tmp_path_factory.mktemp('registry') / 'mlflow.db'}"


@pytest.fixture(autouse=True)
def use_registry(registry_uri, monkeypatch):
    monkeypatch.setenv("IAIL_REGISTRY_URI", registry_uri)


@pytest.fixture(scope="module")
def trained(tmp_path_factory, registry_uri):
    """Two versions of the cuboat generator (seeds 0 and 1), trained through the CLI; version 1 is `candidate`."""
    tmp_path = tmp_path_factory.mktemp("data")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("IAIL_HOME", str(tmp_path / "home"))
        mp.setenv("IAIL_REGISTRY_URI", registry_uri)
        return _train_two(tmp_path)


def _train_two(tmp_path):
    data = write_goal_dataset(tmp_path / "cuboat-goals", "cuboat", 6, seed=3)
    first = run_iail("train", "generator", "--robot", "cuboat", "--data", data, "--steps", "30", "--batch-size", "16",
                     "--alias", "candidate", "--json")  # fmt: skip
    assert first.exit_code == 0, first.stderr
    second = run_iail("train", "generator", "--robot", "cuboat", "--data", data, "--steps", "40", "--batch-size", "16",
                      "--seed", "1", "--json")  # fmt: skip
    assert second.exit_code == 0, second.stderr
    return data, json.loads(first.stdout), json.loads(second.stdout)


def test_register_alias_load_lineage(trained, tmp_path):
    data, first, second = trained
    assert first["model"] == "models:/iail-generator-cuboat/1"
    assert second["model"] == "models:/iail-generator-cuboat/2"
    # MLflow's own chatter stays out of the output: stdout is exactly the JSON document.
    assert first["metrics"]["final.recon"] > 0

    result = run_iail("registry", "alias", "set", "iail-generator-cuboat/2", "production")
    assert result.exit_code == 0 and "version 2" in result.stdout
    gen = load_generator("models:/iail-generator-cuboat@production")
    assert isinstance(gen, Generator) and gen.config.robot == "cuboat"
    reg = ModelRegistry()
    assert reg.version_info("models:/iail-generator-cuboat@candidate").version == 1
    assert reg.version_info("iail-generator-cuboat").version == 2  # no alias or version: the latest

    lineage = reg.lineage("models:/iail-generator-cuboat@production")
    (ds,) = lineage["datasets"]
    assert ds["content_sha256"] == dataset_content_hash(data)
    assert ds["path"] == str(data.resolve()) and ds["robot"] == "cuboat" and ds["episodes"] == 24
    assert lineage["seed"] == 1 and lineage["config"]["steps"] == 40
    assert lineage["code"]["iail_version"]
    info = reg.version_info("models:/iail-generator-cuboat/2")
    assert info.tags["iail.datasets"].endswith(ds["content_sha256"][:12])
    assert len(info.params) > 5 and "loss" in info.metrics

    cmp = run_iail("registry", "compare", "iail-generator-cuboat/1", "iail-generator-cuboat/2", "--json")
    diff = json.loads(cmp.stdout)
    assert diff["params_that_differ"]["train.seed"] == {"a": "0", "b": "1"}

    removed = run_iail("registry", "alias", "remove", "iail-generator-cuboat", "candidate")
    assert removed.exit_code == 0
    missing = run_iail("registry", "show", "models:/iail-generator-cuboat@candidate")
    assert missing.exit_code == 2
    assert missing.stderr.count("\n") == 1 and missing.stderr.startswith("error: ")


def test_an_alias_mlflow_refuses_is_refused_before_anything_is_trained(trained, tmp_path):
    data, *_ = trained
    versions = ModelRegistry().version_info("iail-generator-cuboat").version
    # `v3` and `latest` name versions in MLflow; `a b` has a character it does not allow.
    for alias in ("v3", "latest", "a b"):
        result = run_iail("train", "generator", "--robot", "cuboat", "--data", data, "--steps", "5", "--alias", alias,
                          "--run-dir", tmp_path / "run")  # fmt: skip
        assert result.exit_code == 2 and f"alias {alias!r}" in result.stderr, result.stderr
    assert not (tmp_path / "run").exists()  # refused before training: no run folder, no version
    set_reserved = run_iail("registry", "alias", "set", "iail-generator-cuboat/1", "v2")
    assert set_reserved.exit_code != 0 and set_reserved.stderr.count("\n") == 1, set_reserved.stderr
    assert "alias 'v2'" in set_reserved.stderr
    assert ModelRegistry().version_info("iail-generator-cuboat").version == versions


def test_another_process_reads_the_registry(trained, isolated_home, registry_uri):
    env = {**os.environ, "IAIL_HOME": str(isolated_home), "IAIL_REGISTRY_URI": registry_uri, "HF_HUB_OFFLINE": "1"}
    # A fresh interpreter that imports only the registry layer (the full CLI's imports take long on a busy CPU).
    script = (
        "import json; from iail_models.registry.models import ModelRegistry; "
        "print(json.dumps(ModelRegistry().list_models()))"
    )
    out = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True, text=True, cwd=PROJECT_ROOT, env=env, timeout=120,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    models = {m["name"]: m for m in json.loads(out.stdout)}
    assert models["iail-generator-cuboat"]["versions"] >= 2
    assert "INFO" not in out.stderr


def test_export_import_and_sampler(trained, tmp_path):
    export_dir = tmp_path / "export" / "gen"
    result = run_iail("registry", "export", "iail-generator-cuboat/1", export_dir, "--json")
    assert result.exit_code == 0, result.stderr
    files = json.loads(result.stdout)["files"]
    assert files == ["README.md", "config.json", "lineage.json", "model.safetensors"]
    card = (export_dir / "README.md").read_text()
    assert card.startswith("---\nlibrary_name: iail") and "robot:cuboat" in card
    again = run_iail("registry", "export", "iail-generator-cuboat/1", export_dir)
    assert again.exit_code == 2 and "already exists" in again.stderr

    imported = run_iail("registry", "import", export_dir, "--name", "iail-generator-cuboat", "--alias", "imported",
                        "--json")  # fmt: skip
    assert imported.exit_code == 0, imported.stderr
    version = json.loads(imported.stdout)["version"]
    assert version >= 3
    states = np.zeros((2, 3), np.float32)
    a = GeneratorSampler.from_ref("models:/iail-generator-cuboat@imported").sample(states, 5, seed=4)
    assert GeneratorSampler.from_ref("models:/iail-generator-cuboat@imported").provenance()["version"] == version
    b = GeneratorSampler.from_ref(export_dir).sample(states, 5, seed=4)
    c = GeneratorSampler.from_ref("models:/iail-generator-cuboat/1")
    assert a.shape == (2, 5, 20, 2) and np.array_equal(a, b) and np.array_equal(c.sample(states, 5, seed=4), a)
    assert c.provenance() == {
        "robot": "cuboat", "source": "registry", "name": "iail-generator-cuboat", "version": 1,
        "registry": ModelRegistry().registry.uri, "seed": 4,
    }  # fmt: skip


def test_bad_references_are_one_line(tmp_path):
    for ref in ("models:/nope@production", "not a ref!", str(tmp_path / "missing" / "dir")):
        result = run_iail("registry", "show", ref)
        assert result.exit_code == 2, ref
        assert result.stderr.startswith("error: ") and result.stderr.count("\n") == 1


def _open_new_registry(uri: str, barrier, results) -> None:
    from iail_models.registry.store import Registry

    barrier.wait()
    try:
        Registry(uri).experiment_id("iail-train")
        results.put("ok")
    except Exception as exc:  # what a second `iail train` on a new home met before the lock
        results.put(f"{type(exc).__name__}: {str(exc).splitlines()[0]}")


def test_commands_opening_a_new_registry_at_once_all_succeed(tmp_path):
    # Two processes open one new SQLite registry at the same moment, as two trainings started side by side on a fresh
    # home do. Without the lock around MLflow's table creation one of them failed every time (3 of 3 tries, each
    # with another alembic or sqlite error).
    ctx = multiprocessing.get_context("fork")
    uri = f"sqlite:///{tmp_path / 'home' / 'mlflow.db'}"
    barrier, results = ctx.Barrier(2), ctx.Queue()
    workers = [ctx.Process(target=_open_new_registry, args=(uri, barrier, results)) for _ in range(2)]
    for w in workers:
        w.start()
    outcomes = [results.get(timeout=120) for _ in workers]
    for w in workers:
        w.join(timeout=60)
    assert outcomes == ["ok", "ok"], outcomes
