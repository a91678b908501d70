"""`iail viz embeddings`: a trained bundle's intention space as an .rrd, read back with RrdReader."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rerun.experimental import RrdReader

from iail_data.dataset_writer import Episode, write_episodes
from iail_data.robot_spec import get_robot_spec
from iail_models.viz.embeddings import project
from tests.cli_runner import run_iail
from tests.goal_datasets import GOALS, goal_task, write_goal_dataset

RERUN = Path(sys.executable).with_name("rerun")


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    """A two-robot bundle trained for a few steps (what it has learned does not matter to the view)."""
    tmp = tmp_path_factory.mktemp("emb")
    home = tmp / "home"
    mp = pytest.MonkeyPatch()
    mp.setenv("IAIL_HOME", str(home))
    a = write_goal_dataset(tmp / "cuboat", "cuboat", 3, seed=1)
    b = write_goal_dataset(tmp / "spark", "spark", 3, seed=2)
    out = run_iail("train", "intention", "--data", a, "--data", b, "--steps", "5", "--batch-size", "8", "--json")
    assert out.exit_code == 0, out.stderr
    spec = get_robot_spec("cuboat")
    rng = np.random.default_rng(5)
    unknown = tmp / "cuboat-unknown"
    write_episodes(
        spec,
        [
            Episode(
                rng.normal(size=(spec.horizon, spec.state_dim)),
                rng.normal(size=(spec.horizon, spec.action_dim)),
                "unknown",
            )
            for _ in range(5)
        ],
        unknown,
    )
    yield home, a, b, unknown
    mp.undo()


def _by_entity(path: Path) -> dict[str, dict[str, list]]:
    out: dict[str, dict[str, list]] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        batch = chunk.to_record_batch()
        cols = out.setdefault(chunk.entity_path, {})
        for name in batch.schema.names:
            cols.setdefault(name, []).extend(batch.column(name).to_pylist())
    return out


def test_embedding_recording(bundle, tmp_path, monkeypatch):
    home, cuboat, spark, unknown = bundle
    monkeypatch.setenv("IAIL_HOME", str(home))
    out_file = tmp_path / "space.rrd"
    out = run_iail("viz", "embeddings", "--model", "iail-intention", "--data", cuboat, "--data", spark,
                   "--data", unknown, "--save", out_file, "--json")  # fmt: skip
    assert out.exit_code == 0, out.stderr
    summary = json.loads(out.stdout)
    assert summary["trajectories"] == 29 and summary["unknown_samples"] == 5 and summary["anchors"] == 4
    done = subprocess.run([str(RERUN), "rrd", "verify", str(out_file)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr

    ent = _by_entity(out_file)
    (context,) = ent["/embeddings"]["AnnotationContext:context"][0]
    classes = {c["class_id"]: c["class_description"]["info"]["label"] for c in context}
    assert classes == {1: "cuboat", 2: "spark", 100: "label text", 101: "unknown"}
    cub = ent["/embeddings/trajectories/cuboat"]
    assert len(cub["Points3D:positions"][0]) == 12 and set(cub["Points3D:class_ids"][0]) == {1}
    assert set(cub["Points3D:labels"][0]) == {goal_task(g) for g in GOALS}
    assert set(ent["/embeddings/trajectories/spark"]["Points3D:class_ids"][0]) == {2}
    apart = ent["/embeddings/unknown_samples/cuboat"]
    assert len(apart["Points3D:positions"][0]) == 5 and "Points3D:labels" not in apart
    assert sorted(ent["/embeddings/anchors/labels"]["Points3D:labels"][0]) == sorted(goal_task(g) for g in GOALS)
    assert ent["/embeddings/anchors/unknown"]["Points3D:labels"][0] == ["unknown"]
    doc = ent["/metrics"]["TextDocument:text"][0][0]
    assert "| cuboat |" in doc and "top-1 label" in doc and "29 trajectories" in doc
    assert 0.0 <= summary["metrics"]["spark"]["top-1 label"] <= 1.0

    views = set()
    reader = RrdReader(out_file)
    for chunk in reader.stream(store=reader.blueprints()[0]).to_chunks():
        batch = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in batch.schema.names:
            views |= {v for row in batch.column("ViewBlueprint:class_identifier").to_pylist() for v in row}
    assert views == {"3D", "TextDocument"}


def test_embedding_errors(bundle, tmp_path, monkeypatch):
    home, cuboat, _, _ = bundle
    monkeypatch.setenv("IAIL_HOME", str(home))
    bad = run_iail("viz", "embeddings", "--model", "iail-intention", "--data", cuboat, "--method", "umap")
    assert bad.exit_code == 2 and "'umap' is not one of pca, tsne" in bad.stderr
    other = write_goal_dataset(tmp_path / "diablo", "diablo", 1, seed=0)
    wrong = run_iail("viz", "embeddings", "--model", "iail-intention", "--data", other)
    assert wrong.exit_code == 2 and "not in the bundle" in wrong.stderr and wrong.stderr.count("\n") == 1


def test_pca_projection_is_the_top_principal_subspace():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(500, 8)) * np.array([5.0, 3.0, 2.0, 0.1, 0.1, 0.1, 0.1, 0.1])
    coords = project(x.astype(np.float32))
    centred = x - x.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    reference = centred @ vt[:3].T
    np.testing.assert_allclose(np.abs(coords), np.abs(reference), rtol=1e-3, atol=1e-3)
    np.testing.assert_array_equal(project(x.astype(np.float32)), coords)  # deterministic, signs included
