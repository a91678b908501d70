"""Per-robot thresholds from held-out labelled data: what a bundle's encoders make of expert trajectories, of "unknown"
samples, and of pairs of robots doing the same or a different thing."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from iail_data.intent import INTENT_METADATA_KEY, Intent
from iail_data.trajectory import load_trajectories
from iail_models.imitation.imitator import ImitationError
from iail_models.imitation.thresholds import RobotCalibrationData, Thresholds, calibrate


def acceptance_key(intent: Intent) -> tuple:
    """What imitation should accept as "the same thing": the place for monitoring and delivery, the item's class for
    picking and handovers (a same-class substitute is a good imitation), the target for the monitoring world."""
    if intent.phase == "monitoring":
        return ("monitoring", intent.place or intent.target)
    if intent.phase == "delivery":
        return ("delivery", intent.place)
    if intent.item is not None:
        return (intent.phase, intent.item.item_class)
    return (intent.phase,)


def exact_key(intent: Intent) -> tuple:
    """The demonstration itself rather than what imitation accepts of it: a pick's item instance (the paper scores
    picking the same item 1 and a same-class item 0.5), every other phase its `acceptance_key`. Not for handovers:
    a carrier's motion does not show the held item, and what it holds was settled by the pick."""
    if intent.phase == "picking" and intent.item is not None:
        return ("picking", intent.item.instance)
    return acceptance_key(intent)


@dataclass
class EmbeddedSet:
    robot: str
    embeddings: torch.Tensor  # (N, D)
    keys: list[tuple | None]  # acceptance key per trajectory; None for "unknown" samples


def embed_dataset(
    bundle, root: Path | str, unknown: bool = False, limit: int | None = None, seed: int = 0
) -> EmbeddedSet:
    """Embed a dataset's trajectories with its robot's motion encoder; keys from the episodes' stored intents."""
    traj = load_trajectories(root)
    idx = np.arange(len(traj))
    if limit is not None and len(idx) > limit:
        idx = np.sort(np.random.default_rng(seed).choice(idx, limit, replace=False))
    with torch.no_grad():
        emb = bundle.encode_motion(traj.robot, torch.as_tensor(traj.states[idx]), torch.as_tensor(traj.actions[idx]))
    keys: list[tuple | None] = []
    for i in idx:
        meta = traj.metadata[int(i)]
        # A companion "unknown" episode stores what executing it achieved (executed mode) or nothing (paper mode).
        intent = meta.get(INTENT_METADATA_KEY)
        if unknown and (intent is None or not Intent.from_dict(intent).is_task):
            keys.append(None)
        elif intent is None:
            raise ImitationError(f"{root}: episode {int(traj.episode_index[i])} has no stored intent to calibrate on")
        else:
            keys.append(acceptance_key(Intent.from_dict(intent)))
    return EmbeddedSet(traj.robot, emb.float(), keys)


def calibration_data(
    expert: Sequence[EmbeddedSet], unknown: Sequence[EmbeddedSet], unknown_embedding: torch.Tensor
) -> dict[str, RobotCalibrationData]:
    """Cosines per robot: own experts and own unknown samples against "unknown"; own experts against every other
    robot's experts, split into same-acceptance-key (aligned) and different-key (misaligned) pairs."""
    by_robot = {s.robot: s for s in expert}
    unknown_by_robot: dict[str, list[torch.Tensor]] = {}
    for s in unknown:
        mask = torch.tensor([k is None for k in s.keys])
        unknown_by_robot.setdefault(s.robot, []).append(s.embeddings[mask])
    out = {}
    for robot, own in by_robot.items():
        valid = (own.embeddings @ unknown_embedding).numpy()
        invalid = torch.cat(unknown_by_robot.get(robot, [torch.empty(0, own.embeddings.shape[1])]))
        aligned, misaligned = [], []
        for other, theirs in by_robot.items():
            if other == robot:
                continue
            cos = (own.embeddings @ theirs.embeddings.T).numpy()
            same = np.array([[a == b for b in theirs.keys] for a in own.keys])
            aligned.append(cos[same])
            misaligned.append(cos[~same])
        out[robot] = RobotCalibrationData(
            valid_cos=valid,
            invalid_cos=(invalid @ unknown_embedding).numpy(),
            aligned_cos=np.concatenate(aligned) if aligned else np.empty(0),
            misaligned_cos=np.concatenate(misaligned) if misaligned else np.empty(0),
        )
    return out


def calibrate_bundle(
    bundle,
    expert: Sequence[EmbeddedSet],
    unknown: Sequence[Path | str] = (),
    limit: int | None = 200,
    seed: int = 0,
) -> Thresholds:
    """Calibrated per-robot thresholds for a bundle from its embedded held-out expert sets (`embed_experts`; the
    calibration on decisions reuses them as demonstrations) and "unknown" companion datasets.

    A robot without unknown samples keeps the default valid threshold; a robot alone (no other robot's data to pair
    with) keeps the default aligned threshold.
    """
    unknown_sets = [embed_dataset(bundle, p, unknown=True, limit=limit, seed=seed) for p in unknown]
    with torch.no_grad():
        u = bundle.unknown_encoding().float()
    return calibrate(calibration_data(expert, unknown_sets, u))


def embed_experts(bundle, expert: Sequence[Path | str], limit: int | None = 200, seed: int = 0) -> list[EmbeddedSet]:
    """Each held-out expert dataset embedded with its robot's encoder, keyed by the stored intents."""
    return [embed_dataset(bundle, p, limit=limit, seed=seed) for p in expert]
