"""An optional check after Eq. 8: a candidate must read as the intent the demonstration reads as.

Why: V_aligned alone cannot stay inactive when the best wrong candidate of thousands is as aligned as a right one
would be. In the team world's Fig. 3D situation with no cup (large models, 4,096 candidates), Pepper's best pick of
the white paint can scored V_aligned 1.81 and Single-Arm's pick of the silver duct tape 1.75, above their cuts (1.68,
1.63) and not far below right picks of a cup (1.88-2.06). Yet read against the labels of the known intents, each of
those candidates reads as what it does ("pick up the white paint can"), not as the demonstration ("pick up the white
paper cup"). So, with an `IntentCheck`, a candidate passes only when its reading names what imitation accepts of the
demonstration's reading (`acceptance_key`: the item's class for picks and handovers, the place for monitoring and
delivery).

A reading is the acceptance key whose nearest label is nearest the embedding, over every label (all detail levels)
of the intents the check knows: the same rule as `reading.read_demonstration`, on keys, for thousands of candidates
in one matmul. The demonstration or instruction is read by the same rule. A candidate passes when its cosine to the
demonstration's key is within a margin of its nearest key's: right candidates whose motion does not show the item
(a carrier's) read as it only roughly. A pick's motion shows its item, so a pick has no margin. The intents are the
held-out episodes' that calibration saw, stored with the bundle (`KNOWN_INTENTS`), so the check knows only what the
data shows.

It is not the paper's (Eqs. 8-10 compare embeddings only) and it is off unless asked for; the candidates are still
chosen by V among those that pass.

The same rule on `exact_key`s (a pick's item instance, not its class) says which passing candidates pick the
demonstrated item itself: what `DecisionRules.exact_first` prefers. A label that several keys share ("pick up a wood
block" is a level of every wood block's labels) tells none of them apart, so it is left out: before, it counted for
whichever key came first, and every motion nearest it read as the first wood block (Dual-Arm's training picks of
the red block read as the blue one 108 times in 600; without such labels its picks name their own item 96% of the
time). Acceptance keys share no labels (none of the 183 of the large preset's intents).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

import torch

from iail_data.annotation.labels import LabelGenerator
from iail_data.annotation.vocabulary import load_vocabulary
from iail_data.intent import INTENT_METADATA_KEY, Intent
from iail_models.imitation.calibration import acceptance_key, exact_key
from iail_models.imitation.imitator import ImitationError
from iail_models.imitation.instructions import equivalent_instruction

# How much nearer another key's label may be before a candidate counts as read as that other intent. Measured at the
# team world's steps (large models, seed 0, 12 scenarios, the top 8 passing candidates per learner): candidates that
# do the demonstrated thing read as it, but Diablo's right handover preparations only by a cosine gap up to 0.12 (the
# held item's class is in its context, not its motion); wrong ones that read as another intent do so by 0.33-0.64,
# the no-cup situation's wrong-class picks by 0.20-0.24. With no margin task success fell 59% -> 41% (world seed 0:
# the carriers' right steps turned away); 0.1, 0.15 and 0.2 gave 58-59%, best adaptation 61-62%.
MARGIN = 0.15
# Picks get none: a pick's motion shows its item (the arm reaches the item whose looks are in its context), so a right
# pick reads as the demonstrated class outright. With 0.15, in Fig. 3D's world with no cup Pepper's picks of the white
# paint can read as paint, but within 0.07-0.15 of cup, and passed: the team never stayed inactive there. With no
# margin for picks (the shipped test models, 10 runs) its picking step stays inactive in 7 and the whole situation
# holds in 4, the other situations as before; in the team protocol (large seed 0, world seeds 0-2) best adaptation
# 50.0%, 56.7%, 70.0% -> 56.7%, 63.3%, 73.3%, task success and instruction agreement unchanged.
MARGIN_BY_PHASE = {"picking": 0.0}
CHUNK = 16384  # candidates whose label cosines are held at once
KNOWN_INTENTS = "known_intents"  # the bundle's extra field: every distinct intent of its calibration data


class IntentCheck:
    """The labels of known intents, embedded once, grouped by what imitation accepts as the same thing (or, with
    `exact_key`, by the demonstration itself)."""

    def __init__(
        self,
        intents: Iterable[Intent],
        encode_texts: Callable[[Sequence[str]], torch.Tensor],
        labels: LabelGenerator | None = None,
        margin: float = MARGIN,
        margin_by_phase: dict[str, float] | None = None,
        key: Callable[[Intent], tuple] = acceptance_key,
    ):
        """`key` groups the labels: `acceptance_key` (what imitation accepts, the default) or `exact_key`."""
        self.margin = margin
        self.margin_by_phase = dict(MARGIN_BY_PHASE if margin_by_phase is None else margin_by_phase)
        labels = labels or LabelGenerator(load_vocabulary(), variants=0)
        owners: dict[str, set[tuple]] = {}
        tasks = [i for i in intents if i.is_task]
        for intent in tasks:
            for text in labels.levels(intent):
                owners.setdefault(text, set()).add(key(intent))
        texts = {text: next(iter(keys)) for text, keys in owners.items() if len(keys) == 1}
        shared = [text for text, keys in owners.items() if len(keys) > 1]
        # Each key's own instruction, the label naming only what imitation accepts of it ("pick up a tape"), where
        # it names that key alone: what `class_instruction` gives.
        asked: dict[tuple, str] = {}
        for intent in tasks:
            said = equivalent_instruction(labels, intent)
            if texts.get(said) == key(intent):
                asked.setdefault(key(intent), said)
        if not texts:
            raise ValueError("an intent check needs at least one intent with a task")
        self.texts: list[str] = list(texts)  # the labels it reads by, each naming one key
        self.keys: list[tuple] = sorted(set(texts.values()), key=repr)
        index = {k: i for i, k in enumerate(self.keys)}
        self._owner = torch.tensor([index[k] for k in texts.values()])
        # A key's margin: the first element of a key is its phase.
        self._margins = torch.tensor([self.margin_by_phase.get(k[0], margin) for k in self.keys])
        self._asked = {index[k]: self.texts.index(text) for k, text in asked.items()}
        with torch.no_grad():
            self._texts = encode_texts(self.texts).float()  # (T, D)
            # The shared labels still say when an instruction names no one item: "pick up a wood block" is nearest
            # itself, and no item is meant (`item_reading`).
            self._shared = encode_texts(shared).float() if shared else None

    def nearest(self, embeddings: torch.Tensor) -> torch.Tensor:
        """(N, D) unit embeddings -> (N, len(keys)): each one's cosine to the nearest label of every key."""
        flat = embeddings.float().reshape(-1, self._texts.shape[1])
        out = torch.empty((flat.shape[0], len(self.keys)))
        with torch.no_grad():
            for lo in range(0, flat.shape[0], CHUNK):  # (chunk, T) cosines at a time, whatever N
                cos = flat[lo : lo + CHUNK] @ self._texts.T
                per_key = torch.full((cos.shape[0], len(self.keys)), -torch.inf)
                out[lo : lo + CHUNK] = per_key.scatter_reduce(1, self._owner.expand(cos.shape[0], -1), cos, "amax")
        return out

    def read(self, embeddings: torch.Tensor) -> torch.Tensor:
        """(N, D) unit embeddings -> (N,) index into `keys` of what each reads as."""
        return self.nearest(embeddings).argmax(dim=1)

    def reads_as(self, embeddings: torch.Tensor, key: int) -> torch.Tensor:
        """(N, D) -> (N,) bool: each one reads as `keys[key]`, or as another key by no more than that key's margin."""
        near = self.nearest(embeddings)
        return near[:, key] >= near.max(dim=1).values - self._margins[key]

    def reads_as_rows(self, embeddings: torch.Tensor, demonstrations: torch.Tensor) -> torch.Tensor:
        """(N, K, D) candidates, (N, D) demonstrations -> (N, K) bool: `reads_as` row by row."""
        n, k = embeddings.shape[:2]
        wanted = self.read(demonstrations)  # (N,)
        near = self.nearest(embeddings).reshape(n, k, -1)
        margins = self._margins[wanted][:, None]  # (N, 1): each demonstration's key's
        return near.gather(2, wanted[:, None, None].expand(n, k, 1))[..., 0] >= near.max(dim=2).values - margins

    def class_instruction(self, key: int) -> torch.Tensor | None:
        """(D,) the embedding of `keys[key]`'s own instruction, the label naming only what imitation accepts of it
        ("pick up a tape"), or None where the check has no such label of it alone.

        Why: under `--exact-first` an instruction naming the item ("pick up a yellow plastic tape") falls back to
        the item's class where no learner can pick the item itself, and a text that specific lies far from the
        class's other items: scored against it, the only tape Single-Arm could pick passed none of its candidates
        and the team stayed inactive (large quickstart, seed 0: 2 of the 22 instructed picks). The class's own
        instruction asks for what the fallback accepts."""
        row = self._asked.get(key)
        return None if row is None else self._texts[row]

    def item_reading(self, embedding: torch.Tensor, text: bool = False) -> int | None:
        """(D,) -> on `exact_key`s, the index of the item pick it reads as (what `decide_exact_first` prefers), or
        None where it reads as another phase. A motion acts on one item, so it names the one whose own labels lie
        nearest, even where a label its class shares lies nearer still. A `text` (an instruction) names an item only
        where it lies nearer that item's own labels than any shared one: "pick up a wood block" means any wood block."""
        key = int(self._item_keys(embedding[None], text)[0])
        return key if key >= 0 else None

    def reads_as_item_rows(self, embeddings: torch.Tensor, demonstrations: torch.Tensor) -> torch.Tensor:
        """(N, K, D) candidates, (N, D) demonstrations (motions) -> (N, K) bool: `reads_as_rows` where a row's
        demonstration names an item pick (`item_reading`), True in every other row (nothing to prefer there)."""
        picks = self._item_keys(demonstrations, text=False) >= 0
        return self.reads_as_rows(embeddings, demonstrations) | ~picks[:, None]

    def _item_keys(self, embeddings: torch.Tensor, text: bool) -> torch.Tensor:
        """(N, D) -> (N,) the key each names as an item pick (`item_reading`), -1 where none."""
        near = self.nearest(embeddings)
        best, key = near.max(dim=1)
        picks = torch.tensor([self.keys[int(k)][0] == "picking" for k in key], dtype=torch.bool)
        if text and self._shared is not None:
            with torch.no_grad():
                picks &= best > (embeddings.float() @ self._shared.T).max(dim=1).values
        return torch.where(picks, key, torch.full_like(key, -1))

    def key_of(self, embedding: torch.Tensor) -> tuple:
        return self.keys[int(self.read(embedding[None])[0])]

    @classmethod
    def from_bundle(cls, bundle, margin: float = MARGIN, exact: bool = False) -> IntentCheck:
        """The check on the intents stored with `bundle` at calibration, by `exact_key` where `exact`; one line saying
        how to get them if none."""
        stored = bundle.extra.get(KNOWN_INTENTS) or []
        if not any(Intent.from_dict(d).is_task for d in stored):
            raise ImitationError(
                "the intent check needs the intents of the bundle's calibration data, and this bundle has none: "
                "calibrate it (`iail calibrate --model REF --heldout DATASET ...`)"
            )
        key = exact_key if exact else acceptance_key
        return cls((Intent.from_dict(d) for d in stored), bundle.encode_text, margin=margin, key=key)


def known_intents(metadata: Iterable[dict]) -> list[dict]:
    """The distinct task intents of episodes' metadata, as dicts, in a stable order: what `from_bundle` reads."""
    seen: dict[str, dict] = {}
    for meta in metadata:
        if INTENT_METADATA_KEY in meta:
            intent = Intent.from_dict(meta[INTENT_METADATA_KEY])
            if intent.is_task:
                seen.setdefault(intent.key(), intent.to_dict())
    return [seen[k] for k in sorted(seen)]
