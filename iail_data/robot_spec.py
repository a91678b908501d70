"""Robot specs: the YAML contract that says what a robot's state, context and action vectors are."""

from __future__ import annotations

from functools import cached_property
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, model_validator

from iail_data.errors import IailError
from iail_data.paths import robots_dir
from iail_data.yaml_model import load_yaml_model

# LeRobot's conventional feature keys: proprioception, perceived environment, commands.
STATE_KEY = "observation.state"
CONTEXT_KEY = "observation.environment_state"
ACTION_KEY = "action"


class RobotSpecError(IailError):
    """A robot spec file is missing, malformed or inconsistent."""


class VectorFeature(BaseModel):
    """A named vector: its size is the number of names unless given explicitly (and then they must agree)."""

    model_config = ConfigDict(extra="forbid")

    names: list[str] = Field(min_length=1)
    size: int | None = Field(default=None, ge=0)

    @model_validator(mode="after")
    def _names_agree_with_size(self) -> VectorFeature:
        if self.size is not None and self.size != len(self.names):
            raise ValueError(f"size {self.size} does not match the {len(self.names)} names given")
        _reject_duplicates(self.names, "names")
        return self

    @property
    def dim(self) -> int:
        return len(self.names)


class ContextFeature(BaseModel):
    """One block of perceived context (items, partners, targets) flattened into the context vector."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1)
    size: int = Field(ge=0)
    description: str = ""
    names: list[str] | None = None

    @model_validator(mode="after")
    def _names_agree_with_size(self) -> ContextFeature:
        if self.names is not None:
            if len(self.names) != self.size:
                raise ValueError(f"size {self.size} does not match the {len(self.names)} names given")
            _reject_duplicates(self.names, "names")
        return self


class RobotSpec(BaseModel):
    """Everything downstream reads sizes from a spec (or the dataset's own meta), never from constants."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(min_length=1, pattern=r"^[a-z][a-z0-9_]*$")
    embodiment: str = Field(min_length=1)
    description: str = ""
    world: str | None = None
    fps: int = Field(gt=0)
    horizon: int = Field(gt=1)
    state: VectorFeature
    action: VectorFeature
    context: list[ContextFeature] = Field(default_factory=list)

    @model_validator(mode="after")
    def _unique_context_names(self) -> RobotSpec:
        _reject_duplicates([c.name for c in self.context], "context feature names")
        return self

    @property
    def state_dim(self) -> int:
        return self.state.dim

    @property
    def action_dim(self) -> int:
        return self.action.dim

    @property
    def context_dim(self) -> int:
        return sum(c.size for c in self.context)

    @cached_property
    def context_names(self) -> list[str]:
        """Flat per-dimension names of the context vector (`items_0` ... when a block has no names)."""
        out: list[str] = []
        for block in self.context:
            out.extend(block.names if block.names is not None else [f"{block.name}_{i}" for i in range(block.size)])
        return out

    def context_slice(self, block_name: str) -> slice:
        """Where one context block lies inside the flat context vector."""
        start = 0
        for block in self.context:
            if block.name == block_name:
                return slice(start, start + block.size)
            start += block.size
        raise KeyError(f"robot {self.name!r} has no context block {block_name!r}")

    def lerobot_features(self) -> dict[str, dict]:
        """The features dict that `LeRobotDataset.create` takes (no images: trajectories are vectors)."""
        features = {
            STATE_KEY: {"dtype": "float32", "shape": (self.state_dim,), "names": list(self.state.names)},
            ACTION_KEY: {"dtype": "float32", "shape": (self.action_dim,), "names": list(self.action.names)},
        }
        if self.context_dim > 0:
            features[CONTEXT_KEY] = {"dtype": "float32", "shape": (self.context_dim,), "names": self.context_names}
        return features


def _reject_duplicates(names: list[str], what: str) -> None:
    seen: set[str] = set()
    dupes = sorted({n for n in names if n in seen or seen.add(n)})
    if dupes:
        raise ValueError(f"duplicate {what}: {', '.join(dupes)}")


def load_robot_spec(path: Path | str) -> RobotSpec:
    """Load and validate one spec file; any problem is one line naming the file and the field."""
    path = Path(path)
    spec = load_yaml_model(path, RobotSpec, RobotSpecError, "robot spec")
    if spec.name != path.stem:
        raise RobotSpecError(f"{path}: field 'name': {spec.name!r} must match the file name {path.stem!r}")
    return spec


def list_robot_specs(directory: Path | None = None) -> list[RobotSpec]:
    """All specs in a directory (default: the shipped `datasets/robots/`), sorted by name."""
    directory = directory or robots_dir()
    return [load_robot_spec(p) for p in sorted(directory.glob("*.yaml"))]


def get_robot_spec(name: str, directory: Path | None = None) -> RobotSpec:
    """One spec by robot name, with the known names in the error when it does not exist."""
    directory = directory or robots_dir()
    path = directory / f"{name}.yaml"
    if not path.exists():
        known = ", ".join(p.stem for p in sorted(directory.glob("*.yaml")))
        raise RobotSpecError(f"unknown robot {name!r} (known in {directory}: {known})")
    return load_robot_spec(path)
