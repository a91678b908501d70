"""The rules by which the imitator turns one step's scored candidates into a decision, beyond the paper's Eqs. 8-11:
seven options, each the paper's by default. They travel together, as one value, from the commands and the
quickstart's presets through the evaluation and the ablations down to `build_imitator`, so that a new rule is added
in one place and every caller carries it."""

from __future__ import annotations

from dataclasses import dataclass

from iail_data.errors import IailError
from iail_models.imitation.association import BEST_V, MOST_PASSING, check_allocation, check_min_passing
from iail_models.imitation.consensus import PAPER, check_consensus


@dataclass(frozen=True)
class DecisionRules:
    """Checked on construction; an error names the command-line option that sets the field."""

    consensus: int = PAPER  # the chosen robot executes the mean of M of its best passing candidates (`consensus`)
    intent_check: bool = False  # pass only candidates read as the demonstration (`intent_check`; calibrated bundles)
    min_passing: int = 1  # a learner takes part only with at least this many passing candidates (`check_min_passing`)
    allocation: str = BEST_V  # how Eq. 11 gives a step to one learner (`association.ALLOCATIONS`)
    # Prefer the passing candidates read as picking the demonstrated item itself over those of its class
    # (`association.decide_exact_first`); refines the intent check, so it needs one.
    exact_first: bool = False
    # In team-to-team imitation, give a demonstrated pick only to a learner that can carry it on to the delivery the
    # demonstration shows later (`chain_check`); it reads the later steps through the intent check, so it needs one.
    chain_check: bool = False
    # At a step whose demonstration the intent check reads as a pick, the chosen robot executes the mean of this many
    # of its best passing candidates instead of `consensus` (`consensus`: a mean of many blurs where a hand closes);
    # None: the same consensus at every step.
    pick_consensus: int | None = None

    def __post_init__(self) -> None:
        check_consensus(self.consensus, "--consensus")
        if self.pick_consensus is not None:
            check_consensus(self.pick_consensus, "--pick-consensus")
            if not self.intent_check:
                raise IailError("--pick-consensus tells a pick by the intent check's reading: add --intent-check")
        check_min_passing(self.min_passing, "--min-passing")
        check_allocation(self.allocation, "--allocation")
        if self.exact_first and not self.intent_check:
            raise IailError("--exact-first refines the intent check: add --intent-check")
        if self.chain_check and not self.intent_check:
            raise IailError("--chain-check reads the demonstration through the intent check: add --intent-check")

    def options(self) -> list[str]:
        """The command-line options that ask for these rules, for a reproduce command: the consensus always (it says
        what is executed), each other rule where it is not the paper's."""
        args = ["--consensus", str(self.consensus)]
        args += ["--intent-check"] if self.intent_check else []
        args += ["--min-passing", str(self.min_passing)] if self.min_passing > 1 else []
        args += ["--allocation", self.allocation] if self.allocation != BEST_V else []
        args += ["--exact-first"] if self.exact_first else []
        args += ["--chain-check"] if self.chain_check else []
        return args + ([] if self.pick_consensus is None else ["--pick-consensus", str(self.pick_consensus)])

    def describe(self) -> str:
        """In words, as the ablations' reference row names its setting: what the chosen robot executes, then each
        rule that is not the paper's."""
        executes = (
            "the best candidate" if self.consensus == PAPER else f"the mean of the best {self.consensus} candidates"
        )
        words = "executing " + executes
        words += ", with the intent check" if self.intent_check else ""
        if self.min_passing > 1:
            words += f", each robot taking part only with at least {self.min_passing} passing candidates"
        if self.allocation == MOST_PASSING:
            words += ", each step going to the robot with the most passing candidates"
        if self.exact_first:
            words += ", preferring candidates that pick the demonstrated item itself"
        if self.chain_check:
            words += ", a pick only for a robot that can carry it on to the delivery"
        if self.pick_consensus is not None:
            at_picks = "its best candidate" if self.pick_consensus == PAPER else f"the mean of {self.pick_consensus}"
            words += f", at a pick {at_picks}"
        return words


PAPERS = DecisionRules()  # Eqs. 8-11 as the paper states them
