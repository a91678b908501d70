"""What a demonstration was read as: the intent whose labels lie nearest the demonstration's embedding.

Imitation never decodes a demonstration to text (Eqs. 6-10 compare embeddings directly), but when it goes wrong the
first question is which half lost it: the demonstrator's motion encoder, which may have put a Dual-Arm picking a wood
block next to "pick up a paint can", or the learners' side, which may have offered no candidate for a demonstration
read right. In a world, the demonstration's embedding is compared with every label (all detail levels, as
`LabelGenerator.levels` writes them) of the intents the demonstrator could have meant, and it is read as the intent
of the nearest label (`read_demonstration`). Without one (a recorded episode of a real robot), the nearest texts of
the bundle's training vocabulary say the same in words (`nearest_labels`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch

from iail_data.annotation.labels import LabelGenerator
from iail_data.intent import Intent
from iail_models.imitation.calibration import acceptance_key


@dataclass(frozen=True)
class Reading:
    """The intent a demonstration is nearest, through which label, how near, and how far ahead of the runner-up."""

    intent: Intent
    label: str
    cosine: float
    margin: float  # cosine minus the nearest label of any other intent (inf when there is no other)

    def names(self, intent: Intent) -> bool:
        """Read as what imitation would accept of `intent` (the place; the item's class)."""
        return acceptance_key(self.intent) == acceptance_key(intent)


def read_demonstration(
    embedding: torch.Tensor,
    intents: Sequence[Intent],
    encode_texts: Callable[[Sequence[str]], torch.Tensor],
    labels: LabelGenerator,
) -> Reading:
    """The intent among `intents` whose nearest label is nearest `embedding` (D,), a unit vector of the space."""
    if not intents:
        raise ValueError("read_demonstration: no intents to read the demonstration as")
    texts: list[str] = []
    owner: list[int] = []
    for k, intent in enumerate(intents):
        for text in labels.levels(intent):
            texts.append(text)
            owner.append(k)
    with torch.no_grad():
        cos = (encode_texts(texts).float() @ embedding.float()).tolist()
    best_per_intent: dict[int, tuple[float, str]] = {}
    for k, c, text in zip(owner, cos, texts, strict=True):
        if k not in best_per_intent or c > best_per_intent[k][0]:
            best_per_intent[k] = (c, text)
    ranked = sorted(best_per_intent.items(), key=lambda kv: -kv[1][0])
    k, (c, text) = ranked[0]
    margin = c - ranked[1][1][0] if len(ranked) > 1 else float("inf")
    return Reading(intents[k], text, float(c), float(margin))


def nearest_labels(
    embedding: torch.Tensor, texts: Sequence[str], encode_texts: Callable[[Sequence[str]], torch.Tensor], top: int = 3
) -> list[tuple[str, float]]:
    """The `top` texts of `texts` nearest `embedding` (D,), nearest first, with their cosines."""
    if not texts:
        return []
    with torch.no_grad():
        cos = encode_texts(list(texts)).float() @ embedding.float()
    best = torch.argsort(cos, descending=True)[:top].tolist()
    return [(texts[i], float(cos[i])) for i in best]
