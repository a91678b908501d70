"""The intention-space bundle: every motion encoder, the annotation encoder, "unknown", thresholds and robot specs.

One folder: `model.safetensors` (all weights, plus the backbone embeddings of the training vocabulary so that known
texts encode without loading the backbone) and `config.json`. Loading reads JSON and safetensors only.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file

from iail_data.errors import IailError
from iail_data.robot_spec import ACTION_KEY, CONTEXT_KEY, STATE_KEY, RobotSpec, RobotSpecError, get_robot_spec
from iail_models.annotation_encoder import AnnotationEncoder, AnnotationEncoderConfig
from iail_models.imitation.thresholds import Thresholds
from iail_models.model_files import CONFIG_FILE, WEIGHTS_FILE, ModelFileError, load_weights, read_model_config
from iail_models.motion_encoder import MotionEncoder, MotionEncoderConfig

BUNDLE_KIND = "iail-intention-bundle"
TEXT_CACHE_KEY = "text_cache.embeddings"


class BundleMismatchError(IailError):
    """A bundle does not fit the datasets or robots it is used with."""


@dataclass
class IntentionBundle:
    motion_encoders: dict[str, MotionEncoder]
    annotation_encoder: AnnotationEncoder
    unknown_text: str = "unknown"
    thresholds: Thresholds = field(default_factory=Thresholds)
    specs: dict[str, RobotSpec | None] = field(default_factory=dict)
    loss: str = "improved"
    logit_scale: float = 1.0
    vocabulary: list[str] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def robots(self) -> list[str]:
        return sorted(self.motion_encoders)

    def encoder(self, robot: str) -> MotionEncoder:
        if robot not in self.motion_encoders:
            have = ", ".join(self.robots)
            raise BundleMismatchError(f"bundle has no motion encoder for robot {robot!r} (has {have})")
        return self.motion_encoders[robot]

    def encode_motion(self, robot: str, states, actions):
        return self.encoder(robot).encode(states, actions)

    def encode_text(self, texts) -> torch.Tensor:
        return self.annotation_encoder.encode(texts)

    def unknown_encoding(self) -> torch.Tensor:
        return self.annotation_encoder.encode([self.unknown_text])[0]

    # -- checks against data -------------------------------------------------------------------------------------
    def check_robot(self, robot: str, state_dim: int, horizon: int | None, action_dim: int, where: str = "") -> None:
        """One line naming the robot and the mismatch when a dataset's sizes are not what the encoder was built on."""
        cfg = self.encoder(robot).config
        prefix = f"{where}: " if where else ""
        if state_dim != cfg.state_dim:
            raise BundleMismatchError(
                f"{prefix}robot {robot!r}: dataset state+context size is {state_dim}, the bundle's encoder expects "
                f"{cfg.state_dim}"
            )
        if action_dim != cfg.action_dim:
            raise BundleMismatchError(
                f"{prefix}robot {robot!r}: dataset action size is {action_dim}, the bundle's encoder expects "
                f"{cfg.action_dim}"
            )
        if horizon is not None and horizon != cfg.horizon:
            raise BundleMismatchError(
                f"{prefix}robot {robot!r}: horizon is {horizon}, the bundle's encoder expects {cfg.horizon}"
            )

    def check_dataset(self, root: Path | str) -> str:
        """Check a LeRobot dataset's robot and feature sizes against this bundle; returns the robot name."""
        root = Path(root)
        info_path = root / "meta" / "info.json"
        if not info_path.exists():
            raise BundleMismatchError(f"{root}: not a LeRobot dataset (no meta/info.json)")
        info = json.loads(info_path.read_text())
        robot = str(info.get("robot_type") or "")
        if robot not in self.motion_encoders:
            raise BundleMismatchError(
                f"{root}: robot {robot!r} is not in the bundle (its robots: {', '.join(self.robots)})"
            )
        feats = info.get("features", {})
        state = _feature_size(feats, STATE_KEY) + _feature_size(feats, CONTEXT_KEY)
        action = _feature_size(feats, ACTION_KEY)
        spec = self.specs.get(robot)
        self.check_robot(robot, state, spec.horizon if spec else None, action, str(root))
        return robot

    def check_datasets(self, roots: list[Path | str]) -> list[str]:
        return [self.check_dataset(r) for r in roots]

    # -- files ---------------------------------------------------------------------------------------------------
    def save(self, directory: Path | str, extra: dict[str, Any] | None = None) -> Path:
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        tensors: dict[str, torch.Tensor] = {}
        for robot, enc in self.motion_encoders.items():
            tensors |= {f"motion.{robot}.{k}": v for k, v in enc.state_dict().items()}
        tensors |= {f"annotation.{k}": v for k, v in self.annotation_encoder.state_dict().items()}
        cached = [t for t in self.vocabulary if t in self.annotation_encoder.cache]
        if self.unknown_text in self.annotation_encoder.cache and self.unknown_text not in cached:
            cached.append(self.unknown_text)
        if cached:
            tensors[TEXT_CACHE_KEY] = torch.stack([self.annotation_encoder.cache[t] for t in cached])
        save_file({k: v.detach().cpu().contiguous() for k, v in tensors.items()}, str(directory / WEIGHTS_FILE))
        config = {
            "kind": BUNDLE_KIND,
            "robots": self.robots,
            "motion_encoders": {r: asdict(e.config) for r, e in sorted(self.motion_encoders.items())},
            "annotation_encoder": self.annotation_encoder.config.to_dict(),
            "unknown_text": self.unknown_text,
            "thresholds": self.thresholds.to_dict(),
            "specs": {r: (s.model_dump(mode="json") if s is not None else None) for r, s in sorted(self.specs.items())},
            "loss": self.loss,
            "logit_scale": self.logit_scale,
            "vocabulary": list(self.vocabulary),
            "text_cache": cached,
            **self.extra,
            **(extra or {}),
        }
        (directory / CONFIG_FILE).write_text(json.dumps(config, indent=2, sort_keys=True))
        return directory

    @classmethod
    def load(cls, directory: Path | str) -> IntentionBundle:
        directory = Path(directory)
        config = read_model_config(directory, BUNDLE_KIND)
        weights = directory / WEIGHTS_FILE
        try:
            encoders = {
                r: MotionEncoder(MotionEncoderConfig.from_dict(c)) for r, c in config["motion_encoders"].items()
            }
            annotation = AnnotationEncoder(AnnotationEncoderConfig.from_dict(config["annotation_encoder"]))
        except (KeyError, TypeError) as exc:
            raise ModelFileError(f"{directory / CONFIG_FILE}: missing or malformed field {exc}") from None
        for robot, enc in encoders.items():
            load_weights(enc, weights, prefix=f"motion.{robot}.")
        load_weights(annotation, weights, prefix="annotation.")
        texts = config.get("text_cache", [])
        if texts:
            annotation.load_cache(texts, load_file(str(weights))[TEXT_CACHE_KEY])
        for m in [*encoders.values(), annotation]:
            m.eval()
        specs = {}
        for robot, raw in config.get("specs", {}).items():
            specs[robot] = RobotSpec.model_validate(raw) if raw is not None else None
        known = {
            "kind", "robots", "motion_encoders", "annotation_encoder", "unknown_text", "thresholds", "specs",
            "loss", "logit_scale", "vocabulary", "text_cache",
        }  # fmt: skip
        return cls(
            motion_encoders=encoders,
            annotation_encoder=annotation,
            unknown_text=config.get("unknown_text", "unknown"),
            thresholds=Thresholds.from_dict(config.get("thresholds", {})),
            specs=specs,
            loss=config.get("loss", "improved"),
            logit_scale=float(config.get("logit_scale", 1.0)),
            vocabulary=list(config.get("vocabulary", [])),
            extra={k: v for k, v in config.items() if k not in known},
        )


def _feature_size(features: dict[str, Any], key: str) -> int:
    return int(features.get(key, {}).get("shape", [0])[0])


def spec_or_none(robot: str) -> RobotSpec | None:
    """The shipped spec of a robot, or None for a dataset whose robot has no spec file (its sizes still travel)."""
    try:
        return get_robot_spec(robot)
    except RobotSpecError:
        return None
