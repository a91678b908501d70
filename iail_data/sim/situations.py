"""The paper's Fig. 3D situations as team-world scenarios: the same item available, only a same-class item that
only Pepper can reach, no item of the class at all, and Cuboat removed from the team.

They ship as an ordinary scenario file (`datasets/worlds/team-situations.json`), so `iail imitate --world team
--scenario datasets/worlds/team-situations.json:N` rolls any of them out; `build_situations` is how that file was
made and what the tests check it against.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from iail_data.sim.scenarios import (
    INFEASIBLE,
    SAME_CLASS,
    SAME_ITEM,
    Scenario,
    ScenarioError,
    categorise,
    load_scenarios,
)
from iail_data.sim.team_world import TeamWorld
from iail_data.sim.world_file import worlds_dir

SITUATIONS_FILE = "team-situations.json"
# The drawer the demonstrating Dual-Arm picks from holds all six of its items in every situation.
_DRAWER = ["yellow_tape", "red_wood_block", "white_paper_cup", "yellow_glue_gun", "red_paint_can", "blue_wood_block"]
_NO_CUP_I1 = ["black_tape", "natural_wood_block", "white_paint_can"]
_NO_CUP_I2 = ["silver_duct_tape", "red_wood_block", "blue_glue_gun"]


@dataclass(frozen=True)
class Situation:
    """One Fig. 3D situation: its scenario's fields (everything but the seed) and the category it must have."""

    id: str
    paper: str  # what Fig. 3D shows happening
    category: str
    user_location: str
    demo_item: str
    destination: str
    items: dict[str, list[str]]
    removed: str | None = None


SITUATIONS = (
    Situation(
        "same-item",
        "the exact item is available: the team delivers it (Single-Arm picks, Diablo carries)",
        SAME_ITEM,
        "M1",
        "white_paper_cup",
        "D2",
        {"I1": _NO_CUP_I1, "I2": ["white_paper_cup", "red_wood_block", "blue_glue_gun"], "I3": _DRAWER},
    ),
    Situation(
        "pepper-substitute",
        "the exact item is gone and the only cup is on Pepper's table: Pepper picks and delivers it",
        SAME_CLASS,
        "M2",
        "white_paper_cup",
        "D1",
        {"I1": ["red_plastic_cup", "black_tape", "natural_wood_block"], "I2": _NO_CUP_I2, "I3": _DRAWER},
    ),
    Situation(
        "no-item-of-class",
        "no cup anywhere the learners can reach: every learner stays inactive from the picking step on",
        INFEASIBLE,
        "M1",
        "white_paper_cup",
        "D2",
        {"I1": _NO_CUP_I1, "I2": _NO_CUP_I2, "I3": _DRAWER},
    ),
    Situation(
        "cuboat-removed",
        "Cuboat is not in the team: another robot (Diablo) monitors the user at Cuboat's place",
        SAME_ITEM,
        "M1",
        "white_paper_cup",
        "D2",
        {"I1": _NO_CUP_I1, "I2": ["white_paper_cup", "red_wood_block", "blue_glue_gun"], "I3": _DRAWER},
        removed="cuboat",
    ),
)

_SEEDS_TRIED = 50


def build_situations(world: TeamWorld) -> list[Scenario]:
    """Each situation as a scenario with the first start-pose seed whose learner experts give it its category:
    whether a chain is feasible depends on where the robots start, not only on the items."""
    out = []
    for situation in SITUATIONS:
        for seed in range(_SEEDS_TRIED):
            scenario = categorise(
                world,
                Scenario(
                    id=situation.id,
                    seed=seed,
                    user_location=situation.user_location,
                    demo_item=situation.demo_item,
                    destination=situation.destination,
                    items={k: list(v) for k, v in situation.items.items()},
                    removed=situation.removed,
                ),
            )
            if scenario.category == situation.category:
                out.append(scenario)
                break
        else:
            raise ValueError(f"situation {situation.id}: no start seed below {_SEEDS_TRIED} is {situation.category}")
    return out


def situations_path() -> Path:
    return worlds_dir() / SITUATIONS_FILE


def load_situations(path: Path | str | None = None) -> list[Scenario]:
    """The shipped situations' scenarios (or a file of the same form), in SITUATIONS order."""
    scenarios = load_scenarios(path or situations_path())
    known = {s.id for s in SITUATIONS}
    unknown = [s.id for s in scenarios if s.id not in known]
    if unknown:
        raise ScenarioError(f"{path or situations_path()}: scenario {unknown[0]!r} is not a Fig. 3D situation")
    return scenarios


def situation(scenario_id: str) -> Situation:
    return next(s for s in SITUATIONS if s.id == scenario_id)
