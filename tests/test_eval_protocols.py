"""A reduced monitoring protocol end to end on the real world, real (small, briefly trained) models and the report."""

from __future__ import annotations

import json
import zlib

import numpy as np
import pytest
import torch
from scipy import stats

from iail_data.intent import Intent, ItemRef
from iail_data.sim.describe import describe_intent
from iail_data.sim.loader import load_world
from iail_data.trajectory import Normalizer
from iail_models.annotation_encoder import AnnotationEncoder, AnnotationEncoderConfig
from iail_models.baselines.density import DensityConfig, train_density_baseline
from iail_models.baselines.description import DescriptionBaseline, DescriptionConfig, train_language_policy
from iail_models.bundle import IntentionBundle
from iail_models.evaluation import paper_numbers as pn
from iail_models.evaluation.protocols import (
    ProtocolConfig,
    SeedModels,
    achievable_intents,
    demonstrations,
    iail_candidates,
    learner_observations,
    method_actions,
    run_world_protocol,
    same_starts,
    stable_seed,
)
from iail_models.evaluation.report import ReportInputs, write_report
from iail_models.evaluation.scores import WorldScores, best_achievable, score_outcome
from iail_models.generator import Generator, GeneratorConfig
from iail_models.imitation.association import associate_rows
from iail_models.imitation.imitator import Imitator
from iail_models.imitation.intent_check import IntentCheck
from iail_models.imitation.thresholds import Thresholds
from iail_models.motion_encoder import MotionEncoder, MotionEncoderConfig

RUNS = 4


def test_scores_follow_the_paper():
    blue, red = Intent("monitoring", target="blue_box"), Intent("monitoring", target="red_box")
    cup = Intent("picking", item=ItemRef("white_paper_cup", "cup"))
    other_cup = Intent("picking", item=ItemRef("red_plastic_cup", "cup"))
    tape = Intent("picking", item=ItemRef("yellow_tape", "tape"))
    assert score_outcome(blue, blue) == 1.0 and score_outcome(blue, red) == -1.0 and score_outcome(blue, None) == 0.0
    assert score_outcome(blue, Intent("invalid")) == -1.0 and score_outcome(blue, Intent("none")) == -1.0
    assert score_outcome(cup, cup) == 1.0 and score_outcome(cup, other_cup) == 0.5 and score_outcome(cup, tape) == -1.0
    assert best_achievable(cup, [tape, other_cup]) == 0.5 and best_achievable(cup, [tape]) == 0.0


def test_achievable_follows_each_world():
    monitoring = load_world("monitoring")
    ws = monitoring.initial_state(np.random.default_rng(0))
    assert [i.target for i in achievable_intents(monitoring, "monitor_pepper", ws)] == ["blue_box"]
    assert [i.target for i in achievable_intents(monitoring, "monitor_carter", ws)] == ["red_box"]
    picking = load_world("picking")
    ws = picking.initial_state(np.random.default_rng(0))
    mine = {it.instance for it in ws.items_at(picking.place("ur5_left"))}
    assert {i.item.instance for i in achievable_intents(picking, "ur5_left", ws)} == mine and len(mine) == 4


def _models(world) -> SeedModels:
    torch.manual_seed(0)
    robots = world.robots
    train = {r: demonstrations(world, r, 12, seed=99) for r in robots}
    texts = sorted({describe_intent(i) for d in train.values() for i in d.intents}) + ["unknown"]
    annotation = AnnotationEncoder(AnnotationEncoderConfig(embed_dim=16, width=32))
    annotation.load_cache(texts, torch.randn(len(texts), 384, generator=torch.Generator().manual_seed(1)))
    gens, encoders = {}, {}
    for r in robots:
        s, a = train[r].states.shape[1], train[r].actions.shape[1:]
        gens[r] = Generator(
            GeneratorConfig(robot=r, state_dim=s, horizon=a[0], action_dim=a[1], latent_dim=4, width=32, layers=2)
        ).eval()
        encoders[r] = MotionEncoder(
            MotionEncoderConfig(robot=r, state_dim=s, horizon=a[0], action_dim=a[1], embed_dim=16, width=32, layers=2)
        ).eval()
    bundle = IntentionBundle(encoders, annotation.eval(), unknown_text="unknown")
    # Permissive thresholds so that untrained encoders still act in some runs and stay inactive in others.
    imitator = Imitator(gens, encoders, bundle.encode_text, "unknown", Thresholds(valid=-2.0, aligned=1.1))
    dcfg = DensityConfig(steps=20, batch_size=12, width=32, layers=2)
    density = {
        p: train_density_baseline(
            gens[p.demonstrator],
            gens[p.learner],
            (train[p.demonstrator].states, train[p.demonstrator].actions),
            (train[p.learner].states, train[p.learner].actions),
            dcfg,
        )
        for p in pn.MONITOR_PAIRS
    }
    pcfg = DescriptionConfig(steps=20, batch_size=12, width=32, layers=2)
    description = {}
    for r in robots:
        d = train[r]
        normalizer = _normalizer(d)
        policy = train_language_policy(
            r, d.states, d.actions, [[describe_intent(i)] for i in d.intents], bundle.encode_text, normalizer, pcfg
        )
        description[r] = DescriptionBaseline(bundle, texts, policy)
    return SeedModels(seed=0, imitator=imitator, density=density, description=description)


def _normalizer(d) -> Normalizer:
    a = d.actions.reshape(-1, d.actions.shape[-1])
    return Normalizer(d.states.mean(0), d.states.std(0) + 1e-3, a.mean(0), a.std(0) + 1e-3)


@pytest.fixture(scope="module")
def monitoring_scores() -> WorldScores:
    world = load_world("monitoring")
    return run_world_protocol(
        world,
        pn.MONITOR_PAIRS,
        [_models(world)],
        ProtocolConfig(runs=RUNS, candidates=16),
        versions={"iail seed 0": "test-bundle"},
    )


def test_protocol_covers_every_pair_and_method(monitoring_scores):
    s = monitoring_scores
    assert s.methods == ["iail", "density", "description"] and len(s.pairs) == 16
    for key, runs in s.runs.items():
        assert runs.scores.shape == (RUNS,) and set(np.unique(runs.scores)) <= {-1.0, 0.0, 1.0}, key
    # Pepper cannot see the red box: when Carter demonstrates (always red), Pepper's best is to stay inactive.
    assert np.all(s.get("iail", pn.Pair("monitor_carter", "monitor_pepper")).best == 0.0)
    assert np.all(s.get("density", pn.Pair("monitor_pepper", "monitor_pepper")).best == 1.0)
    # Baselines never stay inactive.
    assert all((s.get(m, p).scores != 0).all() for m in ("density", "description") for p in s.pairs)


def _hashed_texts(texts):
    """A stand-in text encoder: each text its own fixed random unit vector, so that candidates read as some key."""
    rows = [torch.randn(16, generator=torch.Generator().manual_seed(zlib.crc32(t.encode()))) for t in texts]
    return torch.nn.functional.normalize(torch.stack(rows), dim=1)


def test_the_iail_protocol_decides_with_the_imitators_intent_check():
    world = load_world("monitoring")
    models = _models(world)
    imitator = models.imitator
    pair = pn.Pair("monitor_drone", "monitor_pepper")
    demos = demonstrations(world, pair.demonstrator, 24, seed=3)
    states = learner_observations(world, pair.learner, demos, seed=3)
    config = ProtocolConfig(runs=24, candidates=16)
    plain = method_actions("iail", models, pair, demos, states, config)
    intents = [i for r in world.robots for i in demonstrations(world, r, 12, seed=99).intents]
    imitator.intent_check = check = IntentCheck(intents, _hashed_texts, margin=0.0)
    checked = method_actions("iail", models, pair, demos, states, config)
    # What the check should decide on the same candidates (the protocol draws them with this seed).
    cands = iail_candidates(
        imitator, pair.learner, states, 16, stable_seed("iail", pair.learner, models.seed, config.world_seed)
    )
    with torch.no_grad():
        demo_emb = imitator.motion_encoders[pair.demonstrator].encode(
            torch.as_tensor(demos.states), torch.as_tensor(demos.actions)
        )
    th = imitator.thresholds
    expected = associate_rows(
        cands.embeddings,
        demo_emb.float(),
        imitator.unknown,
        th.valid_for(pair.learner),
        th.aligned_for(pair.learner),
        check.reads_as_rows(cands.embeddings, demo_emb.float()),
    )
    assert np.array_equal(np.isnan(checked).all(axis=(1, 2)), expected.chosen < 0)
    active = expected.chosen >= 0
    np.testing.assert_array_equal(checked[active], cands.actions[active, expected.chosen[active]])
    # The check changed some runs' decisions: without it they acted, with it they stay inactive.
    assert (np.isnan(checked).all(axis=(1, 2)) & ~np.isnan(plain).all(axis=(1, 2))).any()


def test_every_demonstrator_starts_run_r_from_the_same_state():
    world = load_world("picking")
    a, b = demonstrations(world, "ur5_left", 3, 0), demonstrations(world, "ur5_right", 3, 0)
    assert same_starts(a, b) and not same_starts(a, demonstrations(world, "ur5_right", 3, 1))
    assert all(
        i.item.instance in {it.instance for it in ws.items_at(world.place("ur5_left"))}
        for i, ws in zip(a.intents, a.world_states, strict=True)
    )


def test_protocol_is_deterministic(monitoring_scores):
    world = load_world("monitoring")
    pair = pn.Pair("monitor_drone", "monitor_biped")
    again = run_world_protocol(world, [pair], [_models(world)], ProtocolConfig(runs=RUNS, candidates=16))
    for m in monitoring_scores.methods:
        np.testing.assert_array_equal(again.get(m, pair).scores, monitoring_scores.get(m, pair).scores)


@pytest.mark.filterwarnings("ignore:Precision loss:RuntimeWarning")
def test_report_statistics_equal_scipy(monitoring_scores, tmp_path):
    files = write_report(
        ReportInputs(
            command="iail eval monitoring --runs 4", seeds=[0], models={"iail": "x"}, monitoring=monitoring_scores
        ),
        tmp_path / "out",
    )
    text = files.report.read_text()
    for needle in (
        "## Monitoring world",
        "table S3",
        "table S4",
        "average over highlighted pairs",
        "iail eval monitoring --runs 4",
        "figures/monitoring_scores.png",
        "## Goals (issues 6 and 8)",
        "monitoring: P < 0.001 against density on all highlighted pairs",
    ):
        assert needle in text
    assert all(p.exists() and p.stat().st_size > 10_000 for p in files.figures)
    results = json.loads(files.results.read_text())
    assert len(results["goals"]) == 6 and all(isinstance(g["met"], bool) for g in results["goals"])
    saved = WorldScores.load(tmp_path / "out" / "monitoring_scores.json")
    for baseline in ("density", "description"):
        for row in results["monitoring"]["statistics"][baseline]:
            pair = pn.Pair(row["demonstrator"], row["learner"])
            a, b = saved.get("iail", pair).scores, saved.get(baseline, pair).scores
            assert row["delta"] == pytest.approx(a.mean() - b.mean())
            if row["t"] is not None:
                ref = stats.ttest_ind(a, b, equal_var=False)
                assert row["t"] == pytest.approx(ref.statistic) and row["p"] == pytest.approx(ref.pvalue)
    # Rewriting replaces the report in one piece.
    write_report(ReportInputs(command="again", seeds=[0], monitoring=monitoring_scores), tmp_path / "out")
    assert "again" in (tmp_path / "out" / "report.md").read_text()
    assert not list(tmp_path.glob(".out*"))
