"""A generator decoder's choice of one perceived item: attention from z over the state's item slots.

Why: with an MLP decoder over (state, z), z learns to code *where* the item to reach lies, a continuous point,
rather than *which* of the perceived items it is; the state already holds every item's coordinates, but the MLP
reads them from z more easily than it learns to pick one item's out of the state. A z drawn from any prior then
names a point where no item lies: on a UR5 of the picking world, the posterior decodes of held-out picks were right
99% of the time and the prior samples picked anything 1% of the time (`bench/bench_item_selecting_decoder.py`). With
this selection the decoder also reads the chosen slot's features, so z can name the choice: prior samples picking
20% (beta_KL 10) and 29% (beta_KL 30) of the time in the same study. It needs a beta_KL high enough that z can
carry little more than the choice: at 1 the selecting decoder picks 1% too.

The slots are the simulated worlds' item block (`iail_data.sim.perception.item_slots_block`): state columns named
items_0, items_1, ... in slots of ITEM_SLOT_WIDTH values each.
"""

from __future__ import annotations

import re

import torch
from torch import nn

from iail_data.sim.perception import ITEM_SLOT_WIDTH
from iail_models.nets import mlp

ITEM_COLUMN = re.compile(r"items_(\d+)$")
KEY_WIDTH = 32
# Scores are scaled by this over sqrt(KEY_WIDTH): a softer softmax let the decoder blend slots into a point where no
# item lies again; a harder one trained more slowly (the study's settings).
SHARPNESS = 4.0


def item_slot_columns(state_names: list[str]) -> tuple[int, int, int] | None:
    """(first column, number of slots, slot width) of the state's item block, or None when it has none."""
    columns = [i for i, name in enumerate(state_names) if ITEM_COLUMN.match(name)]
    if not columns:
        return None
    first, count = columns[0], len(columns)
    if columns != list(range(first, first + count)) or count % ITEM_SLOT_WIDTH:
        return None
    return first, count // ITEM_SLOT_WIDTH, ITEM_SLOT_WIDTH


class ItemSelector(nn.Module):
    """Each slot gets a key from its own features, z a query; the softmax of their products weighs the slots, and
    the weighted sum of the slots' (normalised) features is what the decoder reads besides the state and z."""

    def __init__(self, latent_dim: int, first: int, slots: int, width: int):
        super().__init__()
        self.first, self.slots, self.width = first, slots, width
        self.key = mlp(width, KEY_WIDTH, 64, 2)
        self.query = nn.Linear(latent_dim, KEY_WIDTH)

    def weights(self, s_n: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """(N, slots) attention of each z over its state's item slots; one state (1, S) against N z's broadcasts
        (the keys are then computed once: batched imitation's K candidates at one state)."""
        scores = (self.key(self._slots(s_n)) * self.query(z)[:, None, :]).sum(-1)
        return torch.softmax(scores * SHARPNESS / KEY_WIDTH**0.5, dim=1)

    def forward(self, s_n: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        return (self.weights(s_n, z)[..., None] * self._slots(s_n)).sum(1)

    def _slots(self, s_n: torch.Tensor) -> torch.Tensor:
        end = self.first + self.slots * self.width
        return s_n[:, self.first : end].reshape(-1, self.slots, self.width)
