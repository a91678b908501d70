"""The intention space as one module: every robot's motion encoder, the shared annotation encoder and the loss."""

from __future__ import annotations

from dataclasses import dataclass

import torch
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
    ):
        super().__init__()
        self.stack = StackedMotionEncoders(motion_encoders)
        self.annotation = annotation
        self.loss_fn = loss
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
        return self.loss_fn(motion, text, ids, sets)
