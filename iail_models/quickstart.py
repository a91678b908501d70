"""The main job, end to end on the simulated team world: data, labels, generators, "unknown" samples, the intention
space, calibrated thresholds, the team-to-team evaluation with latent metrics, and a Rerun recording of one rollout.

Each stage records what it produced in `quickstart.json` inside the output folder; a re-run reuses every stage whose
output is still there (unless `force`), so an interrupted quickstart continues where it stopped.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from iail_data.annotation.auto import auto_annotate
from iail_data.annotation.sim_executor import WorldExecutor
from iail_data.annotation.unknown import draw_unknown_samples
from iail_data.errors import IailError
from iail_data.paths import iail_home
from iail_data.sim.generate import generate_datasets
from iail_data.sim.loader import load_world
from iail_data.sim.scenarios import sample_scenarios, save_scenarios
from iail_models.evaluation.runner import EvalRequest, run_evaluation
from iail_models.generator import Generator
from iail_models.imitation.calibrated_bundle import register_calibrated_bundle
from iail_models.loading import GeneratorSampler, model_folder
from iail_models.parallel import default_workers, run_per_robot
from iail_models.registry.refs import INTENTION_MODEL
from iail_models.training.generator_training import GeneratorTrainConfig
from iail_models.training.intention_training import IntentionTrainConfig
from iail_models.training.runs import (
    TrainingOutcome,
    register_trained,
    run_generator_training,
    run_intention_training,
)
from iail_models.viz.rollout import save_rollout_view

STATE_FILE = "quickstart.json"
WORLD = "team"


@dataclass(frozen=True)
class QuickstartSettings:
    """Sizes of every stage; `fast()` is the smoke-test variant, `large()` the scale the team protocol needs."""

    episodes_per_robot: int = 600  # 300 -> 600: held-out posterior decodes that achieve the task 0.57 -> 0.88 (Tello)
    heldout_per_robot: int = 40
    generator_steps: int = 3000
    unknown_per_robot: int = 300
    intention_steps: int = 2000
    scenarios: int = 30
    candidates: int = 256
    seed: int = 0
    rollout: bool = False  # motion encoders that also read each robot's learned-dynamics rollout (`--rollout`)
    situation_runs: int = 10  # rollouts of each of Fig. 3D's situations in the report

    @classmethod
    def fast(cls) -> QuickstartSettings:
        return cls(
            episodes_per_robot=60,
            heldout_per_robot=12,
            generator_steps=300,
            unknown_per_robot=40,
            intention_steps=300,
            scenarios=4,
            candidates=128,
            situation_runs=2,
        )

    @classmethod
    def large(cls) -> QuickstartSettings:
        """Four times the data, twice the generator steps, six times the intention steps, 4,000 executed "unknown"
        samples per robot and rollout encoders; about 15 min on 2 cores. Against the default, measured on the same
        30 scenarios: task success 0% -> 23%, best adaptation 23% -> 37%, feasible assignments 27% -> 69%, picking
        on its own 0% -> 59%, its demonstrations read right 27% -> 86%, embodiment alignment ratio 2.61 -> 3.52
        (README, "Scale")."""
        # 12,000 intention steps, not 3,000: at 2,400 episodes and 4,000 unknown samples per robot the space is
        # still underfitted at 3,000 (Dual-Arm names a held-out pick's item class 71% of the time, its training
        # picks' 94%); on the same data and generators, over three trainings at 12,000 or 30,000 steps, picking on
        # its own 9% -> 45-59%, its demonstrations read right 68% -> 82-91%, instructions agreeing 40% -> 56-65%;
        # the five-step task success did not follow (4 of 22 -> 1, 3, 5). At the default size more steps do not
        # help (2,000 -> 8,000: picking read right 18% -> 27%, imitated 5% -> 0%): there the data is short.
        return cls(
            episodes_per_robot=2400, generator_steps=6000, unknown_per_robot=4000, intention_steps=12000, rollout=True
        )

    @classmethod
    def named(cls, size: str) -> QuickstartSettings:
        """The preset called `size` (fast, default or large); one line naming the bad value otherwise."""
        presets = {"fast": cls.fast, "default": cls, "large": cls.large}
        if size not in presets:
            raise IailError(f"quickstart size {size!r} is not one of {', '.join(presets)}")
        return presets[size]()

    def matches(self, stored: dict[str, Any]) -> bool:
        """Whether a run recorded with `stored` settings used these; a field added since then counts as its
        default, which is what that run did (so an upgrade does not start a finished quickstart over)."""
        return {**asdict(QuickstartSettings()), **stored} == asdict(self)


@dataclass
class QuickstartResult:
    out: Path
    stages: dict[str, dict[str, Any]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"out": str(self.out), "stages": self.stages}


Stage = Callable[[str, int], Any]  # (description, total) -> progress context with .advance()


class _Silent:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def advance(self, n: int = 1) -> None:
        return None


def _no_progress(description: str, total: int) -> _Silent:
    return _Silent()


def default_out() -> Path:
    return iail_home() / "quickstart"


def _load_state(out: Path) -> dict[str, dict[str, Any]]:
    path = out / STATE_FILE
    return json.loads(path.read_text()) if path.exists() else {}


def _save_state(out: Path, state: dict[str, dict[str, Any]]) -> None:
    tmp = out / f".{STATE_FILE}.tmp"
    tmp.write_text(json.dumps(state, indent=2, sort_keys=True))
    os.replace(tmp, out / STATE_FILE)


def run_quickstart(
    out: Path | None = None,
    settings: QuickstartSettings | None = None,
    force: bool = False,
    registry_uri: str | None = None,
    stage: Stage = _no_progress,
    log: Callable[[str], None] = lambda _m: None,
    workers: int | None = None,
) -> QuickstartResult:
    """Run (or continue) every stage. `workers`: processes for the per-robot stages (data, generators, "unknown"
    samples); one per core by default. It changes how long a run takes, not what it produces (each robot's data and
    generator come from its own seeds; torch on one thread or two may differ in the last bits)."""
    settings = settings or QuickstartSettings()
    out = Path(out or default_out())
    if force and out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    state = {} if force else _load_state(out)
    if state.get("settings") and not settings.matches(state["settings"].get("value", {})):
        log("settings changed since the last run: starting over")
        shutil.rmtree(out)
        out.mkdir(parents=True)
        state = {}
    state["settings"] = {"value": asdict(settings)}
    world = load_world(WORLD)
    robots = list(world.robots)
    workers = workers or default_workers(len(robots))
    data_dir, heldout_dir = out / "datasets", out / "heldout"

    def done(name: str, **outputs: Any) -> None:
        state[name] = {**outputs, "finished": time.strftime("%Y-%m-%dT%H:%M:%S")}
        _save_state(out, state)

    def have(name: str, *paths: Path) -> bool:
        return name in state and all(p.exists() for p in paths)

    # 1. datasets (training + a held-out set drawn with another seed for calibration)
    if not have("generate", *(data_dir / r for r in robots), *(heldout_dir / r for r in robots)):
        for d in (data_dir, heldout_dir):
            if d.exists():
                shutil.rmtree(d)
        total = len(robots) * (settings.episodes_per_robot + settings.heldout_per_robot)
        with stage("generate team-world datasets", total) as bar:
            generate_datasets(
                world, settings.episodes_per_robot, settings.seed, data_dir, progress=bar.advance, workers=workers
            )
            generate_datasets(
                world, settings.heldout_per_robot, settings.seed + 7919, heldout_dir, progress=bar.advance,
                workers=workers,
            )  # fmt: skip
        done("generate", datasets=str(data_dir), heldout=str(heldout_dir))

    # 2. labels
    if not have("annotate"):
        with stage("annotate (automatic, from the world's intents)", 2 * len(robots)) as bar:
            versions = {}
            for root in [*(data_dir / r for r in robots), *(heldout_dir / r for r in robots)]:
                versions[str(root)] = auto_annotate(root, seed=settings.seed).version
                bar.advance(1)
        done("annotate", versions=versions)

    # 3. generators, one per robot: trained side by side, then registered here (workers never write the registry)
    if not have("generators"):
        refs = {}
        config = GeneratorTrainConfig(steps=settings.generator_steps, seed=settings.seed)
        jobs = [(r, data_dir / r, config, out / "runs" / f"generator-{r}") for r in robots]
        with stage(f"train generators ({workers} at a time)", len(robots)) as bar:
            outcomes = run_per_robot(_train_generator, jobs, workers, on_done=lambda _i: bar.advance(1))
        for robot, outcome in zip(robots, outcomes, strict=True):
            refs[robot] = register_trained(outcome, registry_uri, aliases=["production"]).model_ref
        done("generators", refs=refs)
    generator_refs: dict[str, str] = state["generators"]["refs"]

    # 4. "unknown" samples, labelled by what they do when executed in the world
    unknown_dirs = [data_dir / f"{r}-unknown" for r in robots]
    if not have("unknown", *unknown_dirs):
        folders = {r: model_folder(generator_refs[r], registry_uri) for r in robots}  # the registry read here only
        jobs = [(r, data_dir / r, *folders[r], settings.unknown_per_robot, settings.seed) for r in robots]
        with stage(f"draw 'unknown' samples (executed labelling, {workers} at a time)", len(robots)) as bar:
            run_per_robot(_draw_unknown, jobs, workers, on_done=lambda _i: bar.advance(1))
        done("unknown", datasets=[str(d) for d in unknown_dirs])

    def intention_job(loss: str, run_name: str) -> tuple[Any, ...]:
        config = IntentionTrainConfig(
            steps=settings.intention_steps, seed=settings.seed, loss=loss, rollout=settings.rollout
        )
        return ([data_dir / r for r in robots], config, unknown_dirs, out / "runs" / run_name)

    def calibrate(ref: str, aliases: list[str]):
        heldout = [heldout_dir / r for r in robots]
        return register_calibrated_bundle(
            ref, heldout, unknown_dirs, registry_uri=registry_uri, aliases=aliases, seed=settings.seed
        )

    # 5. the intention space, trained jointly on every robot's labelled data plus the unknown samples, side by side
    # with the ablation's: the same data and steps under the paper's loss
    jobs = {}
    if not have("intention"):
        jobs["intention"] = intention_job("improved", "intention")
    if not have("paper_loss"):
        jobs["paper_loss"] = intention_job("paper", "intention-paper-loss")
    if jobs:
        names = " and the paper's loss (ablation)" if "paper_loss" in jobs else ""
        with stage(f"train the intention space{names}", len(jobs)) as bar:
            trained = run_per_robot(_train_intention, list(jobs.values()), workers, on_done=lambda _i: bar.advance(1))
        outcomes = dict(zip(jobs, trained, strict=True))
        if "intention" in outcomes:
            outcome = register_trained(outcomes["intention"], registry_uri, aliases=["candidate"])
            done("intention", ref=outcome.model_ref, loss=outcome.final_loss)
        if "paper_loss" in outcomes:
            paper_ref = register_trained(outcomes["paper_loss"], registry_uri).model_ref

    # 6. per-robot thresholds calibrated on the held-out datasets; that version becomes `production`
    if not have("calibrate"):
        with stage("calibrate thresholds on held-out data", 1) as bar:
            calibrated = calibrate(state["intention"]["ref"], ["production"])
            bar.advance(1)
        done(
            "calibrate",
            ref=f"models:/{INTENTION_MODEL}/{calibrated.version.version}",
            thresholds=calibrated.thresholds.to_dict(),
        )
    bundle_ref = state["calibrate"]["ref"]

    # 6b. the ablation's intention space, calibrated the same way
    if not have("paper_loss"):
        with stage("calibrate the paper's-loss intention space (ablation)", 1) as bar:
            calibrated = calibrate(paper_ref, ["ablation-paper-loss"])
            bar.advance(1)
        done("paper_loss", ref=f"models:/{INTENTION_MODEL}/{calibrated.version.version}")

    # 7. the team-to-team evaluation (Tables 1-2), the latent metrics (Tables 3-5) and the ablations
    report_dir = out / "report"
    if not have("evaluate", report_dir / "report.md"):
        request = EvalRequest(
            what="all",
            models=[bundle_ref],
            out=report_dir,
            generators=generator_refs,
            scenarios=settings.scenarios,
            candidates=settings.candidates,
            registry_uri=registry_uri,
            world_seed=settings.seed,
            situation_runs=settings.situation_runs,
            paper_loss_models=[state["paper_loss"]["ref"]],
            heldout=[heldout_dir / r for r in robots],
        )
        _, summary = run_evaluation(request, stage)
        done("evaluate", report=str(report_dir / "report.md"), summary=summary)

    # 8. a Rerun recording of one team rollout
    recording = out / "team-rollout.rrd"
    if not have("rollout", recording):
        scenario_file = out / "scenarios.json"
        save_scenarios(sample_scenarios(world, max(1, settings.scenarios), settings.seed), scenario_file)
        with stage("record one team rollout in Rerun", 1) as bar:
            save_rollout_view(
                bundle_ref,
                scenario_file,
                0,
                recording,
                generators=generator_refs,
                registry_uri=registry_uri,
                candidates=settings.candidates,
                seed=settings.seed,
            )
            bar.advance(1)
        done("rollout", recording=str(recording), scenarios=str(scenario_file))

    return QuickstartResult(out, {k: v for k, v in state.items() if k != "settings"})


# -- the per-robot jobs, module-level so that worker processes can import them ----------------------------------------
def _train_generator(robot: str, data: Path, config: GeneratorTrainConfig, run_dir: Path) -> TrainingOutcome:
    return run_generator_training(robot, data, config, run_dir=run_dir, register=False)


def _train_intention(data: list[Path], config: IntentionTrainConfig, unknown: list[Path], run_dir: Path):
    return run_intention_training(data, config, unknown=unknown, run_dir=run_dir, register=False)


def _draw_unknown(robot: str, data: Path, folder: Path, provenance: dict[str, Any], count: int, seed: int) -> None:
    sampler = GeneratorSampler(Generator.load(folder), provenance)
    executor = WorldExecutor(load_world(WORLD), robot)
    draw_unknown_samples(data, sampler, count, seed=seed, mode="executed", executor=executor, replace=True)
