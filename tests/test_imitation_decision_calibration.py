"""Aligned thresholds calibrated on decisions: the best of K candidates executed in the team world, scored against
every held-out demonstration. Stand-ins with a known geometry (the generators' check's) make the outcome exact."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from iail_data.annotation.labels import LabelGenerator
from iail_data.annotation.vocabulary import load_vocabulary
from iail_data.intent import INTENT_METADATA_KEY, Intent
from iail_data.sim.generate import generate_datasets
from iail_data.sim.loader import load_world
from iail_data.trajectory import load_trajectories
from iail_models.imitation.calibration import EmbeddedSet, acceptance_key
from iail_models.imitation.decision_calibration import (
    DecisionCases,
    calibrate_instructions_on_decisions,
    calibrate_on_decisions,
    decision_cases,
    embed_instructions,
    execute_candidates,
)
from iail_models.imitation.imitator import Demonstration, Imitator
from iail_models.imitation.instructions import equivalent_instruction
from iail_models.imitation.thresholds import Thresholds
from tests.test_eval_generator_quality import ActionBundle, HalfIdle
from tests.test_imitation_batched import _robot
from tests.test_imitation_consensus import _texts


def test_the_cut_separates_right_from_wrong_chosen_candidates_of_relevant_phases():
    chosen = np.array([[2.6, 1.5, 1.9], [2.4, 1.7, 0.4]])
    correct = np.array([[True, False, False], [True, False, False]])
    # The third demonstration is of a phase the robot never achieves: its (low) score is no test of the cut.
    cases = DecisionCases("single_arm", chosen, correct, relevant=np.array([True, True, False]))
    cut = cases.threshold()
    assert 1.7 < cut < 2.4
    none_right = DecisionCases("single_arm", chosen, np.zeros_like(correct), np.array([True, True, True]))
    assert none_right.threshold() is None


def test_decisions_on_the_team_world_with_replayed_experts(tmp_path):
    world = load_world("team")
    generate_datasets(world, 8, 4, tmp_path, robots=["single_arm"])
    root = tmp_path / "single_arm"
    bundle = ActionBundle("single_arm")
    traj = load_trajectories(root)
    keys = [acceptance_key(Intent.from_dict(m[INTENT_METADATA_KEY])) for m in traj.metadata]
    with torch.no_grad():
        demos = bundle.encode_motion("single_arm", torch.as_tensor(traj.states), torch.as_tensor(traj.actions))
    demonstrations = [EmbeddedSet("single_arm", demos, keys)]
    # Half the candidates stand still (embedded as "unknown" itself), half replay the state's expert exactly.
    executed = execute_candidates(HalfIdle(root), root, world, candidates=4)
    assert executed.actions.shape[:2] == (8, 4) and executed.executed_count == 0  # executed when a decision needs it
    cases = decision_cases(bundle, executed, demonstrations, valid_threshold=-2.0)
    # Only the chosen candidates ran: each start state's replays, never its idle half.
    assert 0 < executed.executed_count <= 8 * 2
    assert all(executed.achieved(r, [0, 1]) == [None, None] for r in range(8))
    assert cases.chosen_aligned.shape == (8, 8)
    # Demonstrated its own episode, the chosen candidate is that episode's replay: cosine 1, and it does the task.
    assert np.allclose(np.diag(cases.chosen_aligned), np.e) and np.diag(cases.correct).all()
    same_key = np.array([[a == b for b in keys] for a in keys])
    assert np.array_equal(cases.correct, same_key)
    assert cases.relevant.all()  # every demonstration is a pick or a handover, phases the arm's replays achieve

    stored = Thresholds(per_robot={"single_arm": {"aligned": 1.1, "valid": -2.0}}, source="calibrated")
    calibrated = calibrate_on_decisions(bundle, stored, [executed], demonstrations)
    entry = calibrated.per_robot["single_arm"]
    assert calibrated.source == "calibrated on decisions" and entry["aligned_pairs"] == 1.1
    assert (~same_key).any()  # picks of several classes and handovers: wrong choices exist to cut against
    assert entry["aligned"] == cases.threshold()
    assert calibrated.on_pairs().aligned_for("single_arm") == 1.1 and calibrated.valid_for("single_arm") == -2.0


def test_settings_execute_each_robots_candidates_once_for_every_bundle(tmp_path):
    from iail_models.imitation.calibrated_bundle import DecisionSettings

    world = load_world("team")
    generate_datasets(world, 3, 5, tmp_path, robots=["single_arm", "cuboat"])
    settings = DecisionSettings(world, {"single_arm": HalfIdle(tmp_path / "single_arm")}, candidates=2)
    first = settings.executed([tmp_path / "single_arm", tmp_path / "cuboat"])  # cuboat: no generator, left out
    assert [e.robot for e in first] == ["single_arm"]
    assert settings.executed([tmp_path / "single_arm"])[0] is first[0]  # the paper-loss space reuses the draws


class TextBundle(ActionBundle):
    """ActionBundle with instructions: a text embeds as the mean direction of the trajectories it asks for, tilted
    45 degrees towards "unknown" (orthogonal to every motion), so it lies farther from each motion than their own
    demonstrations do, as real texts do."""

    def __init__(self, robot, root):
        super().__init__(robot)
        traj = load_trajectories(root)
        labels = LabelGenerator(load_vocabulary(), variants=0)
        with torch.no_grad():
            motions = self.encode_motion(robot, torch.as_tensor(traj.states), torch.as_tensor(traj.actions))
        self.by_text: dict[str, list[int]] = {}
        for i, meta in enumerate(traj.metadata):
            intent = Intent.from_dict(meta[INTENT_METADATA_KEY])
            for text in labels.levels(intent):
                self.by_text.setdefault(text, []).append(i)
        self.texts = {
            t: torch.nn.functional.normalize(
                torch.nn.functional.normalize(motions[rows].mean(0), dim=0) + self.unknown, dim=0
            )
            for t, rows in self.by_text.items()
        }

    def encode_text(self, texts):
        return torch.stack([self.texts[t] for t in texts])


def test_instructions_get_their_own_cut_on_the_same_decisions(tmp_path):
    world = load_world("team")
    generate_datasets(world, 8, 4, tmp_path, robots=["single_arm"])
    root = tmp_path / "single_arm"
    bundle = TextBundle("single_arm", root)
    instructions = embed_instructions(bundle, [root])
    # One query per distinct text a user may write, every level from the detailed to the class's name, keyed by
    # what imitation accepts of its intent.
    assert len(instructions.keys) == len(bundle.by_text) == instructions.embeddings.shape[0]
    traj = load_trajectories(root)
    intents = [Intent.from_dict(m[INTENT_METADATA_KEY]) for m in traj.metadata]
    keys = [acceptance_key(i) for i in intents]
    assert instructions.keys == [keys[rows[0]] for rows in bundle.by_text.values()]
    labels = LabelGenerator(load_vocabulary(), variants=0)
    pick = next(i for i in intents if i.phase == "picking")
    assert {equivalent_instruction(labels, pick), *labels.levels(pick)} <= set(bundle.by_text)
    assert len(labels.levels(pick)) > 1
    assert len(bundle.by_text) > len({equivalent_instruction(labels, i) for i in intents})

    executed = execute_candidates(HalfIdle(root), root, world, candidates=4)
    with torch.no_grad():
        demos = bundle.encode_motion("single_arm", torch.as_tensor(traj.states), torch.as_tensor(traj.actions))
    stored = Thresholds(per_robot={"single_arm": {"aligned": 1.1, "valid": -2.0}}, source="calibrated")
    by_demos = calibrate_on_decisions(bundle, stored, [executed], [EmbeddedSet("single_arm", demos, keys)])
    told = calibrate_instructions_on_decisions(bundle, by_demos, [executed], instructions)
    cases = decision_cases(bundle, executed, [instructions], valid_threshold=-2.0)
    entry = told.per_robot["single_arm"]
    assert entry["instruction_aligned"] == cases.threshold()
    assert entry["aligned"] == by_demos.aligned_for("single_arm")  # the demonstrations' cut is kept
    # The right replays lie at most cos 0.71 from their instruction: the demonstrations' cut (between cos 1 and the
    # wrong choices) turns most of them away; the instruction cut keeps them all and tells right from wrong better.
    right, wrong = cases.chosen_aligned[cases.correct], cases.chosen_aligned[~cases.correct & cases.relevant[None, :]]
    assert right.size and wrong.size and right.max() <= np.exp(np.sqrt(0.5)) + 1e-5

    def balanced_accuracy(cut):
        return ((right > cut).mean() + (wrong <= cut).mean()) / 2

    assert (right > entry["aligned"]).mean() < 0.5 and (right > entry["instruction_aligned"]).all()
    assert balanced_accuracy(entry["instruction_aligned"]) > balanced_accuracy(entry["aligned"]) + 0.2
    # Imitating an instruction uses it; the pair ablation and the paper's fixed pair drop it.
    assert told.for_instructions().aligned_for("single_arm") == entry["instruction_aligned"]
    assert told.on_pairs().for_instructions().aligned_for("single_arm") == 1.1
    assert told.fixed().for_instructions().aligned_for("single_arm") == told.aligned


def test_an_imitator_judges_an_instruction_by_the_instruction_cut():
    gen, enc, s = _robot("cuboat", seed=30)
    states = {"cuboat": np.zeros(s, np.float32)}
    text = _texts(["monitor M1"])[0]  # every text embeds alike here; the same vector as a pre-embedded demonstration
    everything = Imitator({"cuboat": gen}, {"cuboat": enc}, _texts, "unknown", Thresholds(valid=-10.0, aligned=0.0))
    best = everything.step(text, states, candidates=32, seed=1).decision.scores.v_aligned
    cuts = {"valid": -10.0, "aligned": best + 0.1, "instruction_aligned": best - 0.1}
    imitator = Imitator({"cuboat": gen}, {"cuboat": enc}, _texts, "unknown", Thresholds(per_robot={"cuboat": cuts}))
    told = imitator.step(Demonstration(instruction="monitor M1"), states, candidates=32, seed=1).decision
    assert told.robot == "cuboat" and told.scores.v_aligned == pytest.approx(best)
    assert imitator.step(text, states, candidates=32, seed=1).decision.inactive  # judged as a demonstration
    explicit = imitator.step(Demonstration(instruction="monitor M1"), states, 32, 1, thresholds=imitator.thresholds)
    assert explicit.decision.inactive  # thresholds given: used as they are
