"""The report's PNG figures: per-pair score bars (Fig. 4C/5C), best-adaptation ratios (4D/5D), the t-SNE map (S5).

Figures are drawn on `matplotlib.figure.Figure` objects with the Agg canvas, never through pyplot's global state,
so that drawing is safe inside a library call and leaves no open windows.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from iail_models.evaluation.paper_numbers import PAPER_NAMES, Pair
from iail_models.evaluation.scores import WorldScores, summarise_runs

METHOD_COLOURS = {"iail": "#1f77b4", "density": "#ff7f0e", "description": "#2ca02c"}
METHOD_NAMES = {"iail": "IAIL (ours)", "density": "Density-based", "description": "Description-based"}
_MARKERS = "osD^v<>PX*hp"


def _short(robot: str) -> str:
    return PAPER_NAMES.get(robot, robot).replace("Wheeled Biped", "Biped").replace("UR5 ", "")


def pair_tick(pair: Pair) -> str:
    return f"{_short(pair.demonstrator)}\n→ {_short(pair.learner)}"


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=120)
    return path


def _grouped_bars(ax, pairs: Sequence[Pair], methods: Sequence[str], values, errors, highlighted: set[Pair]) -> None:
    x = np.arange(len(pairs))
    width = 0.8 / max(1, len(methods))
    for k, method in enumerate(methods):
        ax.bar(
            x + (k - (len(methods) - 1) / 2) * width,
            values[method],
            width,
            yerr=errors[method],
            capsize=2,
            color=METHOD_COLOURS.get(method, "#7f7f7f"),
            label=METHOD_NAMES.get(method, method),
            error_kw={"elinewidth": 0.8, "alpha": 0.7},
        )
    ax.set_xticks(x)
    ax.set_xticklabels([pair_tick(p) for p in pairs], fontsize=8)
    for tick, pair in zip(ax.get_xticklabels(), pairs, strict=True):
        if pair in highlighted:
            tick.set_fontweight("bold")
    ax.set_xlim(-0.6, len(pairs) - 0.4)
    ax.grid(axis="y", alpha=0.3)


def _legend(ax, n: int) -> None:
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncols=max(1, n), fontsize=8, frameon=False)
    ax.set_xlabel("demonstrator → learner", fontsize=8)


def _pair_bars(
    scores: WorldScores, highlighted: Sequence[Pair], value: Callable, error: Callable
) -> tuple[Figure, Axes, list]:
    """A figure of grouped bars, one group per pair and one bar per method, of `value(summary)` +- `error(summary)`
    (a `summarise_runs` summary each). Returns the figure, its axes and the first method's summaries."""
    methods = scores.methods
    summaries = {m: [summarise_runs(scores.get(m, p)) for p in scores.pairs] for m in methods}
    fig = Figure(figsize=(max(7.0, 0.75 * len(scores.pairs) + 2), 4.2), layout="constrained")
    ax = fig.add_subplot()
    _grouped_bars(
        ax,
        scores.pairs,
        methods,
        {m: [value(s) for s in summaries[m]] for m in methods},
        {m: [error(s) for s in summaries[m]] for m in methods},
        set(highlighted),
    )
    _legend(ax, len(methods))
    return fig, ax, summaries[methods[0]] if methods else []


def score_bars(scores: WorldScores, path: Path, highlighted: Sequence[Pair] = ()) -> Path:
    """Mean score +- SD per demonstrator -> learner pair for every method (Fig. 4C / 5C)."""
    fig, ax, first = _pair_bars(scores, highlighted, lambda s: s.mean, lambda s: s.sd)
    ax.axhline(0.0, color="black", linewidth=0.8)
    ax.set_ylim(-1.6, 1.6)
    ax.set_ylabel("mean score (± SD)")
    n = first[0].n if first else 0
    fig.suptitle(
        f"{scores.world}: average task score per demonstrator → learner pair (N = {n} runs each; "
        "bold: highlighted pairs)",
        fontsize=10,
    )
    return _save(fig, path)


def best_ratio_bars(scores: WorldScores, path: Path, highlighted: Sequence[Pair] = ()) -> Path:
    """Share of runs with the best achievable outcome per pair and method, +- SD over seeds (Fig. 4D / 5D)."""
    fig, ax, _ = _pair_bars(scores, highlighted, lambda s: s.best_ratio, lambda s: s.best_ratio_sd)
    ax.set_ylim(0.0, 1.05)
    ax.set_ylabel("best-adaptation ratio (± SD over seeds)")
    fig.suptitle(
        f"{scores.world}: ratio of runs with the best achievable outcome per demonstrator → learner pair", fontsize=10
    )
    return _save(fig, path)


def tsne_scatter(coords: np.ndarray, robots: Sequence[str], tasks: Sequence[str], path: Path, title: str = "") -> Path:
    """The 2-D t-SNE map of held-out embeddings: colour = task, marker = robot (fig. S5)."""
    task_names = sorted(set(tasks))
    robot_names = sorted(set(robots))
    cmap = _task_colours(len(task_names))
    fig = Figure(figsize=(8.5, 6.0), layout="constrained")
    ax = fig.add_subplot()
    tasks_arr, robots_arr = np.asarray(tasks), np.asarray(robots)
    for ti, task in enumerate(task_names):
        for ri, robot in enumerate(robot_names):
            mask = (tasks_arr == task) & (robots_arr == robot)
            if mask.any():
                ax.scatter(
                    coords[mask, 0],
                    coords[mask, 1],
                    color=cmap[ti],
                    marker=_MARKERS[ri % len(_MARKERS)],
                    s=36,
                    edgecolors="black",
                    linewidths=0.3,
                )
    task_handles = [ax.scatter([], [], color=cmap[i], marker="o", s=36) for i in range(len(task_names))]
    robot_handles = [
        ax.scatter([], [], color="grey", marker=_MARKERS[i % len(_MARKERS)], s=36) for i in range(len(robot_names))
    ]
    fig.legend(
        task_handles, task_names, title="task", loc="outside right upper", fontsize=7, title_fontsize=8, frameon=False
    )
    fig.legend(
        robot_handles,
        [_short(r) for r in robot_names],
        title="robot",
        loc="outside right lower",
        fontsize=7,
        title_fontsize=8,
        frameon=False,
    )
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title or f"t-SNE of {len(coords)} held-out intention embeddings (cosine)")
    return _save(fig, path)


def _task_colours(n: int) -> list:
    from matplotlib import colormaps

    cmap = colormaps["tab20" if n > 10 else "tab10"]
    return [cmap(i % cmap.N) for i in range(n)]
