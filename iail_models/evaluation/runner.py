"""`iail eval` end to end: load each seed's models, run the requested protocols, write the report, tag the registry.

`what` is monitoring | picking | team | latent | all. "all" runs every evaluation whose robots the given bundles
cover: a bundle trained on the monitoring world's four robots gets the monitoring protocol, one on the team world's
seven robots gets the team protocol and the latent metrics, and so on.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field, replace
from itertools import zip_longest
from pathlib import Path
from typing import Any

import numpy as np

from iail_data.errors import IailError
from iail_data.robot_spec import get_robot_spec
from iail_data.sim.loader import load_world
from iail_data.sim.situations import load_situations
from iail_data.trajectory import load_trajectories
from iail_models.evaluation import paper_numbers as paper
from iail_models.evaluation.ablations import AblationRow, run_team_ablations, team_ablation_variants
from iail_models.evaluation.candidate_audit import AUDIT_RUNS, audit_candidates
from iail_models.evaluation.generator_quality import GeneratorQuality, generator_quality
from iail_models.evaluation.latent_metrics import latent_metrics, summarise_seeds, task_key, tsne_projection
from iail_models.evaluation.protocols import (
    ProtocolConfig,
    held_out_latent_set,
    run_team_protocol,
    run_team_step_protocol,
    run_world_protocol,
    team_cases,
)
from iail_models.evaluation.report import ReportFiles, ReportInputs, TsneMap, highlighted_average, write_report
from iail_models.evaluation.scores import METHODS
from iail_models.evaluation.seed_models import BaselineSettings, build_seed_models, load_robot_datasets
from iail_models.evaluation.situations import run_situations
from iail_models.evaluation.team_ceiling import expert_plan_ceiling
from iail_models.evaluation.team_metrics import (
    instruction_agreement,
    instruction_agreement_by_scenario,
    step_table,
    team_tables,
)
from iail_models.imitation.association import MOST_PASSING
from iail_models.imitation.decision_rules import PAPERS, DecisionRules
from iail_models.imitation.from_registry import build_imitator, load_learner_generators
from iail_models.imitation.intent_check import KNOWN_INTENTS
from iail_models.loading import load_bundle
from iail_models.threads import single_thread

WHATS = ("monitoring", "picking", "team", "latent", "ablations", "all")
WORLD_PAIRS = {"monitoring": paper.MONITOR_PAIRS, "picking": paper.PICKING_PAIRS}

Stage = Callable[[str, int], AbstractContextManager[Any]]  # (description, total) -> a bar with .advance()


def no_progress(description: str, total: int) -> AbstractContextManager[Any]:
    class _Silent:
        def advance(self, n: int = 1) -> None:
            return None

    return nullcontext(_Silent())


@dataclass
class EvalRequest:
    what: str
    models: list[str]  # one intention bundle per training seed
    out: Path
    command: str = ""  # how to reproduce the report; built from the fields below when empty
    seeds: list[int] = field(default_factory=list)  # defaults to 0..len(models)-1
    data: list[Path] = field(default_factory=list)
    generators: dict[str, str] = field(default_factory=dict)  # robot -> generator, for every seed
    # seed -> robot -> generator: each training seed's own generators (over `generators`, then the registry's
    # production ones), so that seeds differ in everything they trained, not only the intention space
    seed_generators: dict[int, dict[str, str]] = field(default_factory=dict)
    methods: list[str] = field(default_factory=lambda: list(METHODS))
    runs: int = paper.RUNS_PER_PAIR
    scenarios: int = paper.TEAM_SCENARIOS
    candidates: int = 256
    world_seed: int = 0
    baseline_steps: int | None = None
    registry_uri: str | None = None
    attach: bool = True
    paper_loss_models: list[str] = field(default_factory=list)  # the ablation's bundles, one per seed
    heldout: list[Path] = field(default_factory=list)  # held-out simulated datasets: the generators' check
    situation_runs: int = 10  # rollouts of each Fig. 3D situation per seed
    rules: DecisionRules = PAPERS  # how IAIL's imitators decide (`DecisionRules`)

    def reproduce_command(self) -> str:
        """The exact `iail eval` command line that asks for this evaluation again."""
        import shlex

        args = ["iail", "eval", self.what]
        for ref in self.models:
            args += ["--model", str(ref)]
        for seed in self.seeds:
            args += ["--seed", str(seed)]
        for root in self.data:
            args += ["--data", str(root)]
        for robot, ref in sorted(self.generators.items()):
            args += ["--generator", f"{robot}={ref}"]
        for seed, refs in sorted(self.seed_generators.items()):
            args += [x for robot, ref in sorted(refs.items()) for x in ("--generator", f"{seed}:{robot}={ref}")]
        args += [
            "--methods",
            ",".join(self.methods),
            "--runs",
            str(self.runs),
            "--scenarios",
            str(self.scenarios),
            "--candidates",
            str(self.candidates),
            "--world-seed",
            str(self.world_seed),
            "--situation-runs",
            str(self.situation_runs),
            *self.rules.options(),
        ]
        if self.baseline_steps is not None:
            args += ["--baseline-steps", str(self.baseline_steps)]
        for ref in self.paper_loss_models:
            args += ["--paper-loss-model", str(ref)]
        for root in self.heldout:
            args += ["--heldout", str(root)]
        if self.registry_uri:
            args += ["--registry-uri", self.registry_uri]
        return shlex.join(args + ["--out", str(self.out)])

    def training_seeds(self) -> list[int]:
        """The training seed of each model, in order: those given, else 0, 1, ..."""
        return list(self.seeds) or list(range(len(self.models)))

    def generators_for(self, seed: int) -> dict[str, str]:
        """The generators named for one training seed: its own, then those given for every seed."""
        return {**self.generators, **self.seed_generators.get(seed, {})}

    def check(self) -> None:
        if self.what not in WHATS:
            raise IailError(f"evaluation {self.what!r}: use one of {', '.join(WHATS)}")
        if not self.models:
            raise IailError("no model: pass --model REF (one intention bundle per training seed)")
        if self.seeds and len(self.seeds) != len(self.models):
            raise IailError(f"{len(self.seeds)} --seed values for {len(self.models)} --model references")
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown or "iail" not in self.methods:
            raise IailError(f"--methods {','.join(self.methods)}: must include iail, from {', '.join(METHODS)}")
        stray = sorted(set(self.seed_generators) - set(self.training_seeds()))
        if stray:
            raise IailError(f"--generator {stray[0]}:ROBOT=REF: seed {stray[0]} is not the seed of any --model")
        if self.situation_runs < 1:
            raise IailError(f"--situation-runs must be >= 1 (got {self.situation_runs})")
        if self.runs < 2 or self.scenarios < 1:
            raise IailError(f"--runs must be >= 2 and --scenarios >= 1 (got {self.runs} and {self.scenarios})")
        if self.paper_loss_models and len(self.paper_loss_models) != len(self.models):
            raise IailError(
                f"{len(self.paper_loss_models)} --paper-loss-model references for {len(self.models)} --model references"
            )


def _worlds_for(what: str, robots: set[str]) -> list[str]:
    if what != "all":
        return [what]
    out = [w for w, pairs in WORLD_PAIRS.items() if {r for p in pairs for r in p} <= robots]
    team = set(paper.TEAM_DEMONSTRATORS + paper.TEAM_LEARNERS)
    if team <= robots:
        out += ["team", "latent", "ablations"]
    if not out:
        raise IailError(f"the bundle's robots ({', '.join(sorted(robots))}) cover none of the evaluation worlds")
    return out


def run_evaluation(
    request: EvalRequest, stage: Stage = no_progress, pool: Executor | None = None
) -> tuple[ReportFiles, dict[str, Any]]:
    """Run what `request` asks for and write the report into `request.out`; returns the files and a summary.

    With `pool` (`iail_models.parallel.worker_pool`, as the quickstart's), the ablations and the generators' check,
    which need no other part's results, run in its workers while this process runs the protocols."""
    request.check()
    seeds = request.training_seeds()
    first = load_bundle(request.models[0], registry_uri=request.registry_uri)
    parts = _worlds_for(request.what, set(first.robots))
    intent_checkable = bool(first.extra.get(KNOWN_INTENTS))
    # With a pool, its workers run the ablations and the generators' check while this process, on one torch thread
    # (two threads beside busy workers contend on 2 cores), runs the protocols.
    ablation_jobs: list[Future] = []
    generators_job: Future | None = None
    threads = nullcontext()
    if pool is not None:
        if "ablations" in parts:
            # Two halves of the variants, so that both workers run ablations while the generators' check waits for
            # the first to finish: the ablations are most of the background work (at 4,096 candidates, 30 s a variant).
            ablation_jobs = [pool.submit(_ablation_rows, request, intent_checkable, share=(k, 2)) for k in range(2)]
        if request.heldout:
            generators_job = pool.submit(check_generators, request)
        if ablation_jobs or generators_job:
            threads = single_thread()
    inputs = ReportInputs(command=request.command or request.reproduce_command(), seeds=seeds)
    with threads:
        _run_protocols(request, parts, inputs, seeds, first, stage)
    if "ablations" in parts:
        for seed, ref in zip(seeds, request.paper_loss_models, strict=False):
            inputs.models[f"seed {seed} paper-loss bundle (ablation)"] = str(ref)
    ablations: list[AblationRow] = []
    generators: list[GeneratorQuality] = []
    if ablation_jobs or generators_job:
        with stage("ablations and the generators' check (in workers, beside the protocols)", 1) as bar:
            halves = [job.result() for job in ablation_jobs]
            if generators_job is not None:
                generators = generators_job.result()
            bar.advance(1)
        # variants[0::2] and variants[1::2] back in the variants' order
        ablations = [row for pair in zip_longest(*halves) for row in pair if row is not None]
    if "ablations" in parts and not ablation_jobs:
        ablations = _ablation_rows(request, intent_checkable, stage)
    if request.heldout and generators_job is None:
        generators = check_generators(request, stage, first)
    inputs.ablations, inputs.generators = ablations, generators
    files = write_report(inputs, request.out)
    summary = summarise(inputs, files)
    if request.attach:
        summary["attached_to"] = attach_results(request.models, summary, request.registry_uri)
    return files, summary


def _run_protocols(
    request: EvalRequest, parts: list[str], inputs: ReportInputs, seeds: list[int], first, stage: Stage
) -> None:
    """Every part but the ablations and the generators' check, into `inputs`; `first` is the first seed's bundle."""
    rules = request.rules
    if rules.consensus > 1:
        inputs.notes.append(
            f"IAIL executes the mean of {rules.consensus} of the chosen robot's best passing candidates, those "
            f"nearest their medoid (`--consensus {rules.consensus}`), not its best alone; the ablations' argmax row "
            "is the paper's Eq. 10."
        )
    if rules.intent_check:
        inputs.notes.append(
            "IAIL passes only candidates that read as the demonstration's intent (`--intent-check`, not the paper's); "
            "the ablations' row without it is the paper's Eq. 8."
        )
    if rules.min_passing > 1:
        inputs.notes.append(
            f"A learner takes part in a decision only when at least {rules.min_passing} of its candidates pass "
            f"(`--min-passing {rules.min_passing}`, not the paper's); the ablations' row without it lets one do."
        )
    if rules.allocation == MOST_PASSING:
        inputs.notes.append(
            "Eq. 11 gives each step to the learner with the most passing candidates, then its best V "
            "(`--allocation most-passing`, not the paper's); the ablations' row with the best V over all learners is."
        )
    if rules.exact_first:
        inputs.notes.append(
            "Where a demonstration picks an item, only candidates read as picking that item itself take part unless no "
            "learner has enough of them, then its class's (`--exact-first`, not the paper's); the ablations' row "
            "without it passes the class's alike. So a pick's equivalent instruction names the item's colour and "
            'material too ("pick up a white paper cup"), not only its class.'
        )
    if rules.chain_check:
        inputs.notes.append(
            "A demonstrated pick goes only to a learner that can carry it on to the delivery the demonstration shows "
            "later, by what each learner's calibration data shows it doing (`--chain-check`, not the paper's); the "
            "ablations' row without it lets any learner pick."
        )
    if rules.pick_consensus is not None:
        at_picks = "its best candidate" if rules.pick_consensus == 1 else f"the mean of {rules.pick_consensus}"
        inputs.notes.append(
            f"Where the demonstration reads as a pick, the chosen robot executes {at_picks} instead "
            f"(`--pick-consensus {rules.pick_consensus}`, not the paper's); the ablations' row with one consensus at "
            "every step is without it."
        )
    settings = BaselineSettings()
    if request.baseline_steps is not None:
        settings = BaselineSettings(
            density=replace(settings.density, steps=request.baseline_steps),
            description=replace(settings.description, steps=request.baseline_steps),
        )
    config = ProtocolConfig(runs=request.runs, candidates=request.candidates, world_seed=request.world_seed)
    for kind in ("monitoring", "picking"):
        if kind not in parts:
            continue
        world = load_world(kind)
        pairs = WORLD_PAIRS[kind]
        datasets = None
        if any(m != "iail" for m in request.methods):
            datasets = load_robot_datasets(request.data, world.robots) if request.data else None
        per_seed = []
        with stage(f"{kind}: models", len(seeds)) as bar:
            for seed, ref in zip(seeds, request.models, strict=True):
                models, versions = build_seed_models(
                    seed,
                    ref,
                    world.robots,
                    pairs,
                    request.methods,
                    datasets,
                    request.generators_for(seed),
                    request.registry_uri,
                    settings,
                    rules=rules,
                )
                per_seed.append(models)
                inputs.models.update(versions)
                bar.advance(1)
        with stage(f"{kind}: {len(pairs)} pairs x {request.runs} runs x {len(seeds)} seeds", len(pairs)) as bar:
            scores = run_world_protocol(
                world,
                pairs,
                per_seed,
                config,
                request.methods,
                on_pair=lambda _p: bar.advance(1),
                versions=inputs.models,
            )
        setattr(inputs, kind, scores)
        if per_seed[0].imitator is not None:
            with stage(f"{kind}: every candidate executed, first seed ({len(pairs)} pairs)", 1) as bar:
                runs = min(AUDIT_RUNS, request.runs)
                inputs.audits[kind] = audit_candidates(
                    world, pairs, per_seed[0].imitator, request.candidates, request.world_seed, runs, seeds[0]
                )
                bar.advance(1)
    if "team" in parts:
        world = load_world("team")
        learners = list(world.file.teams["learner"])
        imitators = {}
        for seed, ref in zip(seeds, request.models, strict=True):
            generators = request.generators_for(seed)
            imitators[seed], _ = build_imitator(ref, learners, generators, request.registry_uri, rules=rules)
            inputs.thresholds[seed] = {"learners": learners, **imitators[seed].thresholds.to_dict()}
            inputs.models[f"seed {seed} intention bundle"] = str(ref)
            for robot in learners:
                inputs.models[f"seed {seed} generator {robot}"] = str(generators.get(robot, f"iail-generator-{robot}"))
        cases = team_cases(world, request.scenarios, request.world_seed)
        with stage(f"team: {request.scenarios} scenarios x {len(seeds)} seeds", request.scenarios) as bar:
            outcomes = run_team_protocol(
                world,
                imitators,
                request.scenarios,
                request.world_seed,
                request.candidates,
                on_scenario=lambda _k: bar.advance(1),
                cases=cases,
            )
        inputs.team = team_tables(outcomes, learners)
        inputs.team.tracking_gain = world.tracking_gain
        with stage(f"team: the expert-plan ceiling, {request.scenarios} scenarios", 1) as bar:
            inputs.team.expert_plan_ceiling = expert_plan_ceiling(world, request.scenarios, request.world_seed)
            bar.advance(1)
        with stage(f"team: each step on its own, {request.scenarios} scenarios", 1) as bar:
            alone = run_team_step_protocol(
                world, imitators, request.scenarios, request.world_seed, request.candidates, cases=cases
            )
            inputs.team.steps_alone = step_table(alone, order=list(inputs.team.steps))
            inputs.team.instruction_agreement = instruction_agreement(alone)
            inputs.team.instruction_agreement_imitated = instruction_agreement(alone, imitated_only=True)
            inputs.team.instruction_agreement_scenarios = instruction_agreement_by_scenario(alone)
            bar.advance(1)
        situations = load_situations()
        with stage(f"team: Fig. 3D's situations x {request.situation_runs} runs", len(situations)) as bar:
            for scenario in situations:
                inputs.team.situations += run_situations(
                    world, imitators, [scenario], request.situation_runs, request.candidates
                )
                bar.advance(1)
    if "latent" in parts:
        world = load_world("team")
        per_seed, tsne = [], None
        with stage("latent: held-out embeddings", len(seeds)) as bar:
            for seed, ref in zip(seeds, request.models, strict=True):
                bundle = first if seed == seeds[0] else load_bundle(ref, registry_uri=request.registry_uri)
                robots = [r for r in world.robots if r in bundle.motion_encoders]
                latent = held_out_latent_set(world, bundle.encode_motion, robots, seed=request.world_seed + 1000)
                per_seed.append(latent_metrics(latent))
                if tsne is None:
                    tsne = TsneMap(
                        tsne_projection(latent.embeddings, seed=request.world_seed),
                        list(latent.robots),
                        [task_key(i, "class") for i in latent.intents],
                    )
                inputs.models.setdefault(f"seed {seed} intention bundle", str(ref))
                bar.advance(1)
        inputs.latent = summarise_seeds(per_seed)
        inputs.tsne = tsne


def _ablation_rows(
    request: EvalRequest, intent_checkable: bool, stage: Stage = no_progress, share: tuple[int, int] = (0, 1)
) -> list[AblationRow]:
    """The team protocol once per ablation variant (`team_ablation_variants`); module-level, so that a worker can run
    it. `intent_checkable`: the bundles carry the intents to check by (calibrated ones), needed by the row without
    the check. `share` (k, n): only every n-th variant from the k-th, so that n workers can split them."""
    world = load_world("team")
    learners = list(world.file.teams["learner"])
    seeds = request.training_seeds()

    def build(seed: int, ref: str, mode: str, rules: DecisionRules):
        generators = request.generators_for(seed)
        return build_imitator(ref, learners, generators, request.registry_uri, threshold_mode=mode, rules=rules)[0]

    variants = team_ablation_variants(
        world, request.models, request.rules, intent_checkable=intent_checkable,
        paper_loss_models=request.paper_loss_models,
    )[share[0] :: share[1]]  # fmt: skip
    with stage(f"ablations: {len(variants)} variants x {request.scenarios} team scenarios", len(variants)) as bar:
        return run_team_ablations(
            world, build, variants, seeds, request.scenarios, request.world_seed, request.candidates,
            on_variant=lambda _n: bar.advance(1),
        )  # fmt: skip


def check_generators(request: EvalRequest, stage: Stage = no_progress, bundle=None) -> list[GeneratorQuality]:
    """Each held-out dataset's robot's generator (given, or the registry's production one), executed at its states;
    with `bundle` (the first seed's intention bundle; loaded here when not given and the request has models),
    association's choice among the samples too."""
    if bundle is None and request.models:
        bundle = load_bundle(request.models[0], registry_uri=request.registry_uri)
    out = []
    with stage(
        f"generators: prior samples at held-out states of {len(request.heldout)} datasets", len(request.heldout)
    ) as bar:
        for root in request.heldout:
            robot = load_trajectories(root).robot
            world_name = get_robot_spec(robot).world
            if world_name is None:
                raise IailError(f"--heldout {root}: robot {robot!r} belongs to no simulated world to execute in")
            world = load_world(world_name)
            first_seed = request.training_seeds()[0]  # the seed whose bundle `bundle` is
            generators = request.generators_for(first_seed)
            generator = load_learner_generators([robot], generators, request.registry_uri)[robot]
            knows = bundle is not None and robot in bundle.robots
            out.append(
                generator_quality(generator, root, world, seed=request.world_seed, bundle=bundle if knows else None)
            )
            bar.advance(1)
    return out


def summarise(inputs: ReportInputs, files: ReportFiles) -> dict[str, Any]:
    """The headline numbers (what `--json` prints and what the registry gets as tags)."""
    out: dict[str, Any] = {"report": str(files.report), "figures": [str(p) for p in files.figures]}
    for scores in (inputs.monitoring, inputs.picking):
        if scores is None:
            continue
        for baseline in (m for m in scores.methods if m != "iail"):
            avg = highlighted_average(scores, baseline)
            out[f"{scores.world}.{baseline}.mean_delta"] = round(avg.mean, 4)
            out[f"{scores.world}.{baseline}.paper_mean_delta"] = paper.paper_average(scores.world, baseline).mean
    if inputs.team is not None:
        rows = {r.name: r for r in inputs.team.table1}
        out["team.task_success"] = round(rows["Task success"].rate, 4)
        out["team.best_adaptation"] = round(rows["Best adaptation"].rate, 4)
        out["team.feasible_assignments"] = round(inputs.team.feasible_assignment_rate, 4)
        out["team.executed_assignments"] = round(inputs.team.executed_assignment_rate, 4)
        if inputs.team.expert_plan_ceiling is not None and inputs.team.expert_plan_ceiling.rate is not None:
            out["team.expert_plan_ceiling"] = round(inputs.team.expert_plan_ceiling.rate, 4)
        if inputs.team.instruction_agreement is not None:
            out["team.instruction_agreement"] = round(inputs.team.instruction_agreement, 4)
        if inputs.team.instruction_agreement_imitated is not None:
            out["team.instruction_agreement_imitated"] = round(inputs.team.instruction_agreement_imitated, 4)
        if inputs.team.instruction_agreement_scenarios is not None:
            out["team.instruction_agreement_scenarios"] = round(inputs.team.instruction_agreement_scenarios, 4)
        for result in inputs.team.situations:
            out[f"team.situation.{result.id}"] = round(result.rate, 4)
    for g in inputs.generators or []:
        out[f"generator.{g.robot}.task_rate"] = round(g.task_rate, 4)
    for row in inputs.ablations or []:
        key = row.name.replace(" ", "_")
        out[f"ablation.{key}.task_success"] = round(row.task_success, 4)
        out[f"ablation.{key}.best_adaptation"] = round(row.best_adaptation, 4)
    if inputs.latent is not None:
        out["latent.separation_ratio"] = _round(inputs.latent.separation_ratio.mean)
        out["latent.alignment_ratio"] = _round(inputs.latent.alignment_ratio.mean)
    return out


def _round(value: float | None) -> float | None:
    return None if value is None or not np.isfinite(value) else round(float(value), 4)


def attach_results(models: Sequence[str], summary: dict[str, Any], registry_uri: str | None) -> list[str]:
    """Tag every registry model version evaluated with the headline numbers; folders are left alone."""
    from iail_models.registry.models import ModelRegistry

    tagged = []
    tags = {f"iail.eval.{k}": str(v) for k, v in summary.items() if k not in ("figures",)}
    for ref in models:
        if not str(ref).startswith("models:/"):
            continue
        ModelRegistry(uri=registry_uri).set_tags(str(ref), tags)
        tagged.append(str(ref))
    return tagged
