"""Ingest contracts: the YAML that maps a recording's topics / columns / features onto a robot spec's vectors."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from iail_data.ingest.errors import IngestError
from iail_data.ingest.field_path import FieldPath, FieldPathSyntaxError, parse_field_path
from iail_data.robot_spec import RobotSpec, RobotSpecError, get_robot_spec
from iail_data.yaml_model import load_yaml_model

Source = Literal["mcap", "table", "lerobot"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class TopicSpec(_Strict):
    """One MCAP topic the contract reads: its message type and which clock stamps its samples."""

    type: str = Field(min_length=1, description="message type, e.g. geometry_msgs/msg/PoseStamped")
    time_base: Literal["header", "log"] = "log"
    stamp_field: str = Field(default="header.stamp", description="where the header stamp is (time_base header)")
    tolerance_s: float | None = Field(default=None, gt=0, description="oldest a held sample may be at a tick")


class FeatureSource(_Strict):
    """One scalar of a state / action / context vector: where it comes from and how it is scaled."""

    name: str = Field(min_length=1)
    topic: str | None = Field(default=None, description="MCAP topic (mcap contracts only)")
    field: str = Field(min_length=1, description="field path, column name or LeRobot feature path")
    scale: float = 1.0
    offset: float = 0.0

    @property
    def path(self) -> FieldPath:
        return parse_field_path(self.field)


class Alignment(_Strict):
    """How samples are put onto the fixed grid at the spec's fps."""

    tolerance_s: float = Field(default=0.25, gt=0, description="default oldest a held sample may be at a tick")
    max_gap_s: float = Field(
        default=0.5, gt=0, description="a longer gap (or clock jump) in any stream ends the episode"
    )
    max_clock_offset_s: float = Field(default=1.0, gt=0, description="streams further apart are different clocks")


class Segmentation(_Strict):
    """How one recording is cut into episodes; gaps and clock jumps always cut."""

    mode: Literal["file", "windows", "marker"] = "file"
    window_s: float | None = Field(default=None, gt=0)
    marker_topic: str | None = None
    marker_start: str = "start"
    marker_end: str = "end"
    label_topic: str | None = None

    @model_validator(mode="after")
    def _mode_needs_its_setting(self) -> Segmentation:
        if self.mode == "windows" and self.window_s is None:
            raise ValueError("mode 'windows' needs window_s")
        if self.mode == "marker" and self.marker_topic is None:
            raise ValueError("mode 'marker' needs marker_topic")
        return self


class IngestContract(_Strict):
    """Everything one ingest needs besides the input files; validated against its robot spec on load."""

    robot: str = Field(min_length=1)
    source: Source = "mcap"
    fps: int | None = Field(default=None, gt=0, description="must equal the robot spec's fps when given")
    default_task: str = Field(default="unlabelled recording", min_length=1)
    topics: dict[str, TopicSpec] = Field(default_factory=dict)
    episode_column: str | None = None
    time_column: str | None = Field(default=None, description="seconds; rows are taken as frames at fps without it")
    alignment: Alignment = Field(default_factory=Alignment)
    segmentation: Segmentation = Field(default_factory=Segmentation)
    state: list[FeatureSource] = Field(min_length=1)
    action: list[FeatureSource] = Field(min_length=1)
    context: list[FeatureSource] = Field(default_factory=list)

    @model_validator(mode="after")
    def _sources_fit_the_kind(self) -> IngestContract:
        for group in ("state", "action", "context"):
            for i, feat in enumerate(getattr(self, group)):
                try:
                    if self.source != "table":  # a table's field is a column name, taken literally
                        parse_field_path(feat.field)
                except FieldPathSyntaxError as exc:
                    raise ValueError(f"{group}.{i}.field: {exc}") from None
                if self.source == "mcap":
                    if feat.topic is None:
                        raise ValueError(f"{group}.{i}.topic: an mcap contract needs the topic of {feat.name!r}")
                    if feat.topic not in self.topics:
                        raise ValueError(f"{group}.{i}.topic: {feat.topic!r} is not declared under topics")
        for key in ("marker_topic", "label_topic"):
            topic = getattr(self.segmentation, key)
            if self.source != "mcap" and topic is not None:
                raise ValueError(f"segmentation.{key}: only mcap contracts have topics")
        return self

    def features(self, group: str) -> list[FeatureSource]:
        return list(getattr(self, group))

    def tolerance_ns(self, topic: str) -> int:
        spec = self.topics.get(topic)
        tol = spec.tolerance_s if spec is not None and spec.tolerance_s is not None else self.alignment.tolerance_s
        return int(round(tol * 1e9))


def load_contract(path: Path | str, robots_dir: Path | None = None) -> tuple[IngestContract, RobotSpec]:
    """Read and validate a contract and the robot spec it targets; every problem names the file and the field."""
    path = Path(path)
    contract = load_yaml_model(path, IngestContract, IngestError, "contract")
    try:
        spec = get_robot_spec(contract.robot, robots_dir)
    except RobotSpecError as exc:
        raise IngestError(f"{path}: field 'robot': {exc}") from None
    check_contract_against_spec(contract, spec, path)
    return contract, spec


def check_contract_against_spec(contract: IngestContract, spec: RobotSpec, path: Path | str) -> None:
    """Sizes, names and fps must agree with the spec: a wrong mapping is caught before any file is read."""
    if contract.fps is not None and contract.fps != spec.fps:
        raise IngestError(f"{path}: field 'fps': {contract.fps} does not match robot {spec.name!r} fps {spec.fps}")
    wanted = {"state": list(spec.state.names), "action": list(spec.action.names), "context": spec.context_names}
    for group, names in wanted.items():
        given = [f.name for f in contract.features(group)]
        if len(given) != len(names):
            raise IngestError(
                f"{path}: field '{group}': {len(given)} values mapped, robot {spec.name!r} {group} has {len(names)}"
            )
        for i, (have, want) in enumerate(zip(given, names, strict=True)):
            if have != want:
                raise IngestError(f"{path}: field '{group}.{i}.name': {have!r}, robot {spec.name!r} expects {want!r}")
