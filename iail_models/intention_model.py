"""The intention space as one module: every robot's motion encoder, the shared annotation encoder and the loss."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from iail_models.annotation_encoder import AnnotationEncoder
from iail_models.losses import ImprovedLoss, PaperLoss
from iail_models.motion_encoder import MotionEncoder
from iail_models.training.distributed import DistContext, gather_rows


@dataclass
class IntentionBatch:
    """One rank's rows: per robot (in sorted robot order) its states and actions, and every row's text id."""

    robots: list[str]
    states: list[torch.Tensor]
    actions: list[torch.Tensor]
    text_ids: torch.Tensor  # (rows,) in the same row order (robot groups concatenated)
    texts: list[str] | None = None  # every text of the vocabulary, when the backbone is fine-tuned


class IntentionModel(nn.Module):
    def __init__(
        self,
        motion_encoders: dict[str, MotionEncoder],
        annotation: AnnotationEncoder,
        loss: PaperLoss | ImprovedLoss,
        vocabulary_embeddings: torch.Tensor | None = None,
    ):
        super().__init__()
        self.motion = nn.ModuleDict(motion_encoders)
        self.annotation = annotation
        self.loss_fn = loss
        # Backbone embeddings of the whole vocabulary (V, 384): computed once when the backbone is frozen.
        self.register_buffer("vocabulary_embeddings", vocabulary_embeddings, persistent=False)

    def encode_batch(self, batch: IntentionBatch) -> tuple[torch.Tensor, torch.Tensor]:
        motion = torch.cat(
            [self.motion[r](s, a) for r, s, a in zip(batch.robots, batch.states, batch.actions, strict=True)]
        )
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
        return self.loss_fn(motion, text, ids)
