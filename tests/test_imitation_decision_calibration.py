"""Aligned thresholds calibrated on decisions: the best of K candidates executed in the team world, scored against
every held-out demonstration. Stand-ins with a known geometry (the generators' check's) make the outcome exact."""

from __future__ import annotations

import numpy as np
import torch

from iail_data.intent import INTENT_METADATA_KEY, Intent
from iail_data.sim.generate import generate_datasets
from iail_data.sim.loader import load_world
from iail_data.trajectory import load_trajectories
from iail_models.imitation.calibration import EmbeddedSet, acceptance_key
from iail_models.imitation.decision_calibration import (
    DecisionCases,
    calibrate_on_decisions,
    decision_cases,
    execute_candidates,
)
from iail_models.imitation.thresholds import Thresholds
from tests.test_eval_generator_quality import ActionBundle, HalfIdle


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
    assert executed.actions.shape[:2] == (8, 4) and all(row[:2] == [None, None] for row in executed.achieved)
    cases = decision_cases(bundle, executed, demonstrations, valid_threshold=-2.0)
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
