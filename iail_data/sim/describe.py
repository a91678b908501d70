"""Plain detailed English for a structured intent: the task string an expert episode is written with."""

from __future__ import annotations

from iail_data.intent import INVALID, NO_OUTCOME, Intent

_SURFACES = {"I1": "the table at I1", "I2": "the table at I2", "I3": "the drawer at I3"}
_TARGETS = {"blue_box": "the blue box on the table", "red_box": "the red box under the table"}


def _item_phrase(intent: Intent) -> str:
    if intent.item is None:
        return ""
    a = intent.item.attributes
    words = [a.get("colour", ""), a.get("material", ""), intent.item.item_class.replace("_", " ")]
    shape = a.get("shape")
    text = "the " + " ".join(w for w in words if w)
    return f"{text} ({shape}-shaped)" if shape else text


def describe_intent(intent: Intent) -> str:
    """'pick the yellow plastic tape (roll-shaped) from the drawer at I3', 'monitor the user at M2', ..."""
    item = _item_phrase(intent)
    match intent.phase:
        case "monitoring":
            if intent.target:
                return f"monitor {_TARGETS.get(intent.target, intent.target.replace('_', ' '))}"
            return f"monitor the user at {intent.place}"
        case "picking":
            where = f" from {_SURFACES.get(intent.place, 'the ' + intent.place)}" if intent.place else " from the table"
            return f"pick {item}{where}"
        case "prepare_handover":
            return (
                f"move close to the arm holding {item} to receive it in a handover"
                if item
                else "move close to an arm to receive a handover"
            )
        case "complete_handover":
            return f"hand {item} over into the waiting transporter's basket"
        case "delivery":
            return f"deliver {item} to {intent.place}" if item else f"drive to the delivery point {intent.place}"
        case _ if intent.phase == NO_OUTCOME:
            return "do nothing in particular"
        case _ if intent.phase == INVALID:
            return "an invalid motion"
    return intent.phase.replace("_", " ")
