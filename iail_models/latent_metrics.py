"""How well the intention space separates intents: nearest-label accuracy and closeness to "unknown", per robot."""

from __future__ import annotations

import numpy as np
import torch

from iail_models.data import IntentionCorpus, RobotTrajectories
from iail_models.intention_model import IntentionModel
from iail_models.motion_encoder import MotionEncoder


@torch.no_grad()
def vocabulary_encodings(model: IntentionModel, vocabulary: list[str]) -> torch.Tensor:
    if model.vocabulary_embeddings is not None:
        return model.annotation.project(model.vocabulary_embeddings)
    return model.annotation.encode(vocabulary)


@torch.no_grad()
def robot_metrics(encoder: MotionEncoder, rows: RobotTrajectories, text: torch.Tensor, unknown_id: int) -> dict:
    """Counts and sums over one robot's rows (held out when there are any)."""
    motion = encoder(rows.states, rows.actions)
    sims = motion @ text.T  # cosine similarities (N, V)
    nearest = sims.argmax(1).tolist()
    correct = np.array([n in ids for n, ids in zip(nearest, rows.label_ids, strict=True)])
    own = np.array([float(sims[i, ids].max()) for i, ids in enumerate(rows.label_ids)])
    to_unknown = sims[:, unknown_id].numpy()
    expert = ~rows.unknown
    return {
        "expert_n": int(expert.sum()),
        "expert_correct": int(correct[expert].sum()),
        "unknown_n": int((~expert).sum()),
        "unknown_correct": int(correct[~expert].sum()),
        "own_cos_sum": float(own[expert].sum()),
        "expert_unknown_cos_sum": float(to_unknown[expert].sum()),
        "unknown_unknown_cos_sum": float(to_unknown[~expert].sum()),
    }


def latent_metrics(model: IntentionModel, corpus: IntentionCorpus) -> dict[str, float]:
    """`final.*` metrics on each robot's held-out rows (its training rows when nothing was held out)."""
    model.eval()
    text = vocabulary_encodings(model, corpus.vocabulary)
    unknown_id = corpus.text_id(corpus.unknown_text)
    encoders = model.motion
    totals: dict[str, float] = {}
    out: dict[str, float] = {}
    for robot in corpus.robots:
        rows = corpus.holdout.get(robot)
        if rows is None or len(rows) == 0:
            rows = corpus.train[robot]
        m = robot_metrics(encoders[robot], rows, text, unknown_id)
        for key, value in m.items():
            totals[key] = totals.get(key, 0.0) + value
        if m["expert_n"]:
            out[f"final.{robot}.nearest_label_acc"] = m["expert_correct"] / m["expert_n"]
    if totals.get("expert_n"):
        out["final.nearest_label_acc"] = totals["expert_correct"] / totals["expert_n"]
        out["final.own_label_cos"] = totals["own_cos_sum"] / totals["expert_n"]
        out["final.expert_unknown_cos"] = totals["expert_unknown_cos_sum"] / totals["expert_n"]
    if totals.get("unknown_n"):
        out["final.unknown_nearest_unknown_acc"] = totals["unknown_correct"] / totals["unknown_n"]
        out["final.unknown_sample_unknown_cos"] = totals["unknown_unknown_cos_sum"] / totals["unknown_n"]
    out["final.logit_scale"] = model.loss_fn.scale
    return out
