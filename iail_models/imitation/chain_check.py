"""An optional rule at a demonstrated pick, in team-to-team imitation: give the pick only to a learner from which the
demonstrated task can still reach its delivery.

Why: Eq. 11 allocates each step on its own. Where Diablo, the only learner that takes an item from an arm, is not in
the team, Single-Arm still has the most passing candidates for the demonstrated pick (about 1,600 against Pepper's
600 in the large quickstart's world seed 0, scenario s001): it picks, nobody can take the item from it, and the task
is lost although Pepper could have picked an item of the class and delivered it itself. Where no learner can carry a
pick on (s017: no item Pepper reaches), Single-Arm's pick is the only thing the team does, and best adaptation asks
for the team to stay inactive. Both happened under every training seed.

What each learner can do is what its data shows it doing: the phases of its held-out episodes, stored with the
bundle at calibration (`ROBOT_PHASES`), as the intent check's intents are. What the demonstration asks for later
is what its later steps read as (`IntentCheck`), so the rule needs the intent check. A picker can carry its pick on
when the demonstration shows no delivery after it, when it delivers itself, or when the demonstration shows the
handover, the picker completes handovers, and another learner in the team both prepares a handover (takes the item)
and delivers. A learner the bundle knows no phases of is not held back: nothing says it cannot.

It is not the paper's and it is off unless asked for (`--chain-check`); the ablations' row without it is Eq. 11 as
the rest of the rules have it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from iail_models.imitation.imitator import ImitationError
from iail_models.imitation.intent_check import known_intents

ROBOT_PHASES = "robot_phases"  # the bundle's extra field: {robot: the task phases of its calibration episodes}
DELIVERY = "delivery"
TAKES, GIVES = "prepare_handover", "complete_handover"  # the receiver moves to take it; the giver puts it over


def robot_phases(datasets: Iterable[tuple[str, Iterable[dict]]]) -> dict[str, list[str]]:
    """{robot: its sorted task phases} from (robot, episodes' metadata) pairs: what `ChainCheck` reads."""
    out: dict[str, set[str]] = {}
    for robot, metadata in datasets:
        out.setdefault(robot, set()).update(intent["phase"] for intent in known_intents(metadata))
    return {robot: sorted(phases) for robot, phases in sorted(out.items())}


@dataclass(frozen=True)
class ChainCheck:
    """Each robot's phases, and which learners may take a pick given what the demonstration shows after it."""

    phases: Mapping[str, frozenset[str]]

    def can_carry_on(self, picker: str, team: Sequence[str], later: Iterable[str]) -> bool:
        """Whether the demonstrated task can go on from `picker`'s pick to its delivery, in `team`, where the
        demonstration's later steps read as the phases `later`."""
        later = set(later)
        if DELIVERY not in later or picker not in self.phases:
            return True
        mine = self.phases[picker]
        if DELIVERY in mine:
            return True
        if not {TAKES, GIVES} <= later or GIVES not in mine:
            return False
        return any(
            other != picker and (other not in self.phases or {TAKES, DELIVERY} <= self.phases[other]) for other in team
        )

    def pickers(self, team: Sequence[str], later: Iterable[str]) -> list[str]:
        """The learners of `team` that may take the pick, in `team`'s order."""
        later = list(later)
        return [robot for robot in team if self.can_carry_on(robot, team, later)]

    def to_dict(self) -> dict[str, list[str]]:
        return {robot: sorted(phases) for robot, phases in sorted(self.phases.items())}

    @classmethod
    def from_dict(cls, data: Mapping[str, Iterable[str]]) -> ChainCheck:
        return cls({robot: frozenset(phases) for robot, phases in data.items()})

    @classmethod
    def from_bundle(cls, bundle) -> ChainCheck:
        """The check on the phases stored with `bundle` at calibration; one line saying how to get them if none."""
        stored = bundle.extra.get(ROBOT_PHASES)
        if not stored:
            raise ImitationError(
                "the chain check needs each robot's phases from the bundle's calibration data, and this bundle has "
                "none: calibrate it again (`iail calibrate --model REF --heldout DATASET ...`)"
            )
        return cls.from_dict(stored)
