"""`iail eval`: the paper's evaluation protocols, both baselines and the latent metrics, reported beside the paper."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from cli.common import (
    AllocationOpt,
    ChainCheckOpt,
    ConsensusOpt,
    ExactFirstOpt,
    IailTyper,
    IntentCheckOpt,
    JsonFlag,
    MinPassingOpt,
    PickConsensusOpt,
    console,
    print_json,
    progress_bar,
)
from iail_data.errors import IailError

app = IailTyper(help="Evaluate intention bundles: monitoring, picking and team protocols, latent metrics, report.")

ModelOpt = Annotated[
    list[str],
    typer.Option("--model", help="Intention bundle (models:/NAME@ALIAS or a folder); repeat once per training seed."),
]
OutOpt = Annotated[Path, typer.Option("--out", help="Report folder (report.md, results.json, figures/).")]
DataOpt = Annotated[
    list[Path] | None, typer.Option("--data", help="Each robot's labelled dataset, for the baselines (repeat).")
]
GenOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--generator",
        help="ROBOT=REF: a generator other than the registry's production one; SEED:ROBOT=REF: one training seed's "
        "own (repeat).",
    ),
]
SeedOpt = Annotated[list[int] | None, typer.Option("--seed", help="Training seed of each --model, in order.")]
MethodsOpt = Annotated[str, typer.Option("--methods", help="Comma-separated: iail,density,description.")]
RunsOpt = Annotated[int, typer.Option("--runs", help="Runs per pair and seed (the paper: 500).")]
ScenOpt = Annotated[int, typer.Option("--scenarios", help="Team-world scenarios (the paper: 30).")]
CandOpt = Annotated[int, typer.Option("--candidates", help="Generator samples per decision.")]
WorldSeedOpt = Annotated[int, typer.Option("--world-seed", help="Seeds demonstrations, start states, scenarios.")]
SituationRunsOpt = Annotated[
    int, typer.Option("--situation-runs", help="Rollouts of each of Fig. 3D's situations per seed (team world).")
]
StepsOpt = Annotated[int | None, typer.Option("--baseline-steps", help="Training steps of each baseline model.")]
UriOpt = Annotated[str | None, typer.Option("--registry-uri", help="Model registry (default: IAIL_HOME's).")]
PaperLossOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--paper-loss-model", help="Bundle trained with the paper's loss, for the ablation (one per --model)."
    ),
]
HeldoutOpt = Annotated[
    list[Path] | None,
    typer.Option("--heldout", help="Held-out simulated dataset: execute its robot's generator there (repeat)."),
]
AttachOpt = Annotated[bool, typer.Option("--attach/--no-attach", help="Tag the registry versions with the results.")]
WorkersOpt = Annotated[
    int | None,
    typer.Option(
        "--workers",
        min=1,
        help="2 or more: the ablations and the generators' check (--heldout) run in worker processes "
        "beside the protocols; 1: everything in this process. Default: 2 on a machine with 2 cores or more. Changes "
        "the time taken, not the results.",
        show_default=False,
    ),
]


def _generators(values: list[str] | None) -> tuple[dict[str, str], dict[int, dict[str, str]]]:
    """`ROBOT=REF` for every seed, `SEED:ROBOT=REF` for one training seed's own generator."""
    shared: dict[str, str] = {}
    per_seed: dict[int, dict[str, str]] = {}
    for value in values or []:
        target, sep, ref = value.partition("=")
        seed, colon, robot = target.rpartition(":")
        if not sep or not robot or not ref or (colon and not seed.isdigit()):
            raise IailError(f"--generator {value!r}: use ROBOT=REF, or SEED:ROBOT=REF for one seed")
        if colon:
            per_seed.setdefault(int(seed), {})[robot] = ref
        else:
            shared[robot] = ref
    return shared, per_seed


def _run(what: str, options: dict) -> None:
    """`options`: the command's parameters by name (see `_command`), so that they are listed once, in its signature."""
    from iail_models.evaluation.runner import EvalRequest, run_evaluation
    from iail_models.imitation.decision_rules import DecisionRules
    from iail_models.parallel import default_workers, worker_pool

    o = options
    generators, seed_generators = _generators(o["generator"])
    request = EvalRequest(
        what=what,
        models=list(o["model"]),
        out=o["out"],
        seeds=list(o["seed"] or []),
        data=list(o["data"] or []),
        generators=generators,
        seed_generators=seed_generators,
        methods=[m.strip() for m in o["methods"].split(",") if m.strip()],
        runs=o["runs"],
        scenarios=o["scenarios"],
        candidates=o["candidates"],
        world_seed=o["world_seed"],
        situation_runs=o["situation_runs"],
        rules=DecisionRules(
            o["consensus"],
            o["intent_check"],
            o["min_passing"],
            o["allocation"],
            o["exact_first"],
            o["chain_check"],
            o["pick_consensus"],
        ),
        baseline_steps=o["baseline_steps"],
        registry_uri=o["registry_uri"],
        attach=o["attach"],
        paper_loss_models=list(o["paper_loss_model"] or []),
        heldout=list(o["heldout"] or []),
    )
    as_json = o["as_json"]
    # The background parts are three jobs (`run_evaluation`: the ablations in halves, the check): 2 workers share them.
    with worker_pool(o["workers"] or default_workers(2)) as pool:
        files, summary = run_evaluation(
            request, lambda desc, total: progress_bar(desc, total, enabled=not as_json), pool
        )
    if as_json:
        print_json(summary)
        return
    console.print(f"report: {files.report}")
    for key, value in summary.items():
        if key not in ("report", "figures", "attached_to"):
            console.print(f"  {key} = {value}")
    if summary.get("attached_to"):
        console.print(f"results attached to {', '.join(summary['attached_to'])}")


def _command(what: str, doc: str):
    def command(
        model: ModelOpt,
        out: OutOpt,
        data: DataOpt = None,
        generator: GenOpt = None,
        seed: SeedOpt = None,
        methods: MethodsOpt = "iail,density,description",
        runs: RunsOpt = 500,
        scenarios: ScenOpt = 30,
        candidates: CandOpt = 256,
        world_seed: WorldSeedOpt = 0,
        situation_runs: SituationRunsOpt = 10,
        consensus: ConsensusOpt = 1,
        intent_check: IntentCheckOpt = False,
        exact_first: ExactFirstOpt = False,
        chain_check: ChainCheckOpt = False,
        pick_consensus: PickConsensusOpt = None,
        min_passing: MinPassingOpt = 1,
        allocation: AllocationOpt = "best-v",
        baseline_steps: StepsOpt = None,
        registry_uri: UriOpt = None,
        attach: AttachOpt = True,
        paper_loss_model: PaperLossOpt = None,
        heldout: HeldoutOpt = None,
        workers: WorkersOpt = None,
        as_json: JsonFlag = False,
    ) -> None:
        _run(what, dict(locals()))

    command.__doc__ = doc
    command.__name__ = what
    return command


app.command("monitoring")(
    _command("monitoring", "All 16 monitoring-world pairs: IAIL against both baselines (Fig. 4C-D, tables S3-S4).")
)
app.command("picking")(
    _command("picking", "All 9 picking-world pairs: IAIL against both baselines (Fig. 5C-D, tables S5-S6).")
)
app.command("team")(_command("team", "The team world's scenarios under every seed (Tables 1 and 2)."))
app.command("latent")(_command("latent", "Latent intention space on held-out trajectories (Tables 3-5, fig. S5)."))
app.command("ablations")(
    _command(
        "ablations",
        "Team-world ablations: fixed vs calibrated thresholds, noise levels, the paper's loss (--paper-loss-model).",
    )
)
app.command("all")(_command("all", "Every evaluation the bundles' robots cover, in one report."))
