"""The text instruction equivalent to a demonstrated step: what a user would say to ask the learner team for what
imitation accepts of the demonstrated intent (`acceptance_key`), and nothing more.

The demonstrated intent's most detailed label names the demonstrator's own world ("pick up the red wood block from
the drawer"): the instance's colour and material and the place it was picked from, which the learner team's world may
not have. Imitation accepts any item of the class for a pick, so the equivalent instruction is "pick up a wood block";
for a delivery, the place (and the class of the carried item: "deliver a cup to D2", the paper's and issue 8's own
example); for monitoring, the place.

Where imitation prefers the demonstrated item itself (`DecisionRules.exact_first`), it accepts the item first and its
class only where no learner can pick the item, so the equivalent instruction for a pick names the instance as the
learners would see it, its colour and material ("pick up a natural wood block"), still not the place it was taken
from.
"""

from __future__ import annotations

from iail_data.annotation.labels import LabelGenerator
from iail_data.intent import Intent

# Label slots (datasets/vocab/*.yaml) that name what acceptance_key keeps of each kind of intent.
_PLACE = frozenset({"place", "place_name"})
_TARGET = frozenset({"target", "target_colour", "target_class"})
_INSTANCE = frozenset({"class", "colour", "material"})


def accepted_slots(intent: Intent, item_itself: bool = False) -> frozenset[str]:
    """The label slots an instruction may name for `intent`: those of `acceptance_key`'s fields, and for a pick the
    instance's looks where imitation prefers the `item_itself` (`exact_key`)."""
    if intent.phase == "monitoring":
        return _PLACE | _TARGET
    if intent.phase == "delivery":
        return _PLACE | {"class"}
    if intent.phase == "picking" and intent.item is not None and item_itself:
        return _INSTANCE
    if intent.item is not None:
        return frozenset({"class"})
    return frozenset()


def equivalent_instruction(labels: LabelGenerator, intent: Intent, item_itself: bool = False) -> str:
    """The most detailed canonical label of `intent` that names only what imitation accepts of it (the picked
    instance's looks too where imitation prefers the `item_itself`)."""
    return labels.level_naming_only(intent, accepted_slots(intent, item_itself))
