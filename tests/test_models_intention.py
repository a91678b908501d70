"""The intention space trained jointly on several robots: nearest labels, "unknown" samples, the bundle's files."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from iail_data.dataset_writer import write_episodes
from iail_data.robot_spec import VectorFeature, get_robot_spec
from iail_data.trajectory import load_trajectories
from iail_models.bundle import BundleMismatchError, IntentionBundle
from iail_models.data import build_corpus, load_labelled_dataset
from iail_models.training.generator_training import GeneratorTrainConfig, train_generator
from iail_models.training.intention_training import IntentionTrainConfig, train_intention
from iail_models.training.runs import bundle_from_run
from tests.goal_datasets import (
    goal_episode,
    goal_task,
    outcome_labels,
    write_goal_dataset,
    write_sampled_dataset,
)

ROBOTS = ("cuboat", "diablo", "monitor_carter")


@pytest.fixture(scope="module")
def team(tmp_path_factory):
    """Three robots of different sizes, four goals each; the cuboat also has generator samples (a companion set)."""
    torch.set_num_threads(1)
    tmp = tmp_path_factory.mktemp("team")
    roots = {r: write_goal_dataset(tmp / r, r, 25, seed=i) for i, r in enumerate(ROBOTS)}
    boat = load_trajectories(roots["cuboat"])
    # A barely trained generator under the paper's N(0, I) prior: its samples often miss, which is what these tests
    # need for the "unknown" set (the exemplar prior's samples stay close to the expert episodes).
    config = GeneratorTrainConfig(steps=60, batch_size=50, beta_kl=1.0, prior="standard")
    gen = train_generator(boat, config).model
    # Unknown samples start from fresh states: sampled at the expert states themselves, a held-out episode's state
    # would have been seen in training only with the label "unknown".
    starts = load_trajectories(write_goal_dataset(tmp / "starts", "cuboat", 20, seed=7)).states
    samples = gen.sample(starts, 1, seed=11)[:, 0]
    # Labelled by executed outcome (what the design's reference experiment found works): reaching a goal is that
    # goal, anything else is "unknown".
    labels = outcome_labels(starts, samples)
    assert labels.count("unknown") >= len(labels) // 4
    unknown_root = write_sampled_dataset(tmp / "cuboat-unknown", "cuboat", starts, samples, labels)
    datasets = [load_labelled_dataset(roots[r]) for r in ROBOTS] + [load_labelled_dataset(unknown_root, unknown=True)]
    corpus = build_corpus(datasets, holdout_fraction=0.2, seed=0)
    run = train_intention(corpus, IntentionTrainConfig(steps=400, batch_size=128, seed=0))
    return roots, corpus, run, gen, boat


def test_held_out_trajectories_are_nearest_their_own_label(team):
    _, corpus, run, _, _ = team
    metrics = run.final_metrics
    assert metrics["final.nearest_label_acc"] >= 0.95, metrics
    for robot in ROBOTS:
        assert metrics[f"final.{robot}.nearest_label_acc"] >= 0.9, metrics
    # Recomputed by hand from the encoders on the held-out rows: the nearest of all labels is the episode's own.
    texts = run.model.annotation.encode(corpus.vocabulary)
    hits = total = 0
    for robot in ROBOTS:
        rows = corpus.holdout[robot]
        expert = ~rows.unknown
        sims = run.model.motion[robot].encode(rows.states, rows.actions) @ texts.T
        nearest = sims.argmax(1).tolist()
        hits += sum(int(n in ids) for n, ids, e in zip(nearest, rows.label_ids, expert, strict=True) if e)
        total += int(expert.sum())
    assert total >= 55 and hits / total >= 0.95


def test_far_generator_samples_sit_closer_to_unknown_than_expert_trajectories(team):
    _, corpus, run, gen, boat = team
    bundle = bundle_from_run(run.model, corpus.vocabulary, run.config)
    held = corpus.holdout["cuboat"]
    expert = held.states[~torch.as_tensor(held.unknown)], held.actions[~torch.as_tensor(held.unknown)]
    states = expert[0].numpy()
    fresh = gen.sample(states, 8, seed=99).reshape(-1, boat.horizon, boat.action_dim)
    fresh_states = np.repeat(states, 8, axis=0)
    # "Far from the data": the half of the fresh samples farthest from every expert action sequence.
    dist = np.linalg.norm(fresh.reshape(len(fresh), -1)[:, None] - boat.actions.reshape(len(boat.actions), -1), axis=2)
    far = dist.min(1) > np.median(dist.min(1))
    unknown = bundle.unknown_encoding().numpy()
    far_cos = bundle.encode_motion("cuboat", fresh_states[far], fresh[far]) @ unknown
    expert_cos = bundle.encode_motion("cuboat", expert[0].numpy(), expert[1].numpy()) @ unknown
    assert float(far_cos.mean()) > float(expert_cos.mean()) + 0.2
    assert run.final_metrics["final.unknown_sample_unknown_cos"] > run.final_metrics["final.expert_unknown_cos"]


def test_bundle_round_trip_and_dataset_mismatch(team, tmp_path):
    roots, corpus, run, _, _ = team
    bundle = bundle_from_run(run.model, corpus.vocabulary, run.config)
    loaded = IntentionBundle.load(bundle.save(tmp_path / "bundle"))
    assert loaded.robots == sorted(ROBOTS) and loaded.unknown_text == "unknown"
    assert loaded.specs["diablo"] == get_robot_spec("diablo")
    assert loaded.thresholds.valid_for("diablo") < 0
    rows = corpus.holdout["diablo"]
    assert torch.equal(loaded.encode_motion("diablo", rows.states, rows.actions),
                       bundle.encode_motion("diablo", rows.states, rows.actions))  # fmt: skip
    assert torch.allclose(loaded.encode_text([goal_task("east")]), bundle.encode_text([goal_task("east")]))
    assert loaded.check_datasets(list(roots.values())) == list(ROBOTS)

    spec = get_robot_spec("diablo")
    wider = spec.model_copy(update={"state": VectorFeature(names=[*spec.state.names, "extra"])})
    ep = goal_episode(wider, np.random.default_rng(0), "north", np.zeros(2))
    write_episodes(wider, [ep], tmp_path / "diablo-wider")
    size = spec.state_dim + spec.context_dim
    expected = rf"robot 'diablo': dataset state\+context size is {size + 1}, .* {size}$"
    with pytest.raises(BundleMismatchError, match=expected):
        loaded.check_dataset(tmp_path / "diablo-wider")
    tello = get_robot_spec("tello")
    write_episodes(tello, [goal_episode(tello, np.random.default_rng(0), "east", np.zeros(2))], tmp_path / "tello")
    with pytest.raises(BundleMismatchError, match="robot 'tello' is not in the bundle"):
        loaded.check_dataset(tmp_path / "tello")


def test_fine_tuned_backbone_trains_and_travels_with_the_bundle(team, tmp_path):
    roots, *_ = team
    corpus = build_corpus([load_labelled_dataset(roots["cuboat"])], holdout_fraction=0.0, seed=0)
    cfg = IntentionTrainConfig(steps=2, batch_size=8, finetune_backbone=True, backbone_lr=1e-3)
    run = train_intention(corpus, cfg)
    backbone = run.model.annotation.backbone
    assert backbone is not None
    from iail_models.annotation_encoder import load_backbone

    frozen = dict(load_backbone().named_parameters())
    changed = [n for n, p in backbone.named_parameters() if not torch.equal(p, frozen[n])]
    assert changed  # the backbone's own weights moved; the shared frozen one did not
    bundle = bundle_from_run(run.model, corpus.vocabulary, cfg)
    loaded = IntentionBundle.load(bundle.save(tmp_path / "ft"))
    text = ["go to the far corner"]  # not in the vocabulary: goes through the fine-tuned backbone
    assert torch.allclose(loaded.encode_text(text), bundle.encode_text(text), atol=1e-6)
