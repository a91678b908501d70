"""The main job, end to end on the simulated team world: data, labels, generators, "unknown" samples, the intention
space, calibrated thresholds, the team-to-team evaluation with latent metrics, and a Rerun recording of one rollout.

Each stage records what it produced, and the settings it was made from, in `quickstart.json` inside the output
folder; a re-run reuses every stage whose output is still there and whose settings are unchanged (unless `force`), so
an interrupted quickstart continues where it stopped, and a changed setting redoes only the stages made from it and
those after them (`STAGE_INPUTS`).
"""

from __future__ import annotations

import functools
import json
import shutil
from collections.abc import Callable
from concurrent.futures import Future, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from iail_data.annotation.auto import auto_annotate
from iail_data.errors import IailError
from iail_data.paths import iail_home
from iail_data.sim.generate import generate_datasets
from iail_data.sim.loader import load_world
from iail_data.sim.scenarios import sample_scenarios, save_scenarios
from iail_models.evaluation.runner import EvalRequest, Stage, no_progress, run_evaluation
from iail_models.generator import Generator
from iail_models.imitation.association import BEST_V, MOST_PASSING
from iail_models.imitation.calibrated_bundle import DecisionSettings, register_calibrated_bundle
from iail_models.imitation.chain_check import ROBOT_PHASES
from iail_models.imitation.decision_calibration import INSTRUCTION_LEVELS
from iail_models.imitation.decision_rules import DecisionRules
from iail_models.imitation.intent_check import KNOWN_INTENTS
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
from iail_models.registry.refs import INTENTION_MODEL
from iail_models.training.intention_training import IntentionTrainConfig
from iail_models.training.runs import TrainingOutcome, register_trained
from iail_models.viz.rollout import save_rollout_view

STATE_FILE = "quickstart.json"
WORLD = "team"
# How the imitators decide (`QuickstartSettings.rules`): read by the evaluation and the recording, by no training.
RULES = (
    "candidates", "consensus", "intent_check", "min_passing", "allocation", "exact_first", "chain_check",
    "pick_consensus",
)  # fmt: skip
# The settings each stage is made from (seed k's stages, `NAME@seedk`, are made from the same ones as seed 0's): a
# stage is redone when one of them changed or a stage before it was redone. More seeds add stages and leave the others
# standing; they change only what the evaluation pools.
STAGE_INPUTS = {
    "generate": ("episodes_per_robot", "heldout_per_robot", "seed"),
    "annotate": ("seed",),
    "generators": (
        "generator_steps", "generator_width", "generator_lr_schedule", "generator_path_weight", "generator_beta_kl",
        "generator_neighbours", "generator_prior_kernel", "seed",
    ),
    "unknown": ("unknown_per_robot", "unknown_for", "seed"),
    "intention": ("intention_steps", *ENCODER_OPTIONS, "seed"),
    "paper_loss": ("intention_steps", *ENCODER_OPTIONS, "seed"),
    "calibrate": ("seed",),
    "evaluate": ("seeds", "scenarios", "situation_runs", *RULES, "seed"),
    "rollout": ("scenarios", *RULES, "seed"),
}  # fmt: skip


@dataclass(frozen=True)
class QuickstartSettings:
    """Sizes of every stage; `fast()` is the smoke-test variant, `large()` the scale the team protocol needs."""

    episodes_per_robot: int = 600  # 300 -> 600: held-out posterior decodes that achieve the task 0.57 -> 0.88 (Tello)
    heldout_per_robot: int = 40
    generator_steps: int = 3000
    generator_width: int = 128
    generator_lr_schedule: str = "constant"
    generator_path_weight: float = 0.0  # the reconstruction's path term (`iail_models.generator`)
    generator_beta_kl: float = 1.0
    # The exemplar prior's bandwidth. The monitoring protocol draws from 16 neighbours; here, at 9,600 episodes, 16
    # instead of 4 hardly changed what Pepper's and Diablo's candidates offer (docs/lab-notebook.md, "Stop 43").
    generator_neighbours: int = 4
    # What the exemplar prior's "nearest start state" measures (`iail_models.generator.PRIOR_KERNELS`). The large
    # preset's `body`: over three draws of the intention spaces, task success 71 / 65 / 79% against 73 / 58 / 59% with
    # the same models sampled over every column (docs/lab-notebook.md, "Stop 46").
    generator_prior_kernel: str = "state"
    unknown_per_robot: int = 300
    # Robots that draw another count of "unknown" samples than `unknown_per_robot` (robot -> count).
    unknown_for: dict[str, int] = field(default_factory=dict)
    intention_steps: int = 2000
    scenarios: int = 30
    candidates: int = 256
    consensus: int = 1  # the chosen robot executes the mean of M of its best passing candidates (1: the argmax)
    intent_check: bool = False  # pass only candidates that read as the demonstration (`intent_check`)
    min_passing: int = 1  # a learner takes part only with this many passing candidates (`check_min_passing`)
    allocation: str = BEST_V  # how Eq. 11 gives a step to one learner (`association.ALLOCATIONS`)
    exact_first: bool = False  # prefer candidates that pick the demonstrated item itself (`decide_exact_first`)
    chain_check: bool = False  # a pick only for a learner that can carry it on to the delivery (`chain_check`)
    pick_consensus: int | None = None  # the consensus where the demonstration reads as a pick (None: `consensus`)
    seed: int = 0
    rollout: bool = False  # motion encoders that also read each robot's learned-dynamics rollout (`--rollout`)
    intention_dynamics_from_samples: bool = False  # fit the rollout's dynamics on the executed samples' runs too
    intention_dynamics_steps: int = 3000  # the rollout's dynamics fit
    intention_dynamics_body_frame: bool = False  # a mobile base's increments learned in its own frame
    intention_dynamics_lr_schedule: str = "constant"  # the dynamics fit's learning rate: constant or cosine
    # Per-step action stats, the item reading and the loss's validity term (`IntentionTrainConfig`; the picking and
    # monitoring protocols' presets use them, docs/lab-notebook.md, "Stop 41")
    intention_action_stats: str = "per_dim"
    intention_read_items: bool = False
    intention_reach_features: bool = False  # effector-to-item distances after each action (`reach_geometry`)
    intention_validity_weight: float = 0.0
    intention_ema_decay: float = 0.0  # end the intention training on a moving average of its weights
    intention_label_positives: str = "any"  # how the loss scores a row against its labels (`losses.LABEL_POSITIVES`)
    situation_runs: int = 10  # rollouts of each of Fig. 3D's situations in the report
    seeds: int = 1  # training seeds: each trains its own generators and intention spaces; the report pools them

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
        """Sixteen times the data (9,600 episodes per robot), generators twice as wide trained four times as long,
        six times the intention steps, 4,000 executed "unknown" samples per robot, rollout encoders and 4,096
        candidates, the chosen robot executing the mean of 16 of its 32 best, Pepper drawing 16,000 "unknown"
        samples, the intent check on, a learner taking part only with 8 passing candidates and the step going to the
        one with the most; about 20 min on 2 cores. Against the default's, over three training seeds (the open-loop
        driver, a consensus of 4): task success 0% -> 59%, best adaptation 21% -> 62%, instruction agreement 69% ->
        89%, separation ratio 1.73 -> 3.49, alignment ratio 2.55 -> 3.90. With the tracking driver and a consensus of
        16, on seed 0's training at world seeds 0-2: task success 68%, best adaptation 70%, instruction agreement 95%
        (docs/lab-notebook.md, "Scale")."""
        # 9,600 episodes and generators 256 wide, 12,000 steps, cosine schedule (was 2,400 episodes, width 128, 6,000
        # steps, constant rate): the VAE's decodes were what lost Pepper's and Diablo's steps. Even the posterior
        # mean of Pepper's own training picks missed the item 28 of 32 times (the hand passes the item, the grip
        # closes two frames late); a wider net alone memorised (training picks right, held-out ones 0%), more data
        # alone helped a little, both together: held-out prior samples achieving a task Pepper 29% -> 45%, Diablo
        # 38% -> 55%, and over three seeds task success 23% -> 33%, best adaptation 27% -> 43%, separation ratio
        # 2.71 -> 3.38 (the intention space gains from the data too).
        # 12,000 intention steps, not 3,000: at 2,400 episodes and 4,000 unknown samples per robot the space is
        # still underfitted at 3,000 (Dual-Arm names a held-out pick's item class 71% of the time, its training
        # picks' 94%); on the same data and generators, over three trainings at 12,000 or 30,000 steps, picking on
        # its own 9% -> 45-59%, its demonstrations read right 68% -> 82-91%, instructions agreeing 40% -> 56-65%;
        # the five-step task success did not follow (4 of 22 -> 1, 3, 5). At the default size more steps do not
        # help (2,000 -> 8,000: picking read right 18% -> 27%, imitated 5% -> 0%): there the data is short.
        # 4,096 candidates per learner and step, not 256: on the same large models, over three trainings of Pepper's
        # and Diablo's generators, task success 4, 1, 5 -> 8, 3, 6 of 22 and best adaptation up in each; weak
        # generators need more draws to offer one good motion. At the default size it changes nothing.
        # The chosen robot executes the mean of 4 of its best passing candidates (`iail_models.imitation.consensus`:
        # of its 8 best, the 4 nearest their medoid), not its best alone: on the three large trainings, task success
        # 28.8% -> 31.8% (4,096 candidates), 27.3% -> 34.8% and 35.2% -> 38.9% (1,024 candidates, world seeds 0 and
        # 1), with the plain mean of the 4 best; the medoid's mode: task success 59.1%, 38.9%, 68.2% -> 59.1%, 50.0%,
        # 77.3% at world seeds 0-2 on seed 0's training. The report's ablation row keeps the argmax. Measured at this
        # size only (at the default size task success is 0% either way). 16 of the 32 best since robots run their
        # motions through the team world's tracking driver: seed 0's training at world seeds 0-2, instruction
        # agreement over scenarios 86%, 94%, 91% -> 95%, 100%, 91%, task success 68.2%, 72.2%, 68.2% -> 72.7%, 66.7%,
        # 63.6% (a scenario is 4.5 points), Pepper's picks on their own 161 -> 185 of 200 noisy runs at world seed 0.
        # Pepper draws 16,000 executed "unknown" samples, not 4,000: its near misses of a pick are what its motion
        # encoder must learn to reject. On the three large trainings (4,096 candidates, world seeds 0, 1, 2): task
        # success 47.0%, 40.7%, 51.5% -> 59.1%, 40.7%, 53.0%, instruction agreement 83.1%, 84.6%, 83.1% -> 83.1%,
        # 90.5%, 87.8% (88.5%, 92.0%, 89.8% with the instruction cuts), feasible assignments 73-74% -> 73-81%; best
        # adaptation 50%, 53%, 58% -> 50%, 49%, 54%; the latent ratios fall a little, separation 3.63 -> 3.49 and
        # alignment 4.06 -> 3.90. 32,000 gave about the same task success (63.6%, 40.7%, 50.0%) with instruction
        # agreement lower (88.9%, 88.6%, 87.5%) and separation 3.48. About 2 min more per seed.
        # The intent check (`iail_models.imitation.intent_check`): only candidates that read as the demonstration's
        # intent pass. On the same three trainings (world seeds 0, 1, 2): best adaptation 50.0%, 48.9%, 54.4% ->
        # 62.2%, 61.1%, 63.3% (the infeasible scenarios left alone 46-64% -> 83-92%), task success 59.1%, 40.7%,
        # 53.0% -> 59.1%, 42.6%, 56.1%, instruction agreement 88.5%, 92.0%, 89.8% -> 89.3%, 92.5%, 91.0%.
        # A learner takes part only with at least 8 passing candidates (`check_min_passing`): on seed 0's training
        # (world seeds 0, 1, 2) feasible assignments 86%, 80%, 85% -> 88%, 86%, 90%, task success 59.1%, 50.0%,
        # 77.3% -> 59.1%, 50.0%, 72.7% (one scenario, won by a single passing candidate), instruction agreement the
        # same, Fig. 3D's no cup 6 -> 17 of 20 runs with the shipped test models (docs/lab-notebook.md, "Scale").
        # Each step goes to the learner with the most passing candidates (`association.MOST_PASSING`): on the same
        # runs instruction agreement over scenarios 77%, 72%, 73% -> 86%, 89%, 91% (of steps 92.3% -> 97.0% on
        # average), task success 59.1%, 50.0%, 72.7% -> 63.6%, 50.0%, 72.7%, best adaptation 56.7% -> 53.3% at world
        # seed 0 only.
        # The exemplar prior's kernel over each robot's own body columns (`generator_prior_kernel`): with the same
        # generators, intention spaces and calibration, over three draws of the intention training (world seed 0),
        # task success 73% / 58% / 59% -> 71% / 65% / 79%, delivery on its own 88% -> 94% on the first; Pepper's
        # substitute in Fig. 3D 15 / 18 / 26 -> 24 / 23 / 25 of 30. Run from an empty home with it (its samples,
        # intention spaces and calibration drawn anew): task success 67%, delivery 95%, Fig. 3D 30 / 26 / 30 / 30
        # (docs/lab-notebook.md, "Stop 46").
        # The encoders of the robots with a hand read its distance to each perceived item after every action
        # (`intention_reach_features`, `iail_models.reach_geometry`): Pepper's passing candidates at the picking
        # steps grasp 60% of the time instead of 39%. With the same data, generators and samples, two draws of the
        # intention training each way (world seed 0): task success 67% / 65% -> 79% / 71%, best adaptation 66% /
        # 61% -> 71% / 67%, instruction agreement over scenarios 78.8% / 83.3% -> 93.9% / 86.4%, picking on its own
        # 85% / 80% -> 88% / 88% (docs/lab-notebook.md, "Stop 47").
        # The intention training ends on a moving average of its weights (`intention_ema_decay`, 0.999 per step)
        # rather than on its last step's. Paired on the same two draws of the training (the same losses step by
        # step, only the weights it ends on differ; world seed 0): task success 79% / 71% -> 82% / 76%, best
        # adaptation 71% / 67% -> 72% / 71%, instruction agreement over scenarios 93.9% / 86.4% -> 95.5% / 93.9%
        # (docs/lab-notebook.md, "Stop 48").
        # Where a demonstration picks an item, the candidates that pick that item itself go first
        # (`exact_first`); its equivalent instruction names the item, falls back to the class scored against the
        # class's own instruction, and is judged by cuts fitted on every label level. On the quickstart's three
        # trainings (world seed 0): best adaptation 71.1% -> 78.9% (the same item 3.33 -> 5.67 of 8), task success
        # 80.3% -> 78.8% (one scenario of 66), instruction agreement over scenarios 93.9% either way (86.4% before
        # the class fallback, 51.5% before the cuts) (docs/lab-notebook.md, "Stop 50").
        # A demonstrated pick goes only to a learner that can carry it on to the delivery (`chain_check`): where
        # Diablo is out of the team, Single-Arm no longer picks what nobody can take from it. The same trainings,
        # with the same candidate draws: task success 78.8% -> 83.3%, best adaptation 78.9% -> 85.6% (infeasible
        # 7 -> 8 of 8), feasible assignments 93.6% -> 96% (docs/lab-notebook.md, "Stop 51").
        # The mobile bases' dynamics learn their increments in their own frame, on an annealed rate, 12,000 steps
        # (`intention_dynamics_body_frame`, `iail_models.dynamics`): Pepper's rollout puts the closing hand 1-3 cm off
        # where it was up to 8, so the reach features tell a grasp from a near miss. Over three draws of the
        # intention training each way: picking on its own 92.0% -> 93.7% and the separation ratio 3.725 -> 3.759
        # (up in every draw), task success 86.9% -> 88.9% (+10.6, -1.5, -3.0 points: the draw decides more),
        # instruction agreement over scenarios 93.9% -> 95.0% (docs/lab-notebook.md, "Stop 52").
        # A smaller mean where the demonstration reads as a pick (`pick_consensus` 4) won task success on stop 52's
        # three draws of the trainings (95.5% / 86.4% / 86.4% -> 97.0% / 87.9% / 86.4%) but cost the shipped trained
        # models' instruction agreement over scenarios (at least 90% -> 86.4%): the preset keeps one consensus
        # (docs/lab-notebook.md, "Stop 53").
        return cls(
            episodes_per_robot=9600,
            generator_steps=12000,
            generator_width=256,
            generator_lr_schedule="cosine",
            generator_prior_kernel="body",
            unknown_per_robot=4000,
            unknown_for={"pepper": 16000},
            intention_steps=12000,
            rollout=True,
            intention_dynamics_steps=12000,
            intention_dynamics_body_frame=True,
            intention_dynamics_lr_schedule="cosine",
            intention_reach_features=True,
            intention_ema_decay=0.999,
            candidates=4096,
            consensus=16,
            intent_check=True,
            min_passing=8,
            allocation=MOST_PASSING,
            exact_first=True,
            chain_check=True,
        )

    @classmethod
    def named(cls, size: str) -> QuickstartSettings:
        """The preset called `size` (fast, default or large); one line naming the bad value otherwise."""
        presets = {"fast": cls.fast, "default": cls, "large": cls.large}
        if size not in presets:
            raise IailError(f"quickstart size {size!r} is not one of {', '.join(presets)}")
        return presets[size]()

    def inputs(self, stage: str) -> dict[str, Any]:
        """The settings stage `stage` (without its seed tag) is made from, as its record keeps them."""
        return stage_inputs(self, STAGE_INPUTS[stage])

    def unknown_count(self, robot: str) -> int:
        """How many "unknown" samples `robot` draws per training seed."""
        return self.unknown_for.get(robot, self.unknown_per_robot)

    @property
    def rules(self) -> DecisionRules:
        """How the evaluation's and the recording's imitators decide (kept as flat fields above, the way a preset
        states them and the quickstart's record stores them)."""
        return DecisionRules(
            self.consensus,
            self.intent_check,
            self.min_passing,
            self.allocation,
            self.exact_first,
            self.chain_check,
            self.pick_consensus,
        )


QuickstartResult = PipelineResult  # the name the quickstart's callers know


# What a calibration record says of how it was made; one made before either is calibrated again on a re-run.
CALIBRATION_MARKS = (KNOWN_INTENTS, INSTRUCTION_LEVELS, ROBOT_PHASES)
CALIBRATED_NOW = dict.fromkeys(CALIBRATION_MARKS, True)


def calibrated_now(record: dict[str, Any]) -> bool:
    """Whether a stage's record says its bundle was calibrated as this code calibrates (CALIBRATION_MARKS)."""
    return all(record.get(mark) for mark in CALIBRATION_MARKS)


def record_inputs_of_older_runs(state: dict[str, Any]) -> None:
    """Give each stage recorded before stages kept their own settings the ones it was made from: the run's settings
    as then recorded (the evaluation's own, where it kept them), a field added since counting as its default, which
    is what that run did. So an upgrade neither starts a finished quickstart over nor misses a changed setting."""
    made_with = {**asdict(QuickstartSettings()), **state.get("settings", {}).get("value", {})}
    fill_inputs_added_since(state, STAGE_INPUTS, made_with)  # stages that recorded inputs, before a setting was added
    for name, record in state.items():
        stage = name.split("@")[0]
        if stage not in STAGE_INPUTS or "inputs" in record:
            continue
        used = {**made_with, **record.get("settings", {})} if stage == "evaluate" else made_with
        record["inputs"] = json.loads(json.dumps({k: used[k] for k in STAGE_INPUTS[stage]}))


def default_out() -> Path:
    return iail_home() / "quickstart"


def run_quickstart(
    out: Path | None = None,
    settings: QuickstartSettings | None = None,
    force: bool = False,
    registry_uri: str | None = None,
    stage: Stage = no_progress,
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
    ledger = StageLedger(out / STATE_FILE, fresh=force, log=log)
    state = ledger.state
    record_inputs_of_older_runs(state)
    state["settings"] = {"value": asdict(settings)}  # the last run's, for people reading the file

    def have(name: str, after: bool, *paths: Path) -> bool:
        """Stage `name` can be reused: the stages it is made from were (`after`), its outputs exist, and its
        settings are unchanged."""
        return ledger.reusable(name, settings.inputs(name.split("@")[0]), after, *paths)

    def done(name: str, **outputs: Any) -> None:
        ledger.done(name, inputs=settings.inputs(name.split("@")[0]), **outputs)

    world = load_world(WORLD)
    robots = list(world.robots)
    workers = workers or default_workers(len(robots))
    data_dir, heldout_dir = out / "datasets", out / "heldout"

    # 1. datasets (training + a held-out set drawn with another seed for calibration)
    if not (data_reused := have("generate", True, *(data_dir / r for r in robots), *(heldout_dir / r for r in robots))):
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
    if not (data_reused := have("annotate", data_reused)):
        with stage("annotate (automatic, from the world's intents)", 2 * len(robots)) as bar:
            versions = {}
            for root in [*(data_dir / r for r in robots), *(heldout_dir / r for r in robots)]:
                versions[str(root)] = auto_annotate(root, seed=settings.seed).version
                bar.advance(1)
        done("annotate", versions=versions)

    def train_seed(k: int) -> tuple[dict[str, str], str, str, bool]:
        """Stages 3-6 for training seed k (settings.seed + k): generators, "unknown" samples, both intention spaces
        and their calibration. Seed 0's stages keep their names and aliases (`production`); seed k's carry `@seedk`,
        so one folder and one registry hold every seed. Returns (generator refs, bundle ref, paper-loss bundle ref,
        whether every stage was reused)."""
        tag, seed = ("" if k == 0 else f"@seed{k}"), settings.seed + k
        suffix = "" if k == 0 else f"-seed{k}"

        unknown_dirs = [data_dir / f"{r}-unknown{suffix}" for r in robots]

        def unknown_job(robot: str, generator_ref: str) -> tuple[Any, ...]:
            folder, provenance = model_folder(generator_ref, registry_uri)  # the registry is read here only
            count, out_dir = settings.unknown_count(robot), unknown_dirs[robots.index(robot)]
            return (WORLD, robot, data_dir / robot, folder, provenance, count, seed, out_dir)

        # 3. generators, one per robot: trained side by side, then registered here (workers never write the registry)
        early_unknown: dict[str, Future] = {}
        if not (reused := have(f"generators{tag}", data_reused)):
            refs = {}
            config = generator_config(settings, STAGE_INPUTS["generators"], seed)
            jobs = [(r, data_dir / r, config, out / "runs" / f"generator-{r}{suffix}") for r in robots]
            aliases = ["production"] if k == 0 else [f"seed{k}"]
            draw_early = pool is not None  # new generators: new samples
            with stage(f"train generators{tag} ({workers} at a time)", len(robots)) as bar:

                def register(i: int, outcome: TrainingOutcome) -> None:  # here, while the other robots still train
                    robot = robots[i]
                    refs[robot] = register_trained(outcome, registry_uri, aliases=aliases).model_ref
                    bar.advance(1)
                    if draw_early:
                        # Its "unknown" samples need this generator only. Queued behind the other robots' trainings,
                        # they run in the worker that the last round of trainings leaves idle (7 jobs on 2 workers).
                        early_unknown[robot] = pool.submit(draw_unknown_job, *unknown_job(robot, refs[robot]))

                run_per_robot(train_generator_job, jobs, workers, register, pool)
            done(f"generators{tag}", refs={r: refs[r] for r in robots})
        generator_refs: dict[str, str] = state[f"generators{tag}"]["refs"]

        # 4. "unknown" samples, labelled by what they do when executed in the world (started by the generators'
        # stage when it had a pool)
        if not (reused := have(f"unknown{tag}", reused, *unknown_dirs)):
            with stage(f"draw 'unknown' samples{tag} (executed labelling, {workers} at a time)", len(robots)) as bar:
                if early_unknown:
                    for future in as_completed(early_unknown.values()):
                        future.result()  # a failed draw raises here
                        bar.advance(1)
                else:
                    jobs = [unknown_job(r, generator_refs[r]) for r in robots]
                    run_per_robot(draw_unknown_job, jobs, workers, lambda _i, _r: bar.advance(1), pool)
            done(f"unknown{tag}", datasets=[str(d) for d in unknown_dirs])

        def intention_job(loss: str, run_name: str) -> tuple[Any, ...]:
            config = IntentionTrainConfig(
                steps=settings.intention_steps, seed=seed, loss=loss, **encoder_options(settings)
            )
            return ([data_dir / r for r in robots], config, unknown_dirs, out / "runs" / f"{run_name}{suffix}")

        @functools.cache
        def decision_settings() -> DecisionSettings:  # this seed's generators, loaded once for both spaces
            loaded = {r: Generator.load(model_folder(generator_refs[r], registry_uri)[0]) for r in robots}
            return DecisionSettings(world, loaded, dict(generator_refs), seed=seed)

        def calibrate(ref: str, aliases: list[str]):
            """Pair calibration, then each robot's aligned threshold on decisions in the team world (the best of K
            of its own generator's candidates, executed: `decision_calibration`)."""
            heldout = [heldout_dir / r for r in robots]
            return register_calibrated_bundle(
                ref, heldout, unknown_dirs, registry_uri=registry_uri, aliases=aliases, seed=seed,
                decisions=decision_settings(),
            )  # fmt: skip

        # 5. the intention space, trained jointly on every robot's labelled data plus the unknown samples, side by
        # side with the ablation's: the same data and steps under the paper's loss
        jobs = {}
        if not (intention_reused := have(f"intention{tag}", reused)):
            jobs["intention"] = intention_job("improved", "intention")
        if not (paper_reused := have(f"paper_loss{tag}", reused)):
            jobs["paper_loss"] = intention_job("paper", "intention-paper-loss")
        paper_ref = None
        if jobs:
            names = " and the paper's loss (ablation)" if "paper_loss" in jobs else ""
            with stage(f"train the intention space{tag}{names}", len(jobs)) as bar:
                trained = run_per_robot(
                    train_intention_job, list(jobs.values()), workers, lambda _i, _r: bar.advance(1), pool
                )
            outcomes = dict(zip(jobs, trained, strict=True))
            if "intention" in outcomes:
                outcome = register_trained(outcomes["intention"], registry_uri, aliases=[f"candidate{suffix}"])
                done(f"intention{tag}", ref=outcome.model_ref, loss=outcome.final_loss)
            if "paper_loss" in outcomes:
                paper_ref = register_trained(outcomes["paper_loss"], registry_uri).model_ref

        # 6. per-robot thresholds calibrated on the held-out datasets; seed 0's version becomes `production`. A
        # bundle calibrated before calibration stored the held-out intents (for the intent check), or before its
        # instruction cuts were fitted on every label level, is calibrated again (CALIBRATION_MARKS).
        calibrated_reused = have(f"calibrate{tag}", intention_reused) and calibrated_now(state[f"calibrate{tag}"])
        if not calibrated_reused:
            with stage(f"calibrate thresholds on held-out data and decisions{tag}", 1) as bar:
                calibrated = calibrate(state[f"intention{tag}"]["ref"], ["production" if k == 0 else f"seed{k}"])
                bar.advance(1)
            done(
                f"calibrate{tag}",
                ref=f"models:/{INTENTION_MODEL}/{calibrated.version.version}",
                thresholds=calibrated.thresholds.to_dict(),
                **CALIBRATED_NOW,
            )

        # 6b. the ablation's intention space, calibrated the same way (again from its calibrated version, when that
        # was calibrated by an older calibration)
        paper_reused = paper_reused and calibrated_now(state[f"paper_loss{tag}"])
        if not paper_reused:
            with stage(f"calibrate the paper's-loss intention space{tag} (ablation)", 1) as bar:
                calibrated = calibrate(paper_ref or state[f"paper_loss{tag}"]["ref"], [f"ablation-paper-loss{suffix}"])
                bar.advance(1)
            done(
                f"paper_loss{tag}",
                ref=f"models:/{INTENTION_MODEL}/{calibrated.version.version}",
                **CALIBRATED_NOW,
            )
        refs = generator_refs, state[f"calibrate{tag}"]["ref"], state[f"paper_loss{tag}"]["ref"]
        return *refs, bool(calibrated_reused and paper_reused)

    # One pool for every seed's per-robot stages and the evaluation's background parts: its workers import this module
    # once, not once per stage.
    with worker_pool(workers) as pool:
        trained_seeds = [train_seed(k) for k in range(settings.seeds)]
        generator_refs, bundle_ref, _, seed0_reused = trained_seeds[0]

        # 7. the team-to-team evaluation (Tables 1-2), the latent metrics (Tables 3-5) and the ablations, redone when
        # a stage before it was (a bundle calibrated again): the report must be of these models
        report_dir = out / "report"
        models = [bundle for _, bundle, _, _ in trained_seeds]
        if not have("evaluate", all(reused for *_, reused in trained_seeds), report_dir / "report.md"):
            request = EvalRequest(
                what="all",
                models=models,
                seeds=list(range(settings.seeds)),
                out=report_dir,
                seed_generators={k: refs for k, (refs, *_) in enumerate(trained_seeds)},
                scenarios=settings.scenarios,
                candidates=settings.candidates,
                rules=settings.rules,
                registry_uri=registry_uri,
                world_seed=settings.seed,
                situation_runs=settings.situation_runs,
                paper_loss_models=[paper for _, _, paper, _ in trained_seeds],
                heldout=[heldout_dir / r for r in robots],
            )
            _, summary = run_evaluation(request, stage, pool)
            done("evaluate", report=str(report_dir / "report.md"), summary=summary, models=models)

    # 8. a Rerun recording of one team rollout
    recording = out / "team-rollout.rrd"
    # Redone when seed 0's bundle or generators were (calibrated again): the recording is of the models in the report.
    if not have("rollout", seed0_reused, recording):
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
                rules=settings.rules,
            )
            bar.advance(1)
        done("rollout", recording=str(recording), scenarios=str(scenario_file), model=bundle_ref)

    return QuickstartResult(out, {k: v for k, v in state.items() if k != "settings"}, ledger.ran)
