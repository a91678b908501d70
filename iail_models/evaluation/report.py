"""The evaluation report: `report.md` with every table beside the paper's number, the PNG figures, `results.json`.

The report is built in a temporary directory next to the target and renamed into place, so a failed run leaves the
previous report (or none), never half of one. It holds no timestamps: the same scores give the same bytes.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from iail_data.errors import IailError
from iail_models.evaluation import figures
from iail_models.evaluation import paper_numbers as paper
from iail_models.evaluation.ablations import AblationRow
from iail_models.evaluation.candidate_audit import CandidateAudit
from iail_models.evaluation.generator_quality import GeneratorQuality
from iail_models.evaluation.latent_metrics import SeedStat, SeedSummary
from iail_models.evaluation.paper_numbers import Pair
from iail_models.evaluation.scores import BASELINES, WorldScores, summarise_runs
from iail_models.evaluation.statistics import (
    AverageDifference,
    PairComparison,
    average_difference,
    compare_scores,
    format_number,
    format_p,
)
from iail_models.evaluation.team_metrics import RANKED_CANDIDATES, TeamTables
from iail_models.imitation.thresholds import ALIGNED_ON_PAIRS, Thresholds

SUPPLEMENT_TABLES = {
    ("monitoring", "density"): "S3",
    ("monitoring", "description"): "S4",
    ("picking", "density"): "S5",
    ("picking", "description"): "S6",
}


def highlighted_pairs(world: str, baseline: str) -> tuple[Pair, ...]:
    """The pairs the paper averages over for this world and baseline."""
    return paper.paper_average(world, baseline).pairs


def world_statistics(scores: WorldScores, baseline: str) -> dict[Pair, PairComparison]:
    """Welch's test of IAIL against `baseline` on every pair of the world (tables S3-S6)."""
    return {p: compare_scores(scores.get("iail", p).scores, scores.get(baseline, p).scores) for p in scores.pairs}


def highlighted_average(scores: WorldScores, baseline: str) -> AverageDifference:
    """The unweighted average Delta over the paper's highlighted pairs for this world and baseline."""
    rows = world_statistics(scores, baseline)
    return average_difference([rows[p] for p in highlighted_pairs(scores.world, baseline) if p in rows])


def ranking_ceiling(scores: WorldScores, audits: list[CandidateAudit], baseline: str) -> float | None:
    """The average Delta over `baseline`'s highlighted pairs that a perfect ranking of IAIL's candidates would reach:
    each run right wherever some candidate is (the audit's `offered`, its score 1) and inactive elsewhere (0). With
    the baseline as measured, a goal above it cannot be met by choosing better among these candidates, only by
    better candidates (or a weaker baseline). None when the audit lacks a highlighted pair."""
    offered = {Pair(a.demonstrator, a.learner): a.offered for a in audits}
    marked = [p for p in highlighted_pairs(scores.world, baseline) if p in scores.pairs]
    if not marked or any(p not in offered for p in marked):
        return None
    return float(np.mean([offered[p] - np.mean(scores.get(baseline, p).scores) for p in marked]))


@dataclass
class TsneMap:
    coords: np.ndarray
    robots: list[str]
    tasks: list[str]


@dataclass
class ReportInputs:
    """Everything one report shows; any part may be missing (`iail eval monitoring` has only the monitoring part)."""

    command: str
    seeds: list[int]
    models: dict[str, str] = field(default_factory=dict)  # role -> registry reference, "iail seed 0" -> "team@3"
    monitoring: WorldScores | None = None
    picking: WorldScores | None = None
    team: TeamTables | None = None
    latent: SeedSummary | None = None
    tsne: TsneMap | None = None
    ablations: list[AblationRow] | None = None
    generators: list[GeneratorQuality] | None = None
    # training seed -> the team's thresholds as used (`Thresholds.to_dict()` plus the learners they were used for)
    thresholds: dict[int, dict] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    # world -> every pair's candidates executed (`candidate_audit`): where the world's IAIL score is lost
    audits: dict[str, list[CandidateAudit]] = field(default_factory=dict)


@dataclass(frozen=True)
class ReportFiles:
    directory: Path
    report: Path
    results: Path
    figures: list[Path]


def _pm(stat: SeedStat | None, decimals: int = 3) -> str:
    if stat is None or stat.mean is None:
        return "-"
    return f"{stat.mean:.{decimals}f} ± {stat.sd:.{decimals}f}" if stat.n > 1 else f"{stat.mean:.{decimals}f}"


def _paper_pm(value: tuple[float, float] | None) -> str:
    return "-" if value is None else f"{value[0]:.3f} ± {value[1]:.3f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out + [""]


def _ci(low: float | None, high: float | None, decimals: int = 3) -> str:
    return "-" if low is None or high is None else f"({low:.{decimals}f}, {high:.{decimals}f})"


def _world_section(scores: WorldScores, figure_dir: Path, results: dict) -> tuple[list[str], list[Path]]:
    world = scores.world
    fig_no = {"monitoring": "4", "picking": "5"}.get(world, "")
    highlight_all = (
        {p for b in BASELINES for p in highlighted_pairs(world, b)} if world in ("monitoring", "picking") else set()
    )
    lines = [f"## {world.capitalize()} world", ""]
    lines.append(
        f"{len(scores.pairs)} ordered demonstrator → learner pairs, {scores.runs_per_pair} runs per pair and "
        f"seed, seeds {scores.seeds}: N = {len(scores.seeds) * scores.runs_per_pair} scores per pair and "
        "method (the paper: 500 runs × 3 seeds = 1500)."
    )
    lines.append("")
    files = [
        figures.score_bars(scores, figure_dir / f"{world}_scores.png", sorted(highlight_all)),
        figures.best_ratio_bars(scores, figure_dir / f"{world}_best_adaptation.png", sorted(highlight_all)),
    ]
    lines += [
        f"![Fig. {fig_no}C: scores](figures/{files[0].name})",
        "",
        f"![Fig. {fig_no}D: best adaptation](figures/{files[1].name})",
        "",
    ]
    methods = scores.methods
    header = (
        ["pair"]
        + [f"{figures.METHOD_NAMES.get(m, m)} mean ± SD" for m in methods]
        + [f"{figures.METHOD_NAMES.get(m, m)} best" for m in methods]
    )
    rows, pair_results = [], []
    for pair in scores.pairs:
        sums = {m: summarise_runs(scores.get(m, pair)) for m in methods}
        rows.append(
            [pair.label()]
            + [f"{sums[m].mean:.3f} ± {sums[m].sd:.3f}" for m in methods]
            + [f"{sums[m].best_ratio:.3f}" for m in methods]
        )
        pair_results.append(
            {"demonstrator": pair.demonstrator, "learner": pair.learner, **{m: asdict(sums[m]) for m in methods}}
        )
    lines += [f"### Scores per pair (Fig. {fig_no}C, {fig_no}D)", ""] + _table(header, rows)
    world_results: dict = {
        "pairs": pair_results,
        "seeds": scores.seeds,
        "runs_per_pair": scores.runs_per_pair,
        "statistics": {},
        "averages": {},
    }
    for baseline in (b for b in BASELINES if b in methods and "iail" in methods):
        stats_rows = world_statistics(scores, baseline)
        table = SUPPLEMENT_TABLES.get((world, baseline), "")
        marked = set(highlighted_pairs(world, baseline)) if world in ("monitoring", "picking") else set()
        lines += [
            f"### IAIL against the {baseline}-based baseline (table {table})",
            "",
            "Welch's unequal-variance t-test per pair; Δ = IAIL − baseline; Cohen's d uses the average of the "
            "two variances; **bold** pairs are the ones the paper averages over; '-' where both score sets "
            "are constant.",
            "",
        ]
        trs = []
        for pair, c in stats_rows.items():
            name = f"**{pair.label()}**" if pair in marked else pair.label()
            trs.append(
                [
                    name,
                    f"{c.delta:.3f}",
                    _ci(c.ci_low, c.ci_high),
                    format_number(c.t),
                    format_number(c.df),
                    format_p(c.p),
                    format_number(c.cohens_d),
                    _ci(c.d_ci_low, c.d_ci_high),
                ]
            )
        lines += _table(["pair", "Δ", "95% CI", "t", "df", "P", "Cohen's d", "d 95% CI"], trs)
        world_results["statistics"][baseline] = [
            {"demonstrator": p.demonstrator, "learner": p.learner, **asdict(c)} for p, c in stats_rows.items()
        ]
        if marked and all(p in stats_rows for p in marked):
            ours = highlighted_average(scores, baseline)
            ref = paper.paper_average(world, baseline)
            all_p = all(stats_rows[p].p < 0.001 for p in marked)
            lines += _table(
                ["average over highlighted pairs", "pairs", "Δ̄", "95% CI", "SD", "range", "all P < 0.001"],
                [
                    [
                        "ours",
                        str(ours.n_pairs),
                        f"{ours.mean:.2f}",
                        _ci(ours.ci_low, ours.ci_high, 2),
                        f"{ours.sd:.2f}",
                        f"{ours.minimum:.2f} to {ours.maximum:.2f}",
                        "yes" if all_p else "no",
                    ],
                    [
                        "paper",
                        str(len(ref.pairs)),
                        f"{ref.mean:.2f}",
                        _ci(*ref.ci, decimals=2),
                        f"{ref.sd:.2f}",
                        f"{ref.value_range[0]:.2f} to {ref.value_range[1]:.2f}",
                        "yes",
                    ],
                ],
            )
            if ref.note:
                lines += [f"Paper: {ref.note}.", ""]
            world_results["averages"][baseline] = {
                "ours": asdict(ours),
                "all_p_below_0.001": all_p,
                "paper": {"mean": ref.mean, "ci": ref.ci, "sd": ref.sd},
            }
    results[world] = world_results
    return lines, files


def _driver_sentence(team: TeamTables) -> str:
    if team.tracking_gain is None:
        return ""
    if team.tracking_gain == 0:
        return " Chosen motions run open loop (the world file's `driver`)."
    return f" Chosen motions run through a tracking driver, gain {team.tracking_gain:g} (the world file's `driver`)."


def _team_section(team: TeamTables, results: dict) -> list[str]:
    lines = [
        "## Team world (Tables 1 and 2)",
        "",
        f"Seeds {team.seeds}. Every learner used in some scenario: {'yes' if team.every_learner_used else 'no'}; "
        f"feasible assignments (the demonstrated step within the chosen learner's capabilities where it stood): "
        f"{team.feasible_assignment_rate:.0%} (paper 100%); executed (its motion achieved a task under the noise): "
        f"{team.executed_assignment_rate:.0%}.{_driver_sentence(team)}",
        "",
    ]
    by_name = {r.name: r for r in paper.TABLE1}
    rows = []
    for r in team.table1:
        ref = by_name.get(r.name)
        rows.append(
            [
                r.name,
                str(r.scenarios),
                f"{r.mean:.2f} ± {r.sd:.2f}",
                ", ".join(str(n) for n in r.per_seed),
                f"{r.rate:.0%}",
                f"{ref.scenarios}" if ref else "-",
                f"{ref.mean:.2f} ± {ref.sd:.2f}" if ref else "-",
                f"{ref.rate:.0%}" if ref else "-",
            ]
        )
    lines += ["### Table 1", ""] + _table(
        ["", "scenarios", "mean achieved", "per seed", "rate", "paper scenarios", "paper mean", "paper rate"], rows
    )
    ceiling = team.expert_plan_ceiling
    if ceiling is not None and ceiling.rate is not None:
        lost = ", ".join(f"{step} {n}" for step, n in sorted(ceiling.lost_steps.items(), key=lambda kv: -kv[1]))
        lines += [
            f"Expert-plan ceiling: a perfect imitator (each step by the robot the learner team's expert chain gives "
            f"it, executing its own expert's motion planned without noise from the world as it is) executed through "
            f"the robot's driver under the world's noise, as imitation executes, succeeds in {ceiling.succeeded} of "
            f"{ceiling.runs} runs ({ceiling.rate:.0%}; {ceiling.runs_per_scenario} runs per feasible scenario). "
            f"Steps lost on the way: {lost or 'none'}. Above it, a learner would need motions that withstand the "
            "noise better than its own expert's.",
            "",
        ]

    def share(v: float | None) -> str:
        return "–" if v is None else f"{v:.0%}"

    def deliver(own: float | None, handed: float | None) -> str:
        parts = [f"{share(own)}" if own else "", f"{share(handed)} handed over" if handed else ""]
        return " + ".join(p for p in parts if p) or "–"

    rows = []
    for robot, ours in team.table2.items():
        ref = paper.TABLE2.get(robot, {})
        rows.append(
            [
                paper.PAPER_NAMES.get(robot, robot),
                share(ours.get("monitoring")),
                share(ours.get("picking")),
                deliver(ours.get("delivery"), ours.get("delivery_handover")),
                share(ours.get("feasible")),
                share(ours.get("executed")),
                share(ref.get("monitoring")),
                share(ref.get("picking")),
                deliver(ref.get("delivery"), ref.get("delivery_handover")) if ref else "-",
                share(ref.get("feasible")),
            ]
        )
    lines += ["### Table 2 (share of successful scenarios per phase; feasible-assignment rate)", ""] + _table(
        [
            "robot",
            "monitor",
            "pick",
            "deliver (own pick + handed over)",
            "feasible",
            "executed",
            "paper monitor",
            "paper pick",
            "paper deliver",
            "paper feasible",
        ],
        rows,
    )
    results["team"] = {
        "table1": [asdict(r) for r in team.table1],
        "table2": team.table2,
        "every_learner_used": team.every_learner_used,
        "feasible_assignment_rate": team.feasible_assignment_rate,
        "executed_assignment_rate": team.executed_assignment_rate,
        "instruction_agreement": team.instruction_agreement,
        "instruction_agreement_imitated": team.instruction_agreement_imitated,
        "instruction_agreement_scenarios": team.instruction_agreement_scenarios,
        "expert_plan_ceiling": None if team.expert_plan_ceiling is None else team.expert_plan_ceiling.to_dict(),
        "tracking_gain": team.tracking_gain,
        "seeds": team.seeds,
    }
    sections = (
        (
            "steps",
            "Steps by demonstrated phase",
            "Over the feasible scenarios: what the team did with each demonstrated step. Imitated means what "
            "imitation accepts of the demonstrated intent (the place; the item's class). Where the chain breaks; a "
            "step after a failed one may have no right answer.",
        ),
        (
            "steps_alone",
            "Each step on its own",
            "Each demonstrated step imitated from the world the learner team's own experts reach before it (the "
            "chain intact: the item already picked for a handover, handed over for a delivery), so that a phase is "
            "not charged with an earlier one's failure. Steps the learners' chain does without (the handover, when "
            "the picker delivers itself) are not counted. Task success needs every counted step at once. "
            "Instruction: the same step imitated from the equivalent text instruction, the demonstrated intent's "
            'label that names what imitation accepts of it ("pick up a cup", "deliver a cup to D2"), from the '
            "same states and candidate draws; it agrees when it chose the demonstration's robot and achieved the "
            "same thing at that level (or both stayed inactive). Read right: the demonstrator's embedding "
            "lies nearest a label of the demonstrated intent (the place; the item's class) among the intents it "
            "could have meant; a step whose demonstration is read wrong is lost before any learner is asked. "
            f"One of the {RANKED_CANDIDATES} best imitates: some candidate among each learner's "
            f"{RANKED_CANDIDATES} best (passing first, then by V), executed, does what imitation accepts; a step "
            "lost with one there was lost by the ranking of the candidates, not by the generators. Expert's plan: "
            "the chain robot's own expert motion, planned without noise from the same world, executed through its "
            "driver with the same noise, achieves the step; the step's ceiling (the expert-plan ceiling below Table "
            "1, step by step).",
        ),
    )
    for key, title, text in sections:
        steps = getattr(team, key)
        if steps:
            lines += [f"### {title}", "", text, "", *_step_rows(steps)]
            results["team"][key] = steps
    if team.situations:
        lines += [
            "### Fig. 3D's situations",
            "",
            "Each situation is one fixed world (`datasets/worlds/team-situations.json`; roll one out with `iail "
            "imitate --world team --scenario datasets/worlds/team-situations.json:N`), imitated afresh each run: "
            "new demonstration, sensing, candidates and execution noise. Reproduced: the team did what the figure "
            "shows; per seed: how often under each training (a fixed world's runs within one training are far from "
            "independent, so a rate can be mostly one training's); task success: Table 1's verdict. Chain: the robots "
            "chosen step by step (- inactive), the most common one and how often. Experts' plans: the task success of "
            "the learner team's experts' own motions, planned without noise and executed under it, in as many runs "
            "(the expert-plan ceiling under Table 1; - where their chain does not deliver).",
            "",
            *_table(
                [
                    "situation",
                    "the paper (Fig. 3D)",
                    "reproduced when",
                    "reproduced",
                    "per seed",
                    "task success",
                    "experts' plans",
                    "chain",
                ],
                [
                    [
                        r.id,
                        r.paper,
                        r.criterion,
                        f"{r.reproduced}/{r.runs}",
                        ", ".join(map(str, r.per_seed)),
                        f"{r.task_success}/{r.runs}",
                        "-" if r.expert_plan_ceiling is None else f"{r.expert_plan_ceiling}/{r.runs}",
                        f"{r.chain} ({r.chain_count}/{r.runs})",
                    ]
                    for r in team.situations
                ],
            ),
        ]
        results["team"]["situations"] = [asdict(r) | {"rate": r.rate} for r in team.situations]
    return lines


def _step_rows(steps: dict[str, dict[str, float]]) -> list[str]:
    told = all("instruction_agrees" in row for row in steps.values())
    read = all("read_right" in row for row in steps.values())
    ranked = all("ranked_imitates" in row for row in steps.values())
    replayed = all("expert_plan" in row for row in steps.values())
    extra = (["read right"] if read else []) + ([f"one of the {RANKED_CANDIDATES} best imitates"] if ranked else [])
    extra += ["expert's plan"] if replayed else []
    extra += ["instruction imitated", "instruction agrees"] if told else []
    return _table(
        ["demonstrated phase", "steps", "imitated", "another task", "no task", "inactive", *extra],
        [
            [
                phase,
                str(int(row["steps"])),
                *(f"{row[r]:.0%}" for r in ("imitated", "other_task", "no_task", "inactive")),
                *((f"{row['read_right']:.0%}",) if read else ()),
                *((f"{row['ranked_imitates']:.0%}",) if ranked else ()),
                *((f"{row['expert_plan']:.0%}",) if replayed else ()),
                *((f"{row['instruction_imitated']:.0%}", f"{row['instruction_agrees']:.0%}") if told else ()),
            ]
            for phase, row in steps.items()
        ],
    )


def _latent_section(
    latent: SeedSummary, tsne: TsneMap | None, figure_dir: Path, results: dict
) -> tuple[list[str], list[Path]]:
    lines = [
        "## Latent intention space (Tables 3-5)",
        "",
        f"Mean ± SD over {latent.n_seeds} seed(s); cosine distances on held-out trajectories; definitions in "
        "`iail_models/evaluation/latent_metrics.py`.",
        "",
    ]
    lines += ["### Table 3", ""] + _table(
        ["", "ours", "paper"],
        [
            ["Global interclass distance", _pm(latent.global_interclass), _paper_pm(paper.GLOBAL_INTERCLASS)],
            ["Semantic separation ratio", _pm(latent.separation_ratio), f"{paper.SEPARATION_RATIO:.3f}"],
            ["Embodiment alignment ratio", _pm(latent.alignment_ratio), f"{paper.ALIGNMENT_RATIO:.3f}"],
        ],
    )
    rows = []
    for task, (intra, align) in latent.tasks.items():
        if task.startswith("picking"):
            continue
        ref = paper.TABLE4.get(task)
        rows.append(
            [task, _pm(intra), _pm(align), _paper_pm(ref[0] if ref else None), _paper_pm(ref[1] if ref else None)]
        )
    lines += ["### Table 4", ""] + _table(
        ["task", "intraclass", "cross-embodiment error", "paper intraclass", "paper error"], rows
    )
    rows = []
    for cls, stats4 in latent.picking.items():
        ref = paper.TABLE5.get(cls)
        rows.append([cls] + [_pm(s) for s in stats4] + [_paper_pm(r) for r in (ref or (None,) * 4)])
    if rows:
        lines += ["### Table 5 (picking: same item / same-class item)", ""] + _table(
            [
                "class",
                "intra item",
                "intra class",
                "error item",
                "error class",
                "paper intra item",
                "paper intra class",
                "paper error item",
                "paper error class",
            ],
            rows,
        )
    files = []
    if tsne is not None:
        files.append(figures.tsne_scatter(tsne.coords, tsne.robots, tsne.tasks, figure_dir / "latent_tsne.png"))
        lines += [f"![fig. S5: t-SNE](figures/{files[0].name})", ""]
    results["latent"] = {
        "global_interclass": asdict(latent.global_interclass),
        "separation_ratio": asdict(latent.separation_ratio),
        "alignment_ratio": asdict(latent.alignment_ratio),
        "tasks": {t: {"intraclass": asdict(a), "alignment_error": asdict(b)} for t, (a, b) in latent.tasks.items()},
        "n_seeds": latent.n_seeds,
    }
    return lines, files


def goal_checks(inputs: ReportInputs) -> list[tuple[str, bool]]:
    """The issues' goals (6 and 8, "How it is checked") that these results can decide, each with pass/fail."""
    checks: list[tuple[str, bool]] = []
    for scores in (inputs.monitoring, inputs.picking):
        if scores is None or "iail" not in scores.methods:
            continue
        for baseline in (b for b in BASELINES if b in scores.methods):
            rows = world_statistics(scores, baseline)
            higher = sum(r.delta > 0 for r in rows.values())
            checks.append(
                (f"{scores.world}: IAIL mean above {baseline} on {higher}/{len(rows)} pairs", higher == len(rows))
            )
            marked = highlighted_pairs(scores.world, baseline)
            checks.append(
                (
                    f"{scores.world}: P < 0.001 against {baseline} on all highlighted pairs",
                    all(rows[p].p < 0.001 for p in marked),
                )
            )
            ours, ref = highlighted_average(scores, baseline), paper.paper_average(scores.world, baseline)
            audits = inputs.audits.get(scores.world)
            ceiling = None if audits is None else ranking_ceiling(scores, audits, baseline)
            within = "" if ceiling is None else f" (a perfect ranking of the candidates: {ceiling:.2f})"
            checks.append(
                (
                    f"{scores.world}: average Δ over {baseline} {ours.mean:.2f} reaches the paper's {ref.mean:.2f}"
                    + within,
                    ours.mean >= ref.mean,
                )
            )
    if inputs.team is not None:
        rows = {r.name: r for r in inputs.team.table1}
        ceiling = inputs.team.expert_plan_ceiling
        within = "" if ceiling is None or ceiling.rate is None else f"; expert-plan ceiling {ceiling.rate:.0%}"
        checks.append(
            (
                f"team: task success {rows['Task success'].rate:.0%} >= 95% (paper 92%{within})",
                rows["Task success"].rate >= 0.95,
            )
        )
        checks.append(
            (
                f"team: best adaptation {rows['Best adaptation'].rate:.0%} >= 93% (paper 88%)",
                rows["Best adaptation"].rate >= 0.93,
            )
        )
        checks.append(
            (
                f"team: feasible assignments (within the learner's capabilities) "
                f"{inputs.team.feasible_assignment_rate:.0%} = 100% "
                f"(executed {inputs.team.executed_assignment_rate:.0%})",
                inputs.team.feasible_assignment_rate >= 1.0,
            )
        )
        checks.append(("team: every learner used in some scenario", inputs.team.every_learner_used))
        agreement = inputs.team.instruction_agreement
        if agreement is not None:
            imitated = inputs.team.instruction_agreement_imitated
            where = "" if imitated is None else f" ({imitated:.0%} of those the demonstration imitated)"
            checks.append(
                (
                    f"team: an instruction chooses the demonstration's robot and outcome in {agreement:.0%} of steps"
                    f"{where} >= 90% (issue 8)",
                    agreement >= 0.9,
                )
            )
        whole = inputs.team.instruction_agreement_scenarios
        if whole is not None:
            checks.append(
                (
                    f"team: the instruction agrees at every step of {whole:.0%} of the scenarios >= 90% (issue 8)",
                    whole >= 0.9,
                )
            )
        for r in inputs.team.situations:
            # The issue asks for each situation reproduced; "reliably" is read as 9 runs in 10.
            checks.append(
                (f"team: Fig. 3D's {r.id} reproduced in {r.reproduced}/{r.runs} runs >= 90% (issue 8)", r.rate >= 0.9)
            )
    if inputs.latent is not None:
        sep, ali = inputs.latent.separation_ratio.mean, inputs.latent.alignment_ratio.mean
        checks.append(
            (
                f"latent: separation ratio {_pm(inputs.latent.separation_ratio)} >= {paper.SEPARATION_RATIO}",
                sep is not None and sep >= paper.SEPARATION_RATIO,
            )
        )
        checks.append(
            (
                f"latent: alignment ratio {_pm(inputs.latent.alignment_ratio)} >= {paper.ALIGNMENT_RATIO}",
                ali is not None and ali >= paper.ALIGNMENT_RATIO,
            )
        )
    return checks


def _generator_section(rows: list[GeneratorQuality], results: dict) -> list[str]:
    lines = [
        "## Generators at held-out states",
        "",
        "Prior samples executed in the world from start states no generator trained on. Imitation chooses among these "
        "candidates, so these rates bound what the team protocol can reach. The last three columns are self-imitation "
        "of each held-out trajectory among the same samples (no embodiment gap): how often some sample does what "
        "imitation accepts (the oracle), how often the one with the highest V does, and the AUC of V between the "
        "samples that do and those that do not (0.5 is chance). A chosen rate far below the oracle's points at the "
        "intention space, not the generator. Expert replayed: the held-out expert's own recorded actions executed "
        "through the driver from the same start, without and with the world's actuator noise (as the team protocol "
        "executes): what a generator reproducing the expert exactly would achieve; below 100% the execution, not the "
        "generator, loses the task. Posterior decode: the held-out expert's trajectory encoded and decoded with the "
        "posterior's mean z, executed: how precise the decoder is once z is right; far above the exact-intent rate of "
        "the prior samples, the prior's z, not the decoder, loses the task.",
        "",
    ]
    lines += _table(
        [
            "robot",
            "states x samples",
            "prior",
            "achieves a task",
            "the expert's phase",
            "the expert's exact intent",
            "posterior decode",
            "expert replayed (no noise / noise)",
            "oracle",
            "chosen by V",
            "AUC of V",
        ],
        [
            [
                paper.PAPER_NAMES.get(g.robot, g.robot),
                f"{g.states} x {g.samples_per_state}",
                g.prior or "-",
                f"{g.task_rate:.0%}",
                f"{g.expert_phase_rate:.0%}",
                f"{g.expert_intent_rate:.0%}",
                "-" if g.posterior_rate is None else f"{g.posterior_rate:.0%}",
                "-" if g.replay_rate is None else f"{g.replay_rate:.0%} / {g.replay_noisy_rate:.0%}",
                "-" if g.oracle_rate is None else f"{g.oracle_rate:.0%}",
                "-" if g.chosen_rate is None else f"{g.chosen_rate:.0%}",
                "-" if g.selection_auc is None else f"{g.selection_auc:.2f}",
            ]
            for g in rows
        ],
    )
    results["generators"] = [g.to_dict() for g in rows]
    return lines


def _thresholds_section(thresholds: dict[int, dict], results: dict) -> list[str]:
    lines = [
        "Association thresholds used for the team (Eq. 8, in V's units: V_valid = -exp cos to 'unknown', V_aligned = "
        "exp cos to the demonstration); 'on pairs' is the aligned threshold calibrated on expert pairs where "
        "calibration on decisions replaced it; 'for instructions' is the aligned threshold a text instruction is "
        "imitated with (calibrated on decisions with instructions as the queries; else the same as epsilon_aligned).",
        "",
    ]
    rows = []
    for seed, stored in sorted(thresholds.items()):
        th = Thresholds.from_dict(stored)  # its per-robot fallbacks to the shared pair, as association reads them
        told = th.for_instructions()
        for robot in stored["learners"]:
            pairs = th.per_robot.get(robot, {}).get(ALIGNED_ON_PAIRS)
            rows.append(
                [
                    str(seed),
                    paper.PAPER_NAMES.get(robot, robot),
                    f"{th.valid_for(robot):.3f}",
                    f"{th.aligned_for(robot):.3f}",
                    "-" if pairs is None else f"{pairs:.3f}",
                    f"{told.aligned_for(robot):.3f}",
                    th.source,
                ]
            )
    header = ["seed", "robot", "epsilon_valid", "epsilon_aligned", "aligned on pairs", "for instructions", "source"]
    lines += _table(header, rows)
    results["thresholds"] = {str(k): v for k, v in thresholds.items()}
    return lines


def _ablation_section(rows: list[AblationRow], results: dict) -> list[str]:
    lines = [
        "## Ablations (team world)",
        "",
        "The same scenarios, demonstrations and seeds under each variant; one thing changes against the reference.",
        "",
    ]
    lines += _table(
        ["variant", "what changes", "task success", "best adaptation", "feasible assignments", "every learner used"],
        [
            [
                r.name,
                r.changes,
                f"{r.task_success:.0%}",
                f"{r.best_adaptation:.0%}",
                f"{r.feasible_assignments:.0%}",
                "yes" if r.every_learner_used else "no",
            ]
            for r in rows
        ],
    )
    results["ablations"] = [r.to_dict() for r in rows]
    return lines


def _audit_section(scores: WorldScores, audits: list[CandidateAudit], results: dict) -> list[str]:
    """Every candidate executed, pair by pair (`iail_models.evaluation.candidate_audit`), and what a perfect ranking
    of them would average over each baseline."""
    world = scores.world
    first = audits[0]
    lines = [
        f"### Every candidate executed (where IAIL's score is lost; first seed, {first.runs} runs per pair, "
        f"{first.candidates} candidates)",
        "",
        "All of the learner's candidates run from the protocol's own starts and are scored like its chosen one. "
        "Offered: runs where some candidate scores above 0; right: candidates that do; passing: candidates per run "
        "through both thresholds; chosen: Eq. 10's choice's mean score here; AUC: within a run, how often a right "
        "candidate has the higher V_aligned than one that is not, and a candidate achieving some task the higher "
        "V_valid than one achieving none (0.5: not told apart).",
        "",
    ]

    def auc(value: float | None) -> str:
        return "-" if value is None else f"{value:.3f}"

    rows = [
        [
            Pair(a.demonstrator, a.learner).label(),
            f"{a.offered:.2f}",
            f"{a.right:.3f}",
            f"{a.passing_right:.1f} / {a.passing_wrong:.1f}",
            f"{a.chosen:.3f}",
            auc(a.auc_aligned),
            auc(a.auc_valid),
        ]
        for a in audits
    ]
    header = ["pair", "offered", "right", "passing right / wrong", "chosen", "AUC V_aligned", "AUC V_valid"]
    results.setdefault(world, {})["candidate_audit"] = [a.to_dict() for a in audits]
    lines += _table(header, rows)
    ceilings = {}
    for baseline in (b for b in BASELINES if b in scores.methods and "iail" in scores.methods):
        ceiling = ranking_ceiling(scores, audits, baseline)
        if ceiling is not None:
            ceilings[baseline] = ceiling
            ours, ref = highlighted_average(scores, baseline).mean, paper.paper_average(world, baseline).mean
            lines.append(
                f"- A perfect ranking of these candidates (a right one chosen in every run that offers one, inactive "
                f"in the rest) would average Δ {ceiling:.3f} over {baseline} on its highlighted pairs: IAIL's is "
                f"{ours:.3f}, the paper's {ref:.2f}."
            )
    if ceilings:
        results[world]["ranking_ceiling"] = ceilings
        lines.append("")
    return lines


def render_report(inputs: ReportInputs, directory: Path) -> tuple[str, dict, list[Path]]:
    """Draw the figures into `directory/figures` and return the markdown text and the results dict."""
    figure_dir = directory / "figures"
    figure_dir.mkdir(parents=True, exist_ok=True)
    lines = [
        "# IAIL evaluation report",
        "",
        "Reproduce with:",
        "",
        "```",
        inputs.command,
        "```",
        "",
        f"Training seeds: {inputs.seeds}.",
        "",
    ]
    results: dict = {"command": inputs.command, "seeds": inputs.seeds, "models": inputs.models}
    if inputs.models:
        lines += _table(["role", "model version"], [[k, v] for k, v in inputs.models.items()])
    if inputs.thresholds:
        lines += _thresholds_section(inputs.thresholds, results)
    for note in inputs.notes:
        lines += [f"- {note}"]
    if inputs.notes:
        lines.append("")
    files: list[Path] = []
    for scores in (inputs.monitoring, inputs.picking):
        if scores is not None:
            part, drawn = _world_section(scores, figure_dir, results)
            lines += part
            files += drawn
            if scores.world in inputs.audits:
                lines += _audit_section(scores, inputs.audits[scores.world], results)
    if inputs.team is not None:
        lines += _team_section(inputs.team, results)
    if inputs.latent is not None:
        part, drawn = _latent_section(inputs.latent, inputs.tsne, figure_dir, results)
        lines += part
        files += drawn
    if inputs.ablations:
        lines += _ablation_section(inputs.ablations, results)
    if inputs.generators:
        lines += _generator_section(inputs.generators, results)
    if not files and inputs.team is None and inputs.latent is None and not inputs.ablations and not inputs.generators:
        raise IailError("report: nothing to report (no monitoring, picking, team or latent results)")
    checks = goal_checks(inputs)
    if checks:
        lines += ["## Goals (issues 6 and 8)", ""] + [f"- [{'x' if ok else ' '}] {text}" for text, ok in checks] + [""]
        results["goals"] = [{"goal": text, "met": ok} for text, ok in checks]
    return "\n".join(lines).rstrip() + "\n", results, files


def write_report(inputs: ReportInputs, out: Path) -> ReportFiles:
    """Write report.md, results.json and figures/ into `out`, replacing what was there in one rename."""
    out = Path(out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.exists() and not out.is_dir():
        raise IailError(f"{out}: exists and is not a directory")
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        text, results, drawn = render_report(inputs, tmp)
        (tmp / "report.md").write_text(text)
        (tmp / "results.json").write_text(json.dumps(results, indent=2, sort_keys=True, default=_jsonable) + "\n")
        for scores in (inputs.monitoring, inputs.picking):
            if scores is not None:
                scores.save(tmp / f"{scores.world}_scores.json")
        old = None
        if out.exists():
            old = out.with_name(f".{out.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            out.rename(old)
        tmp.rename(out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return ReportFiles(out, out / "report.md", out / "results.json", [out / "figures" / p.name for p in drawn])


def _jsonable(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return list(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
