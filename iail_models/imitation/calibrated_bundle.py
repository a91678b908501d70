"""Storing calibrated thresholds with a bundle: a new registry version of the same bundle whose lineage says which
version it was calibrated from and on which held-out data."""

from __future__ import annotations

import json
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from iail_data.paths import home_subdir
from iail_data.trajectory import load_trajectories
from iail_models.bundle import IntentionBundle
from iail_models.imitation.calibration import calibrate_bundle, embed_experts
from iail_models.imitation.chain_check import ROBOT_PHASES, robot_phases
from iail_models.imitation.decision_calibration import (
    DECISION_CANDIDATES,
    DECISION_STATES,
    ExecutedCandidates,
    calibrate_instructions_on_decisions,
    calibrate_on_decisions,
    embed_instructions,
    execute_candidates,
)
from iail_models.imitation.intent_check import KNOWN_INTENTS, known_intents
from iail_models.imitation.thresholds import Thresholds
from iail_models.loading import model_folder
from iail_models.registry.lineage import LINEAGE_FILE, dataset_lineage
from iail_models.registry.models import ModelRegistry, VersionInfo, stage_folder
from iail_models.registry.refs import INTENTION_MODEL
from iail_models.registry.tracking import MlflowTracker
from iail_models.training.runs import INTENTION_EXPERIMENT


@dataclass
class DecisionSettings:
    """What calibrating the aligned thresholds on decisions needs (`decision_calibration`): a world to execute in,
    each robot's generator (any object with `sample`), and how many candidates at how many start states. The executed
    candidates are kept, so that calibrating a second bundle on the same held-out data draws nothing again."""

    world: Any
    generators: Mapping[str, Any]
    generator_refs: Mapping[str, str] = field(default_factory=dict)  # recorded in the lineage
    candidates: int = DECISION_CANDIDATES
    states: int = DECISION_STATES
    seed: int = 0
    _executed: dict[str, ExecutedCandidates] = field(default_factory=dict, repr=False)

    def executed(self, heldout: Sequence[Path | str]) -> list[ExecutedCandidates]:
        """The executed candidates of every held-out dataset whose robot has a generator."""
        out = []
        for root in heldout:
            key = str(Path(root).resolve())
            if key not in self._executed:
                traj = load_trajectories(root)  # read once: for its robot, then for the draws
                if traj.robot not in self.generators:
                    continue
                self._executed[key] = execute_candidates(
                    self.generators[traj.robot], traj, self.world, self.candidates, self.states, self.seed
                )
            out.append(self._executed[key])
        return out


@dataclass
class CalibrationOutcome:
    thresholds: Thresholds
    version: VersionInfo | None
    folder: Path | None


def register_calibrated_bundle(
    ref: str | Path,
    expert: Sequence[Path | str],
    unknown: Sequence[Path | str] = (),
    registry_uri: str | None = None,
    aliases: Sequence[str] = ("production",),
    seed: int = 0,
    decisions: DecisionSettings | None = None,
) -> CalibrationOutcome:
    """Calibrate `ref`'s thresholds on held-out data and register the result as the next `iail-intention` version;
    with `decisions`, each robot's aligned threshold is then calibrated on decisions in that world, and its cut for
    text instructions on the same decisions with the held-out intents' instructions as the queries. The held-out
    intents are stored with the bundle too, for the intent check (`intent_check`)."""
    folder, provenance = model_folder(ref, registry_uri)
    bundle = IntentionBundle.load(folder)
    experts = embed_experts(bundle, expert, seed=seed)  # embedded once: pair calibration, then the demonstrations
    thresholds = calibrate_bundle(bundle, experts, unknown, seed=seed)
    if decisions is not None:
        executed = decisions.executed(expert)
        thresholds = calibrate_on_decisions(bundle, thresholds, executed, experts)
        instructions = embed_instructions(bundle, expert)
        thresholds = calibrate_instructions_on_decisions(bundle, thresholds, executed, instructions)
    bundle.thresholds = thresholds
    # What the intent check reads candidates against (`intent_check`): every intent the held-out experts show.
    held_out = [load_trajectories(root) for root in expert]
    bundle.extra[KNOWN_INTENTS] = known_intents(m for traj in held_out for m in traj.metadata)
    # What the chain check reads each robot as able to do (`chain_check`): the phases its held-out episodes show.
    bundle.extra[ROBOT_PHASES] = robot_phases((traj.robot, traj.metadata) for traj in held_out)
    bundle.extra.pop("provenance", None)

    registry = ModelRegistry(uri=registry_uri)
    staging = stage_folder(home_subdir("runs"), "calibrated")
    try:
        out = staging / "model"
        bundle.save(out)
        lineage = json.loads((folder / LINEAGE_FILE).read_text()) if (folder / LINEAGE_FILE).exists() else {}
        lineage["calibrated_from"] = provenance
        lineage["calibration_datasets"] = [dataset_lineage(p, "calibration", None) for p in [*expert, *unknown]]
        if decisions is not None:
            lineage["calibrated_on_decisions"] = {
                "world": getattr(decisions.world, "name", str(decisions.world)),
                "candidates": decisions.candidates,
                "states": decisions.states,
                "generators": dict(decisions.generator_refs),
                "instructions": len(instructions.keys),
            }
        (out / LINEAGE_FILE).write_text(json.dumps(lineage, indent=2, sort_keys=True))
        tracker = MlflowTracker(
            registry.registry, INTENTION_EXPERIMENT, run_name="calibration", tags={"iail.kind": "calibration"}
        )
        tracker.log_params({f"threshold.{r}.{k}": v for r, d in thresholds.per_robot.items() for k, v in d.items()})
        tracker.finish()
        parent = f"{provenance.get('name', 'folder')}/{provenance.get('version', provenance.get('path', ''))}"
        info = registry.register(
            INTENTION_MODEL, out, tracker.run_id, aliases=list(aliases),
            tags={"iail.thresholds": thresholds.source, "iail.calibrated_from": parent},
            description=f"{parent} with per-robot thresholds calibrated on held-out data",
        )  # fmt: skip
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return CalibrationOutcome(thresholds, info, None)
