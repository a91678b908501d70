"""What the resumable pipelines (`iail quickstart` on the team world, `iail protocol` on the agent-to-agent worlds)
share: the ledger of their finished stages, and the per-robot jobs their worker processes run.

A pipeline records each finished stage, with what it produced and the settings it was made from, in a JSON file in
its output folder. A re-run reuses every stage whose record and outputs are still there and whose settings are the
same, as long as every stage before it was reused too; so an interrupted run continues where it stopped, and a
changed setting redoes only the stages made from it and those after them.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from iail_data.annotation.sim_executor import WorldExecutor
from iail_data.annotation.unknown import draw_unknown_samples
from iail_data.sim.loader import load_world
from iail_models.generator import Generator
from iail_models.loading import GeneratorSampler
from iail_models.training.generator_training import GeneratorTrainConfig
from iail_models.training.intention_training import IntentionTrainConfig
from iail_models.training.runs import TrainingOutcome, run_generator_training, run_intention_training


class StageLedger:
    """The stages a pipeline finished, kept in `path` (written atomically after each stage), and the ones this call
    ran, each with its wall-clock seconds counted from the previous stage's end (what it cost, registering its
    models included)."""

    def __init__(self, path: Path, fresh: bool = False, log: Callable[[str], None] = lambda _m: None) -> None:
        self.path = path
        self.log = log  # where `reusable` says which setting changed
        self.state: dict[str, dict[str, Any]] = {} if fresh or not path.exists() else json.loads(path.read_text())
        self.ran: list[str] = []
        self._last = time.perf_counter()  # when the last stage ended (or this call began)

    def have(self, name: str, *paths: Path) -> bool:
        """Whether stage `name` finished and the outputs it names still exist."""
        return name in self.state and all(p.exists() for p in paths)

    def reusable(self, name: str, inputs: dict[str, Any], after: bool, *paths: Path) -> bool:
        """Whether stage `name` can be reused: every stage it is made from was (`after`), it finished, the outputs it
        names still exist, and it was made from the same `inputs` (the settings it reads). A changed setting is said
        in one line; a stage redone because an earlier one was is not (that one's line said so)."""
        if not (after and self.have(name, *paths)):
            return False
        made_from = self.state[name].get("inputs", {})
        if made_from != inputs:
            changed = ", ".join(f"{k} {made_from.get(k)} -> {v}" for k, v in inputs.items() if made_from.get(k) != v)
            self.log(f"{name}: settings changed ({changed}): redone, and every stage after it")
            return False
        return True

    def done(self, name: str, **outputs: Any) -> None:
        seconds = round(time.perf_counter() - self._last, 1)
        self.state[name] = {**outputs, "finished": time.strftime("%Y-%m-%dT%H:%M:%S"), "seconds": seconds}
        self.save()
        self.ran.append(name)
        self._last = time.perf_counter()

    def save(self) -> None:
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        tmp.write_text(json.dumps(self.state, indent=2, sort_keys=True))
        os.replace(tmp, self.path)


@dataclass
class PipelineResult:
    """Where a pipeline wrote its outputs, every stage's record, and which stages this call ran (not reused)."""

    out: Path
    stages: dict[str, dict[str, Any]] = field(default_factory=dict)
    ran: list[str] = field(default_factory=list)  # in order

    def to_dict(self) -> dict[str, Any]:
        return {"out": str(self.out), "stages": self.stages, "ran": self.ran}

    def stage_times(self) -> dict[str, float]:
        """Wall-clock seconds of each stage this call ran (a stage's own `seconds`: from the previous stage's end)."""
        return {name: self.stages[name]["seconds"] for name in self.ran if "seconds" in self.stages[name]}


def stage_inputs(settings: Any, fields: tuple[str, ...]) -> dict[str, Any]:
    """The named fields of a pipeline's settings dataclass, as a stage records them (JSON's types: a re-read record
    compares equal)."""
    return json.loads(json.dumps({k: v for k, v in asdict(settings).items() if k in fields}))


# A pipeline setting for each of the motion encoders' options -> the `IntentionTrainConfig` field it sets.
ENCODER_OPTIONS = {
    "rollout": "rollout",
    "intention_dynamics_from_samples": "dynamics_from_samples",
    "intention_dynamics_steps": "dynamics_steps",
    "intention_dynamics_body_frame": "dynamics_body_frame",
    "intention_dynamics_lr_schedule": "dynamics_lr_schedule",
    "intention_action_stats": "action_stats",
    "intention_read_items": "read_items",
    "intention_reach_features": "reach_features",
    "intention_validity_weight": "validity_weight",
    "intention_ema_decay": "ema_decay",
    "intention_label_positives": "label_positives",
}


def encoder_options(settings: Any) -> dict[str, Any]:
    """The `IntentionTrainConfig` fields a pipeline's settings give its intention spaces (ENCODER_OPTIONS)."""
    return {field: getattr(settings, name) for name, field in ENCODER_OPTIONS.items()}


def generator_config(settings: Any, reads: tuple[str, ...], seed: int) -> GeneratorTrainConfig:
    """The generators' training config from the settings their stage reads (`reads`, the pipeline's STAGE_INPUTS
    entry): each `generator_X` setting is `GeneratorTrainConfig.X`. One list serves both, so the stage records every
    setting it trains with, and a setting added to the entry reaches training. `seed`: the training seed's own."""
    prefix = "generator_"
    return GeneratorTrainConfig(
        seed=seed, **{name.removeprefix(prefix): getattr(settings, name) for name in reads if name.startswith(prefix)}
    )


def fill_inputs_added_since(state: dict[str, Any], reads: dict[str, tuple[str, ...]], made_with: dict[str, Any]):
    """Give every recorded stage the settings it reads now but did not record (added since it ran) with the values
    that run had, `made_with` (its settings' defaults): an upgrade then redoes a stage only where a preset changed
    one of them. `reads`: stage -> the settings it is made from (a pipeline's STAGE_INPUTS)."""
    for name, record in state.items():
        fields = reads.get(name.split("@")[0])
        if fields is None or not isinstance(record, dict) or not isinstance(record.get("inputs"), dict):
            continue
        missing = {k: made_with[k] for k in fields if k not in record["inputs"]}
        record["inputs"] = {**json.loads(json.dumps(missing)), **record["inputs"]}


# -- the per-robot jobs, module-level so that worker processes can import them ----------------------------------------
def train_generator_job(robot: str, data: Path, config: GeneratorTrainConfig, run_dir: Path) -> TrainingOutcome:
    return run_generator_training(robot, data, config, run_dir=run_dir, register=False)


def train_intention_job(data: list[Path], config: IntentionTrainConfig, unknown: list[Path], run_dir: Path):
    return run_intention_training(data, config, unknown=unknown, run_dir=run_dir, register=False)


def draw_unknown_job(
    world: str,
    robot: str,
    data: Path,
    folder: Path,
    provenance: dict[str, Any],
    count: int,
    seed: int,
    out: Path,
) -> None:
    """`count` samples of the robot's generator, each executed in `world` and labelled by what it achieved."""
    sampler = GeneratorSampler(Generator.load(folder), provenance)
    executor = WorldExecutor(load_world(world), robot)
    draw_unknown_samples(data, sampler, count, seed=seed, mode="executed", executor=executor, out=out, replace=True)
