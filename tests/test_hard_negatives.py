"""Hard negatives: a trained intention space ranks a generator's candidates at each start against the episode's own
motion, and the best one is executed and labelled (`iail_models.hard_negatives`, `iail annotate unknown
--rank-with`). Real models: the large preset's seed-0 bundle and Pepper's generator shipped in `tests/trained_models/`,
on a Pepper dataset of the team world generated here with another seed than theirs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from iail_data.annotation.sim_executor import WorldExecutor
from iail_data.annotation.store import AnnotationError
from iail_data.annotation.unknown import UNKNOWN_METADATA_KEY, draw_unknown_samples
from iail_data.intent import Intent
from iail_data.sim.generate import generate_datasets
from iail_data.trajectory import load_trajectories
from iail_models.bundle import IntentionBundle
from iail_models.generator import Generator
from iail_models.hard_negatives import RankedSampler
from iail_models.loading import GeneratorSampler
from tests.cli_runner import run_iail

MODELS = Path(__file__).parent / "trained_models" / "team-large-seed0"
STARTS = 16


@pytest.fixture(scope="module")
def pepper(tmp_path_factory):
    out = tmp_path_factory.mktemp("team")
    generate_datasets("team", 16, 11, out, robots=["pepper"])
    return out / "pepper"


@pytest.fixture(scope="module")
def models():
    return Generator.load(MODELS / "generator-pepper"), IntentionBundle.load(MODELS / "intention")


def _exact(companion: Path, source: Path) -> list[bool]:
    """For each stored sample: did it achieve its source episode's own intent?"""
    src = load_trajectories(source)
    out = []
    for record in load_trajectories(companion).metadata:
        own = Intent.from_dict(src.metadata[record[UNKNOWN_METADATA_KEY]["source_episode"]]["intent"])
        out.append(record.get("intent") is not None and Intent.from_dict(record["intent"]).key() == own.key())
    return out


def test_ranked_candidates_imitate_their_episode_far_more_often_than_prior_samples(pepper, models, tmp_path):
    """At the same 16 picking starts, one prior sample each achieves its episode's pick 2 times; the best of 256 by
    the trained space 8 times (this machine's seeded runs, the models shipped at stop 47; those of before, trained
    without the exemplar kernel over the body and the reach features, 14 times: docs/lab-notebook.md, "Stop 47")."""
    generator, bundle = models
    executor = WorldExecutor("team", "pepper")
    kwargs = dict(seed=3, executor=executor, replace=True, phases=("picking",))
    draw_unknown_samples(pepper, GeneratorSampler(generator), STARTS, out=tmp_path / "prior", **kwargs)
    ranked = draw_unknown_samples(
        pepper, RankedSampler(generator, bundle, 256), STARTS, out=tmp_path / "ranked", **kwargs
    )
    prior, best = _exact(tmp_path / "prior", pepper), _exact(tmp_path / "ranked", pepper)
    assert sum(best) >= 7 and sum(best) >= sum(prior) + 5, (sum(prior), sum(best))
    source = load_trajectories(pepper)
    companion = load_trajectories(tmp_path / "ranked")
    for record in companion.metadata:  # drawn at picking episodes only, and the ranking is on record
        info = record[UNKNOWN_METADATA_KEY]
        assert source.metadata[info["source_episode"]]["intent"]["phase"] == "picking"
        assert info["generator"]["ranked_by"]["candidates"] == 256
    assert ranked.stored == STARTS and ranked.missed is None


def test_misses_only_keeps_the_ranked_candidates_that_miss_their_episode(pepper, models, tmp_path):
    generator, bundle = models
    executor = WorldExecutor("team", "pepper")
    result = draw_unknown_samples(
        pepper, RankedSampler(generator, bundle, 256), STARTS, seed=3, executor=executor, out=tmp_path / "miss",
        phases=("picking",), misses_only=True,
    )  # fmt: skip
    exact = _exact(tmp_path / "miss", pepper)
    assert result.missed == result.stored == len(exact) >= 1 and not any(exact)
    assert result.stored < STARTS  # the others achieved their pick and were left out


def test_iail_annotate_unknown_ranks_with_a_bundle_and_keeps_the_misses(pepper, tmp_path):
    out = tmp_path / "hard"
    args = ["annotate", "unknown", pepper, "--model", MODELS / "generator-pepper", "--count", "8", "--seed", "3"]
    ranked = [*args, "--rank-with", MODELS / "intention", "--candidates", "128", "--phase", "picking"]
    result = run_iail(*ranked, "--misses-only", "--out", out, "--json")
    assert result.exit_code == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["missed"] == summary["stored"] == len(load_trajectories(out)) >= 1
    assert not any(_exact(out, pepper))
    shown = run_iail(*ranked, "--misses-only", "--out", tmp_path / "shown")
    assert shown.exit_code == 0 and f"kept the {summary['missed']} of 8 samples that missed" in shown.stdout


def test_bad_ranking_requests_are_one_line_and_write_nothing(pepper, tmp_path):
    args = ["annotate", "unknown", pepper, "--model", MODELS / "generator-pepper", "--count", "4"]
    out = tmp_path / "x"
    result = run_iail(*args, "--phase", "flying", "--out", out)
    assert result.exit_code == 2 and "no episode of phase flying (its phases: delivery, picking)" in result.stderr
    result = run_iail(*args, "--mode", "paper", "--misses-only", "--out", out)
    assert result.exit_code == 2 and "keeping only the misses needs mode 'executed', not 'paper'" in result.stderr
    result = run_iail(*args, "--rank-with", tmp_path / "no-bundle", "--out", out)
    assert result.exit_code == 2 and "cannot load the intention bundle" in result.stderr
    result = run_iail(*args, "--candidates", "64", "--out", out)
    assert result.exit_code == 2 and "name a bundle with --rank-with" in result.stderr
    result = run_iail(*args, "--take-away", "--phase", "picking", "--out", out)
    assert result.exit_code == 2 and "leave the phases out" in result.stderr
    assert not out.exists()
    with pytest.raises(AnnotationError, match="keeping only the misses"):
        draw_unknown_samples(pepper, GeneratorSampler(Generator.load(MODELS / "generator-pepper")), 2, mode="novelty",
                             misses_only=True, out=out)  # fmt: skip
