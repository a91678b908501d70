"""`iail protocol monitoring|picking`: an agent-to-agent protocol of the paper (Figs. 4 and 5), end to end in one
command: the world's datasets, their labels, a generator per robot, executed "unknown" samples, the intention space,
and the protocol's evaluation against both baselines (trained inside it), with the report beside the paper's numbers.
Each training seed trains its own generators, samples and intention space on the same data; the report pools them.

The stages are the CLI's own (`iail sim generate`, `iail annotate auto`, `iail train generator`, `iail annotate
unknown --mode executed`, `iail train intention`, `iail eval monitoring|picking`), with the settings measured best
(docs/lab-notebook.md). Each stage records what it made, and the settings it was made from, in `protocol.json`; a
re-run redoes only the stages whose settings changed and those after them, and reuses the rest.
IAIL runs with the paper's rules (its fixed thresholds, Eq. 10's argmax), as the protocols' numbers were measured.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from dataclasses import MISSING, dataclass, fields, replace
from pathlib import Path
from typing import Any

from iail_data.annotation.auto import auto_annotate
from iail_data.errors import IailError
from iail_data.paths import iail_home
from iail_data.sim.generate import generate_datasets
from iail_data.sim.loader import load_world
from iail_models.evaluation.runner import EvalRequest, Stage, no_progress, run_evaluation
from iail_models.loading import model_folder
from iail_models.parallel import default_workers, run_per_robot, worker_pool
from iail_models.pipeline_stages import (
    ENCODER_OPTIONS,
    PipelineResult,
    StageLedger,
    draw_unknown_job,
    encoder_options,
    fill_inputs_added_since,
    generator_config,
    stage_inputs,
    train_generator_job,
    train_intention_job,
)
from iail_models.training.intention_training import IntentionTrainConfig
from iail_models.training.runs import register_trained

STATE_FILE = "protocol.json"
WORLDS = ("monitoring", "picking")
SIZES = ("fast", "default")
# The settings each stage is made from (seed k's stages, `NAME@seedk`, from the same as seed 0's). The evaluation's
# change what is evaluated, not what is trained: more seeds add stages and leave the others standing.
STAGE_INPUTS = {
    "generate": ("episodes_per_robot", "seed"),
    "annotate": ("seed",),
    "generators": (
        "generator_steps", "generator_select_items", "generator_path_weight", "generator_beta_kl",
        "generator_neighbours", "seed",
    ),
    "unknown": ("unknown_per_robot", "seed"),
    "intention": ("intention_steps", *ENCODER_OPTIONS, "seed"),
    "evaluate": ("seeds", "runs", "candidates", "baseline_steps", "seed"),
}  # fmt: skip


@dataclass(frozen=True)
class ProtocolSettings:
    """Sizes of every stage of one world's protocol; `for_world` gives the measured presets."""

    episodes_per_robot: int
    unknown_per_robot: int
    generator_steps: int = 3000
    generator_select_items: bool = False  # the decoder that picks one perceived item (`iail_models.item_selection`)
    generator_path_weight: float = 0.0
    generator_beta_kl: float = 1.0
    generator_neighbours: int = 4  # the exemplar prior's bandwidth, in nearest start states (`iail_models.generator`)
    intention_steps: int = 2000
    # Motion encoders that also read the states their robot's learned dynamics predicts for the actions, fitted on the
    # experts' episodes and (dynamics_from_samples) the executed samples' runs (`iail_models.dynamics`)
    rollout: bool = False
    intention_dynamics_from_samples: bool = False
    intention_dynamics_steps: int = 3000
    intention_dynamics_body_frame: bool = False  # a mobile base's increments learned in its own frame
    intention_dynamics_lr_schedule: str = "constant"
    # The motion encoders' action normalisation, item reading and the loss's validity term (`IntentionTrainConfig`)
    intention_action_stats: str = "per_dim"
    intention_read_items: bool = False
    intention_reach_features: bool = False  # effector-to-item distances after each action (`reach_geometry`)
    intention_validity_weight: float = 0.0
    intention_ema_decay: float = 0.0  # end the intention training on a moving average of its weights
    intention_label_positives: str = "any"  # how the loss scores a row against its labels (`losses.LABEL_POSITIVES`)
    runs: int = 500  # per pair and seed, as the paper's
    candidates: int = 256
    baseline_steps: int | None = None  # the baselines' training steps inside the evaluation (None: its default)
    seed: int = 0
    seeds: int = 1

    @classmethod
    def for_world(cls, world: str, size: str = "default") -> ProtocolSettings:
        """The preset of `world` at `size`; one line naming the bad value otherwise.

        monitoring: 300 episodes per robot and 30,000 executed "unknown" samples each. On one set of data and
        generators (one seed, 500 runs per pair), 300 / 3,000 / 30,000 samples gave average differences over density
        0.88 / 1.00 / 1.14 (paper 1.40) and over description 0.85 / 0.84 / 0.94 (paper 0.94): the executed samples
        teach each motion encoder which of its own motions watch which box, and the rare ones (the Drone's red box,
        6% of its samples) need many draws. The encoders normalise actions per step and train with the validity
        term (as the picking world's; its robots perceive no items to read): on the same data, generators and
        samples 1.141 over density and 0.936 over description, IAIL above the description baseline on 16 of the 16
        pairs against 13 (docs/lab-notebook.md, "Stop 41"). The encoders also read the states each robot's learned
        dynamics predicts for the actions (`rollout`, fitted on the experts' episodes and the executed samples' runs):
        on the same data, generators and samples 1.173 over density and 0.948 over description, IAIL's mean higher on
        13 of the 16 pairs (docs/lab-notebook.md, "Stop 42"). The generators weigh the commands' running sums in
        their reconstruction (path weight 3) and draw z from the posteriors of the 16 nearest training starts, not 4:
        the rare boxes (the Drone's red, the Wheeled Biped's blue) were what the distribution-mismatch pairs lacked,
        and at 38% of held-out starts none of the Drone's 256 candidates watched the red box; with both, 3%
        (`bench/bench_monitoring_generators.py`). Over three seeds the average differences went 1.166 -> 1.302 over
        density and 0.947 -> 0.944 over description, IAIL above both on every pair (docs/lab-notebook.md,
        "Stop 43"). 5 min for one seed on 2 cores.

        picking: 10,000 episodes per arm, generators with the item-selecting decoder, path weight 3 and beta_KL 10,
        30,000 executed samples each, and motion encoders that read which item a motion goes for, with per-step
        action stats and the loss's validity term, trained 8,000 steps (docs/lab-notebook.md, "Stop 41"). IAIL then
        imitates: on 3,000 episodes, the same data and generators, its mean on an arm imitating itself rose from
        -0.07..0 to -0.07..+0.53 and the average differences from 0.91 to 1.03 over density (paper 1.11) and from
        0.99 to 1.11 over description (paper 0.63); on 10,000 episodes 1.10 and 1.19. The reading and the term need
        the 30,000 samples: at 3,000 they gave 0.47 over density. With the rollout features too (as monitoring's),
        on the same 10,000 episodes, generators and samples: 1.156 over density and 1.249 over description, IAIL's
        mean higher on 8 of the 9 pairs (docs/lab-notebook.md, "Stop 42").

        fast: every stage at smoke-test sizes, for tests (a minute)."""
        if world not in WORLDS:
            raise IailError(f"protocol world {world!r} is not one of {', '.join(WORLDS)} (the team world: quickstart)")
        if size not in SIZES:
            raise IailError(f"protocol size {size!r} is not one of {', '.join(SIZES)}")
        if world == "monitoring":
            preset = cls(
                episodes_per_robot=300,
                unknown_per_robot=30_000,
                generator_path_weight=3.0,
                generator_neighbours=16,
                rollout=True,
                intention_dynamics_from_samples=True,
                intention_action_stats="per_step",
                intention_validity_weight=1.0,
            )
        else:
            preset = cls(
                episodes_per_robot=10_000,
                unknown_per_robot=30_000,
                generator_select_items=True,
                generator_path_weight=3.0,
                generator_beta_kl=10.0,
                intention_steps=8000,
                rollout=True,
                intention_dynamics_from_samples=True,
                intention_action_stats="per_step",
                intention_read_items=True,
                intention_validity_weight=1.0,
            )
        if size == "fast":
            preset = replace(
                preset,
                episodes_per_robot=24,
                unknown_per_robot=48,
                generator_steps=60,
                intention_steps=60,
                intention_dynamics_steps=60,
                runs=6,
                baseline_steps=40,
            )
        return preset

    def inputs(self, stage: str) -> dict[str, Any]:
        """The settings stage `stage` (without its seed tag) is made from: a stage is redone when they change, or
        when a stage before it was, and reused otherwise (more "unknown" samples keep the data and generators)."""
        return stage_inputs(self, STAGE_INPUTS[stage])


def record_inputs_of_older_runs(state: dict[str, Any]) -> None:
    """A stage recorded before a setting it reads existed was made with that setting's default (the encoders'
    options of stop 41: per-dimension stats, no reading, no validity term), so an upgrade redoes only the stages
    whose preset changed it: the intention spaces and the evaluation, not the data, generators and samples."""
    defaults = {f.name: f.default for f in fields(ProtocolSettings) if f.default is not MISSING}
    fill_inputs_added_since(state, STAGE_INPUTS, defaults)


def default_out(world: str) -> Path:
    return iail_home() / "protocols" / world


def seed_alias(world: str, k: int) -> str:
    """The registry alias of training seed k's models: `monitoring`, `monitoring-seed1`, ... (never `production`,
    which is the team world's)."""
    return world if k == 0 else f"{world}-seed{k}"


def run_protocol_job(
    world_name: str,
    out: Path | None = None,
    settings: ProtocolSettings | None = None,
    force: bool = False,
    registry_uri: str | None = None,
    stage: Stage = no_progress,
    log: Callable[[str], None] = lambda _m: None,
    workers: int | None = None,
) -> PipelineResult:
    """Run (or continue) every stage of `world_name`'s protocol. `workers`: processes for the per-robot stages."""
    settings = settings or ProtocolSettings.for_world(world_name)
    world = load_world(world_name)
    if world.file.kind != world_name:
        raise IailError(f"world {world_name!r} is of kind {world.file.kind!r}, not an agent-to-agent protocol")
    out = Path(out or default_out(world_name))
    if force and out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    ledger = StageLedger(out / STATE_FILE, fresh=force, log=log)
    recorded = ledger.state.get("world", {}).get("name")
    if recorded is not None and recorded != world_name:
        raise IailError(f"{out}: holds the {recorded} protocol, not {world_name}'s: give another --out, or --force")
    state = ledger.state
    state["world"] = {"name": world_name}
    record_inputs_of_older_runs(state)

    def have(name: str, after: bool, *paths: Path) -> bool:
        return ledger.reusable(name, settings.inputs(name.split("@")[0]), after, *paths)

    def done(name: str, **outputs: Any) -> None:
        ledger.done(name, inputs=settings.inputs(name.split("@")[0]), **outputs)

    robots = list(world.robots)
    workers = workers or default_workers(len(robots))
    data_dir = out / "datasets"
    datasets = [data_dir / r for r in robots]

    if not (data_reused := have("generate", True, *datasets)):
        if data_dir.exists():
            shutil.rmtree(data_dir)
        with stage(f"generate {world_name}-world datasets", len(robots) * settings.episodes_per_robot) as bar:
            generate_datasets(
                world, settings.episodes_per_robot, settings.seed, data_dir, progress=bar.advance, workers=workers
            )
        done("generate", datasets=str(data_dir))

    if not (data_reused := have("annotate", data_reused)):
        with stage("annotate (automatic, from the world's intents)", len(robots)) as bar:
            versions = {}
            for root in datasets:
                versions[str(root)] = auto_annotate(root, seed=settings.seed).version
                bar.advance(1)
        done("annotate", versions=versions)

    def train_seed(k: int, pool) -> tuple[dict[str, str], str, bool]:
        """Generators, "unknown" samples and the intention space of training seed settings.seed + k; the refs, and
        whether every stage was reused."""
        tag, seed, alias = ("" if k == 0 else f"@seed{k}"), settings.seed + k, seed_alias(world_name, k)
        suffix = "" if k == 0 else f"-seed{k}"
        unknown_dirs = [data_dir / f"{r}-unknown{suffix}" for r in robots]

        reused = have(f"generators{tag}", data_reused)
        if not reused:
            config = generator_config(settings, STAGE_INPUTS["generators"], seed)
            jobs = [(r, data_dir / r, config, out / "runs" / f"generator-{r}{suffix}") for r in robots]
            refs: dict[str, str] = {}
            with stage(f"train generators{tag} ({workers} at a time)", len(robots)) as bar:

                def register(i: int, outcome) -> None:  # here: workers never write the registry
                    refs[robots[i]] = register_trained(outcome, registry_uri, aliases=[alias]).model_ref
                    bar.advance(1)

                run_per_robot(train_generator_job, jobs, workers, register, pool)
            done(f"generators{tag}", refs={r: refs[r] for r in robots})
        generator_refs: dict[str, str] = state[f"generators{tag}"]["refs"]

        if not (reused := have(f"unknown{tag}", reused, *unknown_dirs)):
            jobs = []
            for robot, out_dir in zip(robots, unknown_dirs, strict=True):
                folder, provenance = model_folder(generator_refs[robot], registry_uri)  # the registry is read here
                count = settings.unknown_per_robot
                jobs.append((world_name, robot, data_dir / robot, folder, provenance, count, seed, out_dir))
            with stage(f"draw 'unknown' samples{tag} (executed labelling, {workers} at a time)", len(robots)) as bar:
                run_per_robot(draw_unknown_job, jobs, workers, lambda _i, _r: bar.advance(1), pool)
            done(f"unknown{tag}", datasets=[str(d) for d in unknown_dirs])

        if not (reused := have(f"intention{tag}", reused)):
            config = IntentionTrainConfig(steps=settings.intention_steps, seed=seed, **encoder_options(settings))
            job = (datasets, config, unknown_dirs, out / "runs" / f"intention{suffix}")
            with stage(f"train the intention space{tag}", 1) as bar:
                (outcome,) = run_per_robot(train_intention_job, [job], 1, lambda _i, _r: bar.advance(1), pool)
            registered = register_trained(outcome, registry_uri, aliases=[alias])
            done(f"intention{tag}", ref=registered.model_ref, loss=registered.final_loss)
        return generator_refs, state[f"intention{tag}"]["ref"], reused

    with worker_pool(workers) as pool:
        trained = [train_seed(k, pool) for k in range(settings.seeds)]

    report_dir = out / "report"
    models = [bundle for _, bundle, _ in trained]
    evaluated = state.get("evaluate", {})
    if "settings" in evaluated and "inputs" not in evaluated:  # recorded before the evaluation kept its inputs
        evaluated["inputs"] = {**evaluated.pop("settings"), "seed": state["generate"]["inputs"]["seed"]}
    if not have("evaluate", all(reused for _, _, reused in trained), report_dir / "report.md"):
        request = EvalRequest(
            what=world_name,
            models=models,
            seeds=list(range(settings.seeds)),
            out=report_dir,
            data=datasets,
            seed_generators={k: refs for k, (refs, _, _) in enumerate(trained)},
            runs=settings.runs,
            candidates=settings.candidates,
            baseline_steps=settings.baseline_steps,
            registry_uri=registry_uri,
            world_seed=settings.seed,
        )
        _, summary = run_evaluation(request, stage)
        done("evaluate", report=str(report_dir / "report.md"), summary=summary, models=models)
    return PipelineResult(out, {k: v for k, v in state.items() if k != "world"}, ledger.ran)
