"""Tables 1 and 2 from scenario outcomes with hand-counted answers, and a reduced team protocol on the real world."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from iail_data.errors import IailError
from iail_data.intent import Intent
from iail_data.sim.loader import load_world
from iail_data.sim.scenarios import learner_chain, learner_start, sample_scenarios
from iail_models.evaluation.ablations import run_team_ablations, team_ablation_variants
from iail_models.evaluation.latent_metrics import task_key
from iail_models.evaluation.protocols import (
    held_out_latent_set,
    run_team_protocol,
    run_team_step_protocol,
    step_result,
    within_capabilities,
)
from iail_models.evaluation.team_metrics import (
    STEP_RESULTS,
    Assignment,
    ScenarioOutcome,
    StepOutcome,
    instruction_agreement,
    instruction_agreement_by_scenario,
    step_table,
    team_tables,
)
from iail_models.imitation.association import BEST_V, MOST_PASSING
from iail_models.imitation.decision_rules import PAPERS, DecisionRules
from iail_models.imitation.imitator import Imitator
from iail_models.imitation.intent_check import IntentCheck
from iail_models.imitation.thresholds import Thresholds
from tests.untrained_models import untrained_models

LEARNERS = ("cuboat", "single_arm", "pepper", "diablo")


def _own(seed, k, situation, success, best):
    steps = (Assignment("monitoring", "cuboat"), Assignment("picking", "pepper"), Assignment("delivery", "pepper"))
    return ScenarioOutcome(k, seed, situation, success, best, steps)


def _handover(seed, k, situation, success, best, deliverer="diablo"):
    steps = (
        Assignment("monitoring", "diablo"),
        Assignment("picking", "single_arm"),
        Assignment("prepare_handover", deliverer),
        Assignment("complete_handover", "single_arm"),
        Assignment("delivery", deliverer, feasible=deliverer != "cuboat", executed=success),
    )
    return ScenarioOutcome(k, seed, situation, success, best, steps)


def _outcomes():
    out = []
    for seed, extra_failure in ((0, False), (1, True)):
        out += [
            _own(seed, 0, "same_item", True, True),
            _handover(seed, 1, "same_class", True, True, "pepper"),
            _handover(seed, 2, "same_class", not extra_failure, not extra_failure),
            ScenarioOutcome(3, seed, "infeasible", False, True, ()),
        ]
    return out


def test_table1_by_hand():
    tables = team_tables(_outcomes(), LEARNERS)
    rows = {r.name: r for r in tables.table1}
    # 3 feasible scenarios per seed: 3 and 2 successes -> mean 2.5, SD 0.707, rate 5/6.
    assert rows["Task success"].scenarios == 3 and rows["Task success"].mean == pytest.approx(2.5)
    assert rows["Task success"].sd == pytest.approx(np.std([3, 2], ddof=1))
    assert rows["Task success"].rate == pytest.approx(5 / 6)
    assert rows["Task success"].per_seed == [3, 2]  # in the seeds' order, so one seed can be compared on its own
    assert rows["Best adaptation"].scenarios == 4 and rows["Best adaptation"].rate == pytest.approx(7 / 8)
    assert rows["Same-class item available"].mean == pytest.approx(1.5)
    assert rows["Completion infeasible"].rate == 1.0 and rows["Same item available"].rate == 1.0
    assert tables.seeds == [0, 1]


def test_table2_by_hand():
    tables = team_tables(_outcomes(), LEARNERS)
    t2 = tables.table2
    successful = 5
    assert t2["cuboat"]["monitoring"] == pytest.approx(2 / successful)
    assert t2["diablo"]["monitoring"] == pytest.approx(3 / successful)
    assert t2["single_arm"]["picking"] == pytest.approx(3 / successful)
    assert t2["pepper"]["delivery"] == pytest.approx(2 / successful)  # its own picks
    assert t2["pepper"]["delivery_handover"] == pytest.approx(2 / successful)  # handed over by Single-Arm
    assert t2["diablo"]["delivery_handover"] == pytest.approx(1 / successful) and t2["diablo"]["delivery"] is None
    assert t2["cuboat"]["picking"] is None and t2["pepper"]["feasible"] == 1.0
    assert tables.every_learner_used and tables.feasible_assignment_rate == 1.0
    # Of the 26 assignments (Diablo's 8), one delivery (seed 1's scenario 2) lay within Diablo's capabilities and its
    # motion missed.
    assert t2["diablo"]["executed"] == pytest.approx(7 / 8)
    assert tables.executed_assignment_rate == pytest.approx(25 / 26)


def test_steps_by_phase_by_hand():
    def scenario(k, situation, *results):
        phases = ("monitoring", "picking", "delivery")
        steps = tuple(StepOutcome(p, r) for p, r in zip(phases, results, strict=True))
        return ScenarioOutcome(k, 0, situation, False, False, (), steps)

    outcomes = [
        scenario(0, "same_item", "imitated", "other_task", "inactive"),
        scenario(1, "same_class", "imitated", "imitated", "no_task"),
        scenario(2, "infeasible", "no_task", "no_task", "no_task"),  # not counted: no right answer to imitate
    ]
    steps = team_tables(outcomes, LEARNERS).steps
    assert list(steps) == ["monitoring", "picking", "delivery"]
    assert steps["monitoring"] == {"steps": 2, "imitated": 1.0, "other_task": 0.0, "no_task": 0.0, "inactive": 0.0}
    assert steps["picking"]["imitated"] == 0.5 and steps["picking"]["other_task"] == 0.5
    assert steps["delivery"]["inactive"] == 0.5 and steps["delivery"]["no_task"] == 0.5
    with pytest.raises(IailError, match="step result"):
        StepOutcome("picking", "maybe")


def test_a_step_counts_as_imitated_when_imitation_would_accept_it():
    cup = {"instance": "red_cup", "class": "cup"}
    other_cup = {"instance": "blue_cup", "class": "cup"}
    tape = {"instance": "black_tape", "class": "tape"}
    pick = Intent.from_dict({"phase": "picking", "place": "I1", "item": cup})
    assert step_result(pick, None) == "inactive"
    assert step_result(pick, Intent.from_dict({"phase": "none"})) == "no_task"
    assert step_result(pick, Intent.from_dict({"phase": "picking", "place": "I2", "item": other_cup})) == "imitated"
    assert step_result(pick, Intent.from_dict({"phase": "picking", "place": "I1", "item": tape})) == "other_task"
    monitor = Intent.from_dict({"phase": "monitoring", "place": "M1"})
    assert step_result(monitor, Intent.from_dict({"phase": "monitoring", "place": "M2"})) == "other_task"


def test_infeasible_assignments_are_counted():
    outs = [_handover(0, 0, "same_class", False, False, "cuboat")]
    tables = team_tables(outs, LEARNERS)
    assert tables.table2["cuboat"]["feasible"] == pytest.approx(0.5)  # its handover step was fine, delivery not
    assert tables.feasible_assignment_rate == pytest.approx(4 / 5)
    assert tables.executed_assignment_rate == pytest.approx(4 / 5)


def test_an_assignment_is_feasible_when_the_robot_could_do_the_step_where_it_stood():
    """The paper's feasible assignment: the demonstrated step within the chosen robot's repertoire in the world it
    was imitated from, at imitation's level (the place; the item's class)."""
    world = load_world("team")
    scenario = next(s for s in sample_scenarios(world, 30, 0) if s.category == "same_item")
    chain = learner_chain(world, scenario)
    pick = next(step for step in chain if step.phase == "picking")
    ws, picker = pick.before, pick.robot
    assert within_capabilities(world, picker, ws, pick.intent)
    # The same class anywhere it can reach is what imitation accepts; a class it cannot reach there is not.
    places = {p for task in world.entry(picker).tasks if task.phase == "picking" for p in task.places}
    reachable = {world.catalogue.get(it.instance).item_class for p in places for it in ws.items_at(p)}
    other = next(c for c in sorted(world.catalogue.classes) if c not in reachable)
    elsewhere = Intent.from_dict({**pick.intent.to_dict(), "item": {"instance": f"some_{other}", "class": other}})
    assert not within_capabilities(world, picker, ws, elsewhere)
    # A boat cannot pick; a delivery asks for something carried.
    assert not within_capabilities(world, "cuboat", ws, pick.intent)
    delivery = next(step for step in chain if step.phase == "delivery")
    assert within_capabilities(world, delivery.robot, delivery.before, delivery.intent)
    assert not within_capabilities(world, delivery.robot, ws, delivery.intent)  # before the pick: empty-handed
    monitoring = Intent(phase="monitoring", place=scenario.user_location)
    assert within_capabilities(world, chain[0].robot, learner_start(world, scenario), monitoring)
    assert not within_capabilities(world, "single_arm", learner_start(world, scenario), monitoring)
    with pytest.raises(IailError, match="situation"):
        ScenarioOutcome(0, 0, "maybe", True, True)


def test_reduced_team_protocol_and_latent_set():
    world = load_world("team")
    gens, encs, annotation = untrained_models(world)
    imitator = Imitator(gens, encs, annotation.encode, "unknown", Thresholds(valid=-2.0, aligned=1.1))
    outcomes = run_team_protocol(world, {0: imitator, 1: imitator}, scenarios=2, candidates=16)
    assert len(outcomes) == 4 and {o.seed for o in outcomes} == {0, 1}
    # The same imitator under two seeds sees the same scenarios and demonstrations.
    assert [o.situation for o in outcomes[::2]] == [o.situation for o in outcomes[1::2]]
    assert all(a.robot in LEARNERS for o in outcomes for a in o.assignments)
    # Every demonstrated step (the team world's five) has a result, acted on or not.
    assert all(len(o.steps) == 5 for o in outcomes)
    assert [s.phase for s in outcomes[0].steps][0] == "monitoring"
    latent = held_out_latent_set(
        world, lambda r, s, a: encs[r].encode(s, a), ["pepper", "single_arm"], per_task=2, max_draws=12
    )
    assert latent.embeddings.shape[1] == 16 and set(latent.robots) <= {"pepper", "single_arm"}
    counts = {}
    for robot, intent in zip(latent.robots, latent.intents, strict=True):
        key = (robot, task_key(intent, "item"))
        counts[key] = counts.get(key, 0) + 1
    assert all(intent.is_task for intent in latent.intents) and max(counts.values()) <= 2


def test_held_out_latent_set_covers_every_line_of_a_repertoire():
    """A robot's held-out set holds each phase at each of its places: Pepper's deliveries to D1 and D2 once filled
    its set before its first pick came up."""
    world = load_world("team")
    _, encs, _ = untrained_models(world)
    latent = held_out_latent_set(world, lambda r, s, a: encs[r].encode(s, a), ["pepper", "diablo"])
    covered = {(r, i.phase, i.place) for r, i in zip(latent.robots, latent.intents, strict=True)}
    assert covered == {
        ("pepper", "picking", "I1"), ("pepper", "delivery", "D1"), ("pepper", "delivery", "D2"),
        *(("diablo", "monitoring", m) for m in ("M1", "M2", "M3", "M4")),
        ("diablo", "prepare_handover", None), ("diablo", "delivery", "D1"), ("diablo", "delivery", "D2"),
    }  # fmt: skip


def test_each_step_on_its_own_follows_the_learners_chain():
    world = load_world("team")
    gens, encs, annotation = untrained_models(world)
    # Thresholds every candidate passes: each counted step is acted on, so its result comes from an execution.
    imitator = Imitator(gens, encs, annotation.encode, "unknown", Thresholds(valid=-10.0, aligned=0.0))
    alone = run_team_step_protocol(world, {0: imitator}, scenarios=4, candidates=8)
    chains = [learner_chain(world, s) for s in sample_scenarios(world, 4, 0)]
    chains = [c for c in chains if c]
    # One row per feasible scenario; a demonstrated step is counted where the learners' chain has that phase.
    assert [tuple(step.phase for step in row) for row in alone] == [
        tuple(p for p in ("monitoring", "picking", "prepare_handover", "complete_handover", "delivery")
              if p in {c.phase for c in chain})
        for chain in chains
    ]  # fmt: skip
    assert all(step.result in STEP_RESULTS and step.result != "inactive" for row in alone for step in row)
    assert run_team_step_protocol(world, {0: imitator}, scenarios=4, candidates=8) == alone  # seeded
    table = step_table(alone, order=("delivery", "monitoring"))
    assert list(table)[:2] == ["delivery", "monitoring"]  # the order asked for, then the rest as met
    assert step_table([], order=("delivery",)) == {}  # a phase with no steps has no row
    assert sum(row["steps"] for row in table.values()) == sum(len(row) for row in alone)
    assert all(sum(row[r] for r in STEP_RESULTS) == pytest.approx(1.0) for row in table.values())
    # Each step also imitated from its intent's label as an instruction: agreeing means the same robot and intent,
    # so the same result; the table and the overall share are counted from the steps.
    steps = [step for row in alone for step in row]
    assert all(step.instruction in STEP_RESULTS and isinstance(step.agrees, bool) for step in steps)
    assert all(step.instruction == step.result for step in steps if step.agrees)
    assert instruction_agreement(alone) == pytest.approx(sum(step.agrees for step in steps) / len(steps))
    # ...and over the steps the demonstration imitated only (two failures alike do not count there).
    good = [step for step in steps if step.result == "imitated"]
    expected = sum(step.agrees for step in good) / len(good) if good else None
    assert instruction_agreement(alone, imitated_only=True) == (pytest.approx(expected) if good else None)
    for phase, row in table.items():
        mine = [step for step in steps if step.phase == phase]
        assert row["instruction_agrees"] == pytest.approx(sum(step.agrees for step in mine) / len(mine))
    # ...and over the scenarios: one agrees only when every one of its steps does.
    whole = sum(all(step.agrees for step in row) for row in alone) / len(alone)
    assert instruction_agreement_by_scenario(alone) == pytest.approx(whole)
    assert instruction_agreement_by_scenario(alone) <= instruction_agreement(alone)
    disagreeing = replace(alone[0][0], agrees=False)
    one_off = [(disagreeing, *alone[0][1:]), *alone[1:]]
    assert instruction_agreement_by_scenario(one_off) == pytest.approx((whole * len(alone) - all(
        step.agrees for step in alone[0])) / len(alone))  # fmt: skip
    # Every step's demonstration was read, and the table's share is counted from the steps.
    assert all(isinstance(step.read_right, bool) for step in steps)
    for phase, row in table.items():
        mine = [step for step in steps if step.phase == phase]
        assert row["read_right"] == pytest.approx(sum(step.read_right for step in mine) / len(mine))
    # Every step's best candidates were executed too. The chosen one is its robot's first and runs with the same
    # noise, so an imitated step always has one there; the table's share is counted from the steps.
    assert all(isinstance(step.ranked_imitates, bool) for step in steps)
    assert all(step.ranked_imitates for step in steps if step.result == "imitated")
    # ...and it sees what the choice missed: with these seeded untrained models one monitoring step's chosen motion
    # did nothing while another of the best candidates monitored.
    assert any(step.ranked_imitates and step.result != "imitated" for step in steps)
    for phase, row in table.items():
        mine = [step for step in steps if step.phase == phase]
        assert row["ranked_imitates"] == pytest.approx(sum(step.ranked_imitates for step in mine) / len(mine))
    # Every step's ceiling: the chain robot's own expert motion, replayed with the step's noise. Without
    # actuator noise the experts' plans achieve every step of a chain they found; the untrained models do not.
    assert all(isinstance(step.expert_plan, bool) for step in steps)
    for phase, row in table.items():
        mine = [step for step in steps if step.phase == phase]
        assert row["expert_plan"] == pytest.approx(sum(step.expert_plan for step in mine) / len(mine))
    quiet = run_team_step_protocol(world.with_noise(actuator=0.0), {0: imitator}, 4, candidates=8, instructions=False)
    assert all(step.expert_plan for row in quiet for step in row)
    assert not all(step.result == "imitated" for row in quiet for step in row)
    plain = run_team_step_protocol(world, {0: imitator}, scenarios=4, candidates=8, instructions=False)
    assert [[(s.phase, s.result) for s in row] for row in plain] == [
        [(s.phase, s.result) for s in row] for row in alone
    ]
    assert instruction_agreement(plain) is None and "instruction_agrees" not in step_table(plain)["monitoring"]
    assert instruction_agreement_by_scenario(plain) is None


def test_ablations_change_one_thing_each_against_the_reference():
    world = load_world("team")
    gens, encs, annotation = untrained_models(world)
    # "stored" thresholds let every candidate pass; the paper's fixed pair is far stricter for untrained encoders.
    stored = Thresholds(valid=-10.0, aligned=0.0)
    calls = []

    start = learner_start(world, sample_scenarios(world, 1, 0)[0])
    intents = [i for r in world.file.teams["learner"] for i, _ in world.intents_in(r, start)]

    def build(seed, ref, mode, rules):
        calls.append((seed, ref, mode, rules.consensus, rules.intent_check, rules.min_passing, rules.allocation))
        thresholds = stored if mode == "stored" else Thresholds()  # the paper's default pair
        imitator = Imitator(
            gens, encs, annotation.encode, "unknown", thresholds, consensus=rules.consensus,
            min_passing=rules.min_passing, allocation=rules.allocation,
        )  # fmt: skip
        imitator.intent_check = IntentCheck(intents, annotation.encode) if rules.intent_check else None
        return imitator

    def ablations(rules=PAPERS, checkable=True, paper_loss=(), noise=(), scenarios=1):
        variants = team_ablation_variants(world, ["ours"], rules, checkable, paper_loss, noise)
        return run_team_ablations(world, build, variants, [0], scenarios=scenarios, candidates=8)

    rows = first = ablations(paper_loss=["paper"], noise=(0.0,), scenarios=2)
    names = [r.name for r in rows]
    assert names == [
        "reference",
        "fixed thresholds",
        "pair-calibrated thresholds",
        "consensus of 4",
        "intent check",
        "paper loss",
        "open-loop driver",
        "noise x0",
    ]
    assert calls == [
        (0, "ours", "stored", 1, False, 1, BEST_V),
        (0, "ours", "fixed", 1, False, 1, BEST_V),
        (0, "ours", "pairs", 1, False, 1, BEST_V),
        (0, "ours", "stored", 4, False, 1, BEST_V),
        (0, "ours", "stored", 1, True, 1, BEST_V),
        (0, "paper", "stored", 1, False, 1, BEST_V),
        (0, "ours", "stored", 1, False, 1, BEST_V),
        (0, "ours", "stored", 1, False, 1, BEST_V),
    ]
    # A reference that executes a consensus gets the paper's argmax as the other choice; one that checks intents,
    # a row without the check; one that asks for a minimum of passing candidates, a row without it; one that gives a
    # step to the learner with the most passing candidates, a row with the paper's best V; bundles that cannot
    # check, no row for it.
    calls.clear()
    rows = ablations(DecisionRules(consensus=8, intent_check=True, min_passing=3, allocation=MOST_PASSING))
    names = [r.name for r in rows]
    assert names[-5:-1] == ["argmax", "no intent check", "no minimum of passing candidates", "best V over all learners"]
    assert [c[3:] for c in calls[-5:-1]] == [
        (1, True, 3, MOST_PASSING), (8, False, 3, MOST_PASSING), (8, True, 1, MOST_PASSING), (8, True, 3, BEST_V)
    ]  # fmt: skip
    assert [c[3:] for c in calls[:-5]] == [(8, True, 3, MOST_PASSING)] * 3
    assert "mean of the best 8" in rows[0].changes and "with the intent check" in rows[0].changes
    assert "at least 3 passing candidates" in rows[0].changes and "the most passing candidates" in rows[0].changes
    calls.clear()
    rows = ablations(checkable=False)
    assert [r.name for r in rows] == [
        "reference", "fixed thresholds", "pair-calibrated thresholds", "consensus of 4", "open-loop driver"
    ]  # fmt: skip
    # The reference row is exactly the team protocol's Tables 1-2 for the same scenarios (the first run's two).
    ours = {0: build(0, "ours", "stored", PAPERS)}
    reference = team_tables(run_team_protocol(world, ours, scenarios=2, candidates=8), LEARNERS)
    table1 = {r.name: r for r in reference.table1}
    assert first[0].task_success == table1["Task success"].rate
    assert first[0].best_adaptation == table1["Best adaptation"].rate
    assert first[0].feasible_assignments == reference.feasible_assignment_rate
    assert all(0.0 <= r.task_success <= 1.0 and 0.0 <= r.best_adaptation <= 1.0 for r in rows)


def test_a_reference_preferring_the_item_itself_gets_a_row_without_it():
    rules = DecisionRules(consensus=16, intent_check=True, min_passing=8, allocation=MOST_PASSING, exact_first=True)
    variants = {v.name: v for v in team_ablation_variants(load_world("team"), ["ours"], rules, True, (), ())}
    assert "preferring candidates that pick the demonstrated item itself" in variants["reference"].changes
    assert variants["no exact first"].rules == replace(rules, exact_first=False)
    # Without the intent check there is nothing to refine: that row drops both.
    assert variants["no intent check"].rules == replace(rules, intent_check=False, exact_first=False)
    assert all(v.rules.exact_first for name, v in variants.items() if name not in ("no exact first", "no intent check"))


def test_a_reference_with_the_chain_check_gets_a_row_without_it():
    rules = DecisionRules(16, True, 8, MOST_PASSING, exact_first=True, chain_check=True)
    variants = {v.name: v for v in team_ablation_variants(load_world("team"), ["ours"], rules, True, (), ())}
    assert "carry it on to the delivery" in variants["reference"].changes
    assert variants["no chain check"].rules == replace(rules, chain_check=False)
    # It reads the demonstration through the intent check: the row without that drops it too.
    assert not variants["no intent check"].rules.chain_check
    assert all(v.rules.chain_check for name, v in variants.items() if name not in ("no chain check", "no intent check"))


def test_a_reference_with_a_pick_consensus_gets_a_row_with_one_consensus_everywhere():
    rules = DecisionRules(16, True, 8, MOST_PASSING, exact_first=True, chain_check=True, pick_consensus=4)
    variants = {v.name: v for v in team_ablation_variants(load_world("team"), ["ours"], rules, True, (), ())}
    assert variants["reference"].changes.endswith("at a pick the mean of 4")
    assert variants["one consensus at every step"].rules == replace(rules, pick_consensus=None)
    assert "the same consensus of 16 at a pick" in variants["one consensus at every step"].changes
    # The paper's argmax and Eq. 8 rows are the paper's at picks too.
    assert variants["argmax"].rules.pick_consensus is None and variants["no intent check"].rules.pick_consensus is None
    others = ("one consensus at every step", "argmax", "no intent check")
    assert all(v.rules.pick_consensus == 4 for name, v in variants.items() if name not in others)
