"""The paper's numbers are internally consistent and name our robots and tasks."""

from __future__ import annotations

import math

import pytest
from scipy import stats

from iail_data.robot_spec import list_robot_specs
from iail_models.evaluation import paper_numbers as pn


def test_pairs_are_ours_and_highlights_as_the_paper_says():
    robots = {s.name for s in list_robot_specs()}
    assert set(pn.MONITOR_ROBOTS + pn.PICKING_ROBOTS + pn.TEAM_DEMONSTRATORS + pn.TEAM_LEARNERS) <= robots
    assert len(set(pn.MONITOR_PAIRS)) == 16 and len(set(pn.PICKING_PAIRS)) == 9
    mismatch, capability = set(pn.DISTRIBUTION_MISMATCH_PAIRS), set(pn.CAPABILITY_MISMATCH_PAIRS)
    assert len(mismatch) == 8 and mismatch <= set(pn.MONITOR_PAIRS)
    assert len(capability) == 4 and capability <= set(pn.MONITOR_PAIRS)
    # "Carter as demonstrator and Drone as learner succeeded ... but failed in the reverse": drone -> carter is one.
    assert pn.Pair("monitor_drone", "monitor_carter") in pn.CAPABILITY_MISMATCH_PAIRS
    assert pn.Pair("monitor_carter", "monitor_drone") not in pn.CAPABILITY_MISMATCH_PAIRS
    assert pn.Pair("monitor_drone", "monitor_carter").label() == "Drone → Carter"


def test_table1_rates_follow_from_the_means():
    for row in pn.TABLE1:
        assert row.mean / row.scenarios == pytest.approx(row.rate, abs=0.006), row.name
    by = {r.name: r for r in pn.TABLE1}
    assert by["Same item available"].scenarios + by["Same-class item available"].scenarios == 24
    assert by["Best adaptation"].scenarios == pn.TEAM_SCENARIOS


@pytest.mark.parametrize("avg", pn.SIM_AVERAGES, ids=lambda a: f"{a.world}-{a.baseline}")
def test_average_cis_follow_from_sd(avg):
    k = len(avg.pairs)
    half = stats.t.ppf(0.975, k - 1) * avg.sd / math.sqrt(k)
    if avg.note:  # the paper's printed SD 0.63 does not fit its CI; ~0.063 does
        half = stats.t.ppf(0.975, k - 1) * avg.sd / 10 / math.sqrt(k)
    assert avg.ci[0] == pytest.approx(avg.mean - half, abs=0.011)
    assert avg.ci[1] == pytest.approx(avg.mean + half, abs=0.011)
    assert avg.value_range[0] <= avg.mean <= avg.value_range[1]


def test_latent_tables_cover_the_tasks():
    assert set(pn.TABLE4) == {f"monitoring:M{i}" for i in range(1, 5)} | {
        "prepare_handover",
        "complete_handover",
        "delivery:D1",
        "delivery:D2",
    }
    assert set(pn.TABLE5) == {"wood_block", "cup", "glue_gun", "tape", "paint"}
    assert pn.paper_average("picking", "density").mean == 1.11
