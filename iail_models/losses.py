"""Contrastive losses aligning motion and annotation encodings: the paper's Eqs. 2-5 and an improved variant.

Both take L2-normalised motion encodings m (N, D), the encodings of each row's annotation t (N, D), and the id of
each row's text (N,) so that rows sharing one text ("unknown", "pick up a cup") can be recognised.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

LOSS_NAMES = ("paper", "improved")
# How the improved loss scores a row against its labels (motion -> text): `any`, the softmax mass on the row's whole
# positive set, so a row may sit next to its concise label alone; `each`, every one of its labels against the
# negatives, so the detailed ones that tell an item from others of its class pull too (`_each_positive_nll`). On the
# large quickstart's three trainings `each` imitated no better (task success 77% against 80%, the item-naming
# instruction's picks 59% against 55% on seed 0; docs/lab-notebook.md, "Stop 50"), so `any` stays the default.
LABEL_POSITIVES = ("any", "each")


class PaperLoss(nn.Module):
    """Eqs. 2-5: score exp(cos), one positive per row, every other row of the batch a negative, both directions summed.

    -log(e(tau_i, l_i) / (e(tau_i, l_i) + sum_j e(tau_i, l_j))) is cross-entropy over the cosine-similarity matrix
    with temperature 1; rows that share a text are (wrongly) each other's negatives, as in the paper.
    """

    def forward(
        self,
        motion: torch.Tensor,
        text: torch.Tensor,
        text_ids: torch.Tensor,
        row_labels: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """`row_labels` is accepted for a common signature and ignored: the paper has one positive per row."""
        logits = motion @ text.T
        target = torch.arange(motion.shape[0], device=motion.device)
        return F.cross_entropy(logits, target) + F.cross_entropy(logits.T, target)

    @property
    def scale(self) -> float:
        return 1.0


class ImprovedLoss(nn.Module):
    """De-duplicated text columns, multi-positive targets and a learnable temperature (CLIP's logit scale).

    Motion -> text: each row is classified among the batch's distinct texts, so a shared text is one column, never a
    negative of itself. Text -> motion: each distinct text scores every row, and all rows carrying it are positives
    (-log of the softmax mass on the positive set).

    With `row_labels` (N, L) -- the vocabulary ids of each row's labels, padded with -1 -- a column is a positive of
    every row that has it among its labels, not only of the rows that drew it this step. A trajectory's 3-5 labels
    run from detailed to concise ("pick up the blue glue gun from the main table" ... "pick up a glue gun"), and another
    row's draw of the concise label must not be pushed away from this row: without this, the hierarchy of labels
    fights itself and the detailed distinctions are lost.
    """

    def __init__(self, init_temperature: float = 0.1, max_scale: float = 100.0, label_positives: str = "any"):
        super().__init__()
        if label_positives not in LABEL_POSITIVES:
            raise ValueError(f"label_positives must be one of {', '.join(LABEL_POSITIVES)}, got {label_positives!r}")
        self.row_nll = _each_positive_nll if label_positives == "each" else _positive_set_nll
        self.logit_scale = nn.Parameter(torch.tensor(math.log(1.0 / init_temperature)))
        self.max_log_scale = math.log(max_scale)

    @property
    def scale(self) -> float:
        return float(self.logit_scale.detach().clamp(max=self.max_log_scale).exp())

    def forward(
        self,
        motion: torch.Tensor,
        text: torch.Tensor,
        text_ids: torch.Tensor,
        row_labels: torch.Tensor | None = None,
    ) -> torch.Tensor:
        unique_ids, column = torch.unique(text_ids, sorted=True, return_inverse=True)
        # One representative encoding per distinct text: the first row carrying it (all rows hold the same vector).
        first = torch.full((unique_ids.shape[0],), motion.shape[0], dtype=torch.long, device=motion.device)
        first = first.scatter_reduce(0, column, torch.arange(motion.shape[0], device=motion.device), reduce="amin")
        columns = text[first]
        scale = self.logit_scale.clamp(max=self.max_log_scale).exp()
        logits = scale * motion @ columns.T  # (N, U)
        drawn = F.one_hot(column, unique_ids.shape[0]).bool()  # (N, U)
        positives = drawn if row_labels is None else drawn | _label_columns(row_labels, unique_ids)
        return self.row_nll(logits, positives) + _positive_set_nll(logits.T, positives.T)


def _label_columns(row_labels: torch.Tensor, unique_ids: torch.Tensor) -> torch.Tensor:
    """(N, U) bool: which of the batch's distinct texts are among each row's labels (-1 padded ids (N, L)).

    Each label id is looked up in a vocabulary-sized table of columns and scattered: O(N L) work per step, where a
    rows x vocabulary mask cost a gather of megabytes and comparing every label with every column O(N L U)."""
    vocabulary = int(max(int(row_labels.max()), int(unique_ids.max()))) + 1
    column_of = torch.full((vocabulary + 1,), unique_ids.shape[0], dtype=torch.long, device=row_labels.device)
    column_of[unique_ids] = torch.arange(unique_ids.shape[0], device=row_labels.device)
    columns = column_of[row_labels]  # -1 (padding) reads the table's last entry: the spare column below
    hits = torch.zeros(row_labels.shape[0], unique_ids.shape[0] + 1, dtype=torch.bool, device=row_labels.device)
    return hits.scatter_(1, columns, True)[:, :-1]


def _positive_set_nll(logits: torch.Tensor, positives: torch.Tensor) -> torch.Tensor:
    """Mean over rows of -log(softmax mass on the row's positive set); every row has at least one positive."""
    return (torch.logsumexp(logits, dim=1) - torch.logsumexp(logits.masked_fill(~positives, -torch.inf), dim=1)).mean()


def _each_positive_nll(logits: torch.Tensor, positives: torch.Tensor) -> torch.Tensor:
    """Mean over rows of the mean over the row's positives p of -log(e^l_p / (e^l_p + sum over its negatives n of
    e^l_n)): each positive competes with the negatives only, never with the row's other positives (SupCon's
    positives-outside-the-log form, Khosla et al. 2020, with the other positives left out of each denominator)."""
    negatives = torch.logsumexp(logits.masked_fill(positives, -torch.inf), dim=1, keepdim=True)
    per_positive = F.softplus(negatives - logits).masked_fill(~positives, 0.0)  # -log(sigmoid(l_p - lse(negatives)))
    return (per_positive.sum(1) / positives.sum(1)).mean()


def make_loss(name: str, init_temperature: float = 0.1, label_positives: str = "any") -> PaperLoss | ImprovedLoss:
    if name == "paper":
        return PaperLoss()
    if name == "improved":
        return ImprovedLoss(init_temperature, label_positives=label_positives)
    raise ValueError(f"unknown loss {name!r} (choose from {', '.join(LOSS_NAMES)})")
