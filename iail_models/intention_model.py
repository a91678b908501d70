"""The intention space as one module: every robot's motion encoder, the shared annotation encoder and the loss."""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from iail_models.annotation_encoder import AnnotationEncoder
from iail_models.losses import ImprovedLoss, PaperLoss
from iail_models.motion_encoder import MotionEncoder
from iail_models.stacked_encoders import StackedMotionEncoders
from iail_models.training.distributed import DistContext, gather_rows


@dataclass
class IntentionBatch:
    """One rank's rows: normalised padded motion inputs grouped by robot, and every row's text id."""

    inputs: torch.Tensor  # (rows, widest input) from StackedMotionEncoders.normalized_inputs
    robot_of: torch.Tensor  # (rows,) robot index, non-decreasing
    text_ids: torch.Tensor  # (rows,)
    texts: list[str] | None = None  # every text of the vocabulary, when the backbone is fine-tuned
    row_labels: torch.Tensor | None = (
        None  # (rows, L) every label id of each row (-1 padded), for multi-positive losses
    )


class IntentionModel(nn.Module):
    def __init__(
        self,
        motion_encoders: dict[str, MotionEncoder],
        annotation: AnnotationEncoder,
        loss: PaperLoss | ImprovedLoss,
        vocabulary_embeddings: torch.Tensor | None = None,
        validity: ValidityTerm | None = None,
    ):
        super().__init__()
        self.stack = StackedMotionEncoders(motion_encoders)
        self.annotation = annotation
        self.loss_fn = loss
        self.validity = validity
        # Backbone embeddings of the whole vocabulary (V, 384): computed once when the backbone is frozen.
        self.register_buffer("vocabulary_embeddings", vocabulary_embeddings, persistent=False)

    @property
    def robots(self) -> list[str]:
        return list(self.stack.robots)

    @property
    def motion(self) -> dict[str, MotionEncoder]:
        """Each robot's encoder as an ordinary MotionEncoder (copies of the current stacked weights)."""
        return {r: self.stack.encoder(r) for r in self.stack.robots}

    def encode_batch(self, batch: IntentionBatch) -> tuple[torch.Tensor, torch.Tensor]:
        motion = self.stack(batch.inputs, batch.robot_of)
        unique, inverse = torch.unique(batch.text_ids, return_inverse=True)
        if batch.texts is not None:
            text_unique = self.annotation([batch.texts[int(i)] for i in unique])
        else:
            text_unique = self.annotation.project(self.vocabulary_embeddings[unique])
        return motion, text_unique[inverse]

    def forward(self, batch: IntentionBatch, dist: DistContext | None = None) -> torch.Tensor:
        """The contrastive loss over the global batch; every rank computes the same value from gathered rows."""
        dist = dist or DistContext()
        motion, text = self.encode_batch(batch)
        motion, text = gather_rows(dist, motion), gather_rows(dist, text)
        ids = gather_rows(dist, batch.text_ids, with_grad=False)
        sets = None if batch.row_labels is None else gather_rows(dist, batch.row_labels, with_grad=False)
        loss = self.loss_fn(motion, text, ids, sets)
        if self.validity is not None:
            loss = loss + self.validity.weight * self.validity(motion, self._unknown_embedding(batch), ids)
        return loss

    def _unknown_embedding(self, batch: IntentionBatch) -> torch.Tensor:
        """(D,) the "unknown" text through the annotation encoder, with gradient (its place is learnt too)."""
        i = self.validity.unknown_id
        if batch.texts is not None:
            return self.annotation([batch.texts[i]])[0]
        return self.annotation.project(self.vocabulary_embeddings[i : i + 1])[0]


@dataclass(frozen=True)
class ValidityTerm:
    """A second term of the loss on what Eq. 8's V_valid reads: each row's cosine to the "unknown" text, pushed
    above the valid threshold's cosine for rows labelled "unknown" and below it for every other row (a logistic
    loss on `sharpness` x (cos - cut)).

    Why: the contrastive loss alone classifies each row among the batch's texts, and a generated motion that happens
    to pick an item is a rare, hard row among many generated misses: it ends up as near "unknown" as the misses. In
    the picking world the encoders then told an arm's grasping candidates from its misses at one start no better than
    chance (within-run AUC 0.52), where a plain classifier on the same (s, a) reached 0.87. With this term, per-step
    action stats and the item reading, the AUC rose to 0.76-0.93 (docs/lab-notebook.md, "Stop 41"). The cut is the
    fixed threshold's own, so the term trains the decision Eq. 8 makes."""

    unknown_id: int
    weight: float = 1.0
    cut: float = 0.5  # a cosine: the fixed epsilon_valid is -exp(0.5) (`iail_models.imitation.thresholds`)
    sharpness: float = 10.0

    def __call__(self, motion: torch.Tensor, unknown: torch.Tensor, text_ids: torch.Tensor) -> torch.Tensor:
        logits = self.sharpness * (motion @ unknown - self.cut)
        return F.binary_cross_entropy_with_logits(logits, (text_ids == self.unknown_id).float())
