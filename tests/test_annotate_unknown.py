"""'Unknown' samples from a real generator (iail_models' VAE, untrained) and from the data's own actions, in the three
labelling modes, through `iail annotate unknown` and the library."""

from __future__ import annotations

import json

import numpy as np
import pytest

from iail_data.annotation import read_episode_labels
from iail_data.annotation.labels import UNKNOWN_LABEL, LabelGenerator
from iail_data.annotation.sim_executor import WorldExecutor
from iail_data.annotation.store import AnnotationError
from iail_data.annotation.unknown import UNKNOWN_METADATA_KEY, companion_root, draw_unknown_samples
from iail_data.annotation.vocabulary import load_vocabulary
from iail_data.episode_metadata import read_episode_metadata
from iail_data.intent import Intent
from iail_data.lerobot_io import LeRobotDataset
from iail_data.sim.generate import generate_datasets
from iail_data.trajectory import load_trajectories
from iail_models.generator import Generator, GeneratorConfig
from tests.cli_runner import run_iail


class ReplaySampler:
    """The dataset's own expert actions as 'samples': a real sampler whose outcomes are known (each one is an expert
    demonstration), so executed-mode labels can be checked against the recorded intents."""

    def __init__(self, root):
        self.traj = load_trajectories(root)

    def sample(self, states, n_per_state, seed):
        rows = [int(np.flatnonzero((self.traj.states == s).all(axis=1))[0]) for s in states]
        return np.repeat(self.traj.actions[rows][:, None], n_per_state, axis=1)

    def provenance(self):
        return {"source": "replay of the expert dataset"}


@pytest.fixture(scope="module")
def drone(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    generate_datasets("monitoring", 8, 3, out, robots=["monitor_drone"])
    return out / "monitor_drone"


@pytest.fixture(scope="module")
def generator_folder(drone, tmp_path_factory):
    traj = load_trajectories(drone)
    config = GeneratorConfig(
        robot=traj.robot,
        state_dim=traj.state_dim,
        horizon=traj.horizon,
        action_dim=traj.action_dim,
        latent_dim=4,
        width=32,
        layers=2,
    )
    folder = tmp_path_factory.mktemp("model") / "generator"
    Generator(config, traj.normalizer).save(folder)
    return folder


def test_paper_mode_labels_every_sample_unknown_with_provenance(drone, generator_folder, tmp_path):
    out = tmp_path / "drone-unknown"
    result = run_iail(
        "annotate",
        "unknown",
        drone,
        "--model",
        generator_folder,
        "--count",
        "10",
        "--mode",
        "paper",
        "--robot",
        "monitor_drone",
        "--seed",
        "5",
        "--out",
        out,
        "--json",
    )
    assert result.exit_code == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["stored"] == 10 and summary["unknown"] == 10 and summary["mode"] == "paper"
    labels = read_episode_labels(out)
    assert all([lb.text for lb in lbs] == [UNKNOWN_LABEL] for lbs in labels.values())
    meta = read_episode_metadata(out)[0][UNKNOWN_METADATA_KEY]
    assert meta["generator"]["source"] == "folder" and meta["seed"] == 5 and meta["mode"] == "paper"
    assert 0 <= meta["source_episode"] < 8
    item = LeRobotDataset("local/drone-unknown", root=out)[0]
    assert item["task"] == UNKNOWN_LABEL and item["language_persistent"][0]["content"] == UNKNOWN_LABEL
    companion = load_trajectories(out)
    source = load_trajectories(drone)
    assert companion.actions.shape == (10, source.horizon, source.action_dim)
    assert np.array_equal(companion.states[0], source.states[meta["source_episode"]])
    again = run_iail(
        "annotate",
        "unknown",
        drone,
        "--model",
        generator_folder,
        "--count",
        "10",
        "--mode",
        "paper",
        "--seed",
        "5",
        "--out",
        tmp_path / "again",
    )
    assert again.exit_code == 0
    assert np.array_equal(load_trajectories(tmp_path / "again").actions, companion.actions)
    refused = run_iail("annotate", "unknown", drone, "--model", generator_folder, "--count", "3", "--out", out)
    assert refused.exit_code == 2 and "already exists (pass replace" in refused.stderr


def test_executed_mode_is_the_default_in_simulation_and_labels_by_outcome(drone, generator_folder):
    result = run_iail("annotate", "unknown", drone, "--model", generator_folder, "--count", "12", "--json")
    assert result.exit_code == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["mode"] == "executed"
    out = companion_root(drone)
    labels, metadata = read_episode_labels(out), read_episode_metadata(out)
    generator = LabelGenerator(load_vocabulary(), variants=0)
    unknown = 0
    for record in metadata:
        achieved = Intent.from_dict(record["intent"])
        texts = [lb.text for lb in labels[record["episode_index"]] if lb.variant == 0]
        if achieved.is_task:
            assert texts == generator.levels(achieved)
        else:
            assert texts == [UNKNOWN_LABEL]
            unknown += 1
    assert summary["unknown"] == unknown and summary["stored"] == 12


def test_expert_actions_executed_reproduce_their_intents(drone, tmp_path):
    executor = WorldExecutor("monitoring", "monitor_drone")
    result = draw_unknown_samples(drone, ReplaySampler(drone), 8, seed=1, executor=executor, out=tmp_path / "replay")
    assert result.mode == "executed" and result.unknown == 0 and result.valid_rate == 1.0
    source = {r["episode_index"]: r["intent"] for r in read_episode_metadata(drone)}
    for record in read_episode_metadata(tmp_path / "replay"):
        assert record["intent"] == source[record[UNKNOWN_METADATA_KEY]["source_episode"]]


def test_executed_samples_record_the_trajectory_they_ran(drone, tmp_path):
    """An executed sample's frames are what the world ran (frame 0 the sample's recorded s), so a dynamics model can
    learn from it; a sample labelled without running repeats its start, and the corpus tells the two apart."""
    import torch

    from iail_models.data import build_corpus, load_labelled_dataset
    from iail_models.training.intention_training import IntentionTrainConfig, _fit_dynamics

    executor = WorldExecutor("monitoring", "monitor_drone")
    draw_unknown_samples(drone, ReplaySampler(drone), 6, seed=2, executor=executor, out=tmp_path / "ran")
    draw_unknown_samples(drone, ReplaySampler(drone), 6, seed=2, mode="paper", out=tmp_path / "drawn")
    ran, drawn, source = (load_trajectories(p) for p in (tmp_path / "ran", tmp_path / "drawn", drone))
    np.testing.assert_array_equal(ran.states, drawn.states)  # the trajectory tensor is the same either way
    world, sd = executor.world, executor.world.spec("monitor_drone").state_dim
    frames = LeRobotDataset("local/ran", root=tmp_path / "ran")
    for i, record in enumerate(read_episode_metadata(tmp_path / "ran")):
        assert record[UNKNOWN_METADATA_KEY]["state_frames"] == "executed"
        row = int(np.flatnonzero(source.episode_index == record[UNKNOWN_METADATA_KEY]["source_episode"])[0])
        ws = executor.start_state(source.metadata[row], source.states[row])
        executed = world.execute(executor.robot, ws, ran.actions[i].astype(float)).states[: ran.horizon]
        np.testing.assert_allclose(ran.state_frames[i, 0], ran.states[i, :sd])
        np.testing.assert_allclose(ran.state_frames[i, 1:], executed[1:], atol=1e-5)
        assert np.abs(ran.state_frames[i, -1] - ran.state_frames[i, 0]).max() > 0.05  # the drone moved
        np.testing.assert_array_equal(drawn.state_frames[i], np.repeat(drawn.states[i : i + 1, :sd], ran.horizon, 0))
        last = frames[int(frames.meta.episodes["dataset_to_index"][i]) - 1]["observation.environment_state"].numpy()
        np.testing.assert_allclose(
            last, world.perceive_frames(executor.robot, ws, executed[-1:], None, 0.0)[0], atol=1e-5
        )
    corpus = build_corpus(
        [load_labelled_dataset(drone), *(load_labelled_dataset(tmp_path / n, unknown=True) for n in ("ran", "drawn"))],
        holdout_fraction=0.0,
    )
    rows = corpus.train["monitor_drone"]
    # Rows come in dataset order: the expert's, then the companions by path ("drawn" before "ran").
    assert rows.recorded_rows().tolist() == [True] * len(source) + [False] * 6 + [True] * 6

    # The rollout dynamics learn from the executed runs only when asked, and never from the repeated starts.
    def fitted(from_samples: bool, companions: list[str]):
        data = [load_labelled_dataset(drone), *(load_labelled_dataset(tmp_path / n, unknown=True) for n in companions)]
        rows = build_corpus(data, holdout_fraction=0.0).train["monitor_drone"]
        config = IntentionTrainConfig(rollout=True, dynamics_steps=50, dynamics_from_samples=from_samples)
        return _fit_dynamics(rows, list(source.state_names), config).state_dict()

    def same(a, b) -> bool:
        return all(torch.equal(a[k], b[k]) for k in a)

    experts_only = fitted(False, ["ran", "drawn"])
    assert not same(fitted(True, ["ran", "drawn"]), experts_only)
    assert same(fitted(True, ["drawn"]), experts_only)


def test_novelty_mode_keeps_only_samples_far_from_the_data(drone, generator_folder, tmp_path):
    from iail_models.loading import GeneratorSampler

    with pytest.raises(AnnotationError, match="none of the 8 samples lies farther from the data"):
        draw_unknown_samples(drone, ReplaySampler(drone), 8, mode="novelty", out=tmp_path / "near")
    assert not (tmp_path / "near").exists()
    sampler = GeneratorSampler.from_ref(generator_folder)
    result = draw_unknown_samples(drone, sampler, 16, mode="novelty", out=tmp_path / "far")
    assert 0 < result.stored <= 16 and result.unknown == result.stored
    for record in read_episode_metadata(tmp_path / "far"):
        info = record[UNKNOWN_METADATA_KEY]
        assert info["novelty"] > info["novelty_threshold"] == result.novelty_threshold


def test_bad_requests_are_one_line(drone, generator_folder, tmp_path):
    result = run_iail("annotate", "unknown", drone, "--model", generator_folder, "--robot", "spark", "--count", "2")
    assert result.exit_code == 2 and "holds robot 'monitor_drone', not 'spark'" in result.stderr
    result = run_iail("annotate", "unknown", drone, "--model", tmp_path / "nothing", "--count", "2")
    assert result.exit_code == 2 and "cannot load the generator" in result.stderr
    with pytest.raises(AnnotationError, match="mode 'executed' needs an executor"):
        draw_unknown_samples(drone, ReplaySampler(drone), 2, mode="executed", out=tmp_path / "x")


class BodyReplaySampler(ReplaySampler):
    """The expert's own actions for a state whose context was changed: matched on the body columns only."""

    def __init__(self, root, body_dim):
        super().__init__(root)
        self.body_dim = body_dim

    def sample(self, states, n_per_state, seed):
        body = self.traj.states[:, : self.body_dim]
        rows = [int(np.flatnonzero((body == s[: self.body_dim]).all(axis=1))[0]) for s in states]
        return np.repeat(self.traj.actions[rows][:, None], n_per_state, axis=1)


def test_taking_the_target_away_makes_the_experts_own_picks_achieve_nothing_of_it(tmp_path):
    """Fig. 3D's world with no cup, for training: at a pick's start with its item's class gone, the robot senses no
    item of that class, and the expert's own reach for it, executed there, no longer picks one."""
    generate_datasets("team", 12, 5, tmp_path, robots=["single_arm"])
    root = tmp_path / "single_arm"
    executor = WorldExecutor("team", "single_arm")
    world, sd = executor.world, executor.world.spec("single_arm").state_dim
    source = load_trajectories(root)
    picks = [i for i, md in enumerate(source.metadata) if md["intent"]["phase"] == "picking"]
    assert picks, "the single arm's episodes are picks"

    sampler = BodyReplaySampler(root, sd)
    kept = draw_unknown_samples(root, sampler, 6, seed=1, executor=executor, out=tmp_path / "kept")
    assert kept.unknown == 0  # with the item there, the replayed picks pick it
    result = draw_unknown_samples(root, sampler, 6, seed=1, executor=executor, out=tmp_path / "away", take_away=True)
    away = load_trajectories(tmp_path / "away")
    assert result.stored == 6
    for i, record in enumerate(read_episode_metadata(tmp_path / "away")):
        info = record[UNKNOWN_METADATA_KEY]
        assert info["taken_away"] == "the target's item class"
        row = int(np.flatnonzero(source.episode_index == info["source_episode"])[0])
        target = Intent.from_dict(source.metadata[row]["intent"])
        assert target.phase == "picking"
        np.testing.assert_array_equal(away.states[i, :sd], source.states[row, :sd])  # the body as recorded
        ws = executor.without_target_class(source.metadata[row], source.states[row])
        lying = [world.catalogue.get(it.instance).item_class for it in ws.items if it.status == "placed"]
        assert target.item.item_class not in lying and lying  # that class is gone, the other items stay
        assert not np.allclose(away.states[i, sd:], source.states[row, sd:])  # and the robot senses it
        achieved = Intent.from_dict(record["intent"])
        assert achieved.item is None or achieved.item.item_class != target.item.item_class
    assert result.unknown >= 1  # and at least one of the reaches now achieves nothing: an "unknown" to learn from


def test_taking_away_needs_episodes_that_act_on_a_lying_item_and_the_executed_mode(drone, generator_folder, tmp_path):
    out = tmp_path / "cli"
    result = run_iail(
        "annotate", "unknown", drone, "--model", generator_folder, "--count", "2", "--take-away", "--out", out
    )
    assert result.exit_code == 2 and "no episode acts on an item lying in the world" in result.stderr
    assert not out.exists()
    executor = WorldExecutor("monitoring", "monitor_drone")
    with pytest.raises(AnnotationError, match="no episode acts on an item lying in the world"):
        draw_unknown_samples(drone, ReplaySampler(drone), 4, executor=executor, out=tmp_path / "a", take_away=True)
    with pytest.raises(AnnotationError, match="taking the target away needs mode 'executed', not 'paper'"):
        draw_unknown_samples(drone, ReplaySampler(drone), 4, mode="paper", out=tmp_path / "b", take_away=True)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
