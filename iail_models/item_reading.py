"""A motion encoder's reading of which perceived item its motion goes for: attention of (s, a) over the state's item
slots, one network shared by every slot.

Why: which item a pick takes is a relation between the motion and one slot of the state (the item whose place the
jaws close at), the same relation at every slot. A flat MLP over (s, a) has to learn it apart for every slot and
every place, and on a UR5 of the picking world it did not: trained on 2,700 expert episodes, an MLP classifier named
the item that new episodes picked 21% of the time (9 items), where a network that scores each slot from (the robot's
own state, the actions, that slot), shared over the slots, named it 99%. The flat motion encoder, trained with the
contrastive loss, put new expert episodes nearest their own item's label 18-20% of the time against 72% for the
episodes it was trained on (docs/lab-notebook.md, "Stop 41").

Here each slot gets a score from the encoder's whole input beside that slot's features; the softmax of the scores
weighs the slots' values, and the encoder's MLP reads the weighted value beside its usual input. The slots are the
simulated worlds' item block (`iail_models.item_selection.item_slot_columns`), as the item-selecting decoder's.
"""

from __future__ import annotations

import torch
from torch import nn

from iail_models.nets import mlp

READ_WIDTH = 32  # what the reading adds to the encoder MLP's input
SCORE_WIDTH = 128


class ItemReader(nn.Module):
    def __init__(self, input_dim: int, first: int, slots: int, width: int):
        super().__init__()
        self.input_dim, self.first, self.slots, self.width = input_dim, first, slots, width
        self.score = mlp(input_dim + width, 1, SCORE_WIDTH, 2)
        self.value = mlp(width, READ_WIDTH, 64, 2)

    def weights(self, x: torch.Tensor) -> torch.Tensor:
        """(N, slots) attention of each row's motion over its own item slots; x is the encoder's input (N, input_dim),
        whose normalised state holds the slots at columns first .. first + slots x width."""
        slots = self._slots(x)
        pairs = torch.cat([x[:, None, :].expand(-1, self.slots, -1), slots], dim=-1)
        return torch.softmax(self.score(pairs).squeeze(-1), dim=-1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(N, READ_WIDTH): the slots' values weighed by the motion's attention."""
        return (self.weights(x)[..., None] * self.value(self._slots(x))).sum(1)

    def _slots(self, x: torch.Tensor) -> torch.Tensor:
        return x[:, self.first : self.first + self.slots * self.width].reshape(-1, self.slots, self.width)
