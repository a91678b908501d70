"""Structure of the intention space on held-out trajectories (Tables 3-5, fig. S5): cosine distances and their ratios.

Every distance is the cosine distance 1 - <u, v> / (|u| |v|). Samples whose intent is not a task (none, invalid) are
left out. A sample's *task* is `task_key(intent, level)`: monitoring and delivery by place (or monitored target),
the two handover phases by phase alone, picking by item instance (level "item") or item class (level "class").

- Intraclass distance of a task: the mean over all unordered pairs {i, j}, i != j, of samples with that task (from
  any robot) of their cosine distance. A task with fewer than two samples has none.
- Global interclass distance: the mean over all unordered pairs of samples whose class-level tasks differ.
- Semantic separation ratio: global interclass distance / the unweighted mean of the class-level intraclass
  distances (picking grouped by item class, as the paper computes its overall ratio).
- Cross-embodiment alignment error of a task: each robot's centroid is the mean of its unit embeddings for that
  task; the error is the mean over all unordered pairs of distinct robots' centroids of their cosine distance.
  A task seen on fewer than two robots has none.
- Embodiment alignment ratio: global interclass distance / the unweighted mean of the class-level alignment errors.
- Picking per item class (Table 5): "same-class item" is the class-level task's value; "same item" is the
  unweighted mean of the per-instance values over the class's instances that have one.
- The paper's "mean +- SD" is over training seeds: `summarise_seeds` takes one `LatentMetrics` per seed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import combinations
from typing import Literal

import numpy as np

from iail_data.errors import IailError
from iail_data.intent import Intent

Level = Literal["item", "class"]


def task_key(intent: Intent, level: Level = "class") -> str:
    """The task a trajectory performed, at item or class granularity for picking: `picking:cup`, `monitoring:M2`."""
    if intent.phase == "picking":
        if intent.item is None:
            return "picking"
        return f"picking:{intent.item.instance if level == 'item' else intent.item.item_class}"
    if intent.phase in ("prepare_handover", "complete_handover"):
        return intent.phase
    where = intent.place or intent.target
    return f"{intent.phase}:{where}" if where else intent.phase


@dataclass(frozen=True)
class LatentSet:
    """Held-out embeddings with who made each and what it achieved."""

    embeddings: np.ndarray  # (N, D), need not be unit length
    robots: tuple[str, ...]
    intents: tuple[Intent, ...]

    def __post_init__(self) -> None:
        if self.embeddings.ndim != 2 or not (len(self.robots) == len(self.intents) == self.embeddings.shape[0]):
            raise IailError(
                f"latent set: embeddings {self.embeddings.shape}, {len(self.robots)} robots and "
                f"{len(self.intents)} intents must agree on the number of samples"
            )


@dataclass(frozen=True)
class TaskRow:
    """One task's intraclass distance and cross-embodiment alignment error (None where undefined)."""

    task: str
    phase: str
    n_samples: int
    n_robots: int
    intraclass: float | None
    alignment_error: float | None


@dataclass(frozen=True)
class PickingClassRow:
    """Table 5's row for one item class: intraclass and alignment at same-item and same-class level."""

    item_class: str
    intraclass_same_item: float | None
    intraclass_same_class: float | None
    alignment_same_item: float | None
    alignment_same_class: float | None


@dataclass(frozen=True)
class LatentMetrics:
    """All of Tables 3-5 for one model (one seed)."""

    global_interclass: float
    separation_ratio: float
    alignment_ratio: float
    tasks: list[TaskRow]  # class-level tasks (picking by item class)
    items: list[TaskRow]  # picking by item instance
    picking: list[PickingClassRow]
    n_samples: int = 0

    def task(self, name: str) -> TaskRow:
        for row in self.tasks + self.items:
            if row.task == name:
                return row
        raise KeyError(name)


def cosine_distances(embeddings: np.ndarray) -> np.ndarray:
    """The (N, N) matrix of 1 - cosine similarity."""
    unit = _unit(embeddings)
    return 1.0 - np.clip(unit @ unit.T, -1.0, 1.0)


def _unit(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    norms = np.linalg.norm(x, axis=-1, keepdims=True)
    if np.any(norms == 0):
        raise IailError("latent set: an embedding has zero length, so its cosine distance is undefined")
    return x / norms


def _mean_pair_distance(dist: np.ndarray, idx: np.ndarray) -> float | None:
    if idx.size < 2:
        return None
    sub = dist[np.ix_(idx, idx)]
    iu = np.triu_indices(idx.size, k=1)
    return float(sub[iu].mean())


def _alignment_error(unit: np.ndarray, robots: np.ndarray, idx: np.ndarray) -> tuple[int, float | None]:
    names = sorted(set(robots[idx].tolist()))
    if len(names) < 2:
        return len(names), None
    centroids = _unit(np.stack([unit[idx[robots[idx] == r]].mean(axis=0) for r in names]))
    pairs = combinations(range(len(names)), 2)
    dists = [1.0 - float(np.clip(centroids[a] @ centroids[b], -1.0, 1.0)) for a, b in pairs]
    return len(names), float(np.mean(dists))


def _task_rows(
    latent: LatentSet, dist: np.ndarray, unit: np.ndarray, keys: np.ndarray, mask: np.ndarray
) -> list[TaskRow]:
    robots = np.asarray(latent.robots)
    rows = []
    for key in sorted(set(keys[mask].tolist())):
        idx = np.flatnonzero(mask & (keys == key))
        n_robots, align = _alignment_error(unit, robots, idx)
        rows.append(
            TaskRow(
                task=key,
                phase=latent.intents[idx[0]].phase,
                n_samples=int(idx.size),
                n_robots=n_robots,
                intraclass=_mean_pair_distance(dist, idx),
                alignment_error=align,
            )
        )
    return rows


def _mean_defined(values: Sequence[float | None]) -> float | None:
    kept = [v for v in values if v is not None]
    return float(np.mean(kept)) if kept else None


def latent_metrics(latent: LatentSet) -> LatentMetrics:
    """Tables 3-5 for one set of held-out embeddings (definitions in the module docstring)."""
    is_task = np.array([i.is_task for i in latent.intents], dtype=bool)
    if is_task.sum() < 2:
        raise IailError(f"latent set: need at least 2 task samples, got {int(is_task.sum())}")
    unit = _unit(latent.embeddings)
    dist = cosine_distances(unit)
    class_keys = np.array([task_key(i, "class") for i in latent.intents])
    item_keys = np.array([task_key(i, "item") for i in latent.intents])

    tasks = _task_rows(latent, dist, unit, class_keys, is_task)
    is_picking = is_task & np.array([i.phase == "picking" for i in latent.intents])
    items = _task_rows(latent, dist, unit, item_keys, is_picking)

    different = class_keys[:, None] != class_keys[None, :]
    pair_mask = np.triu(different & is_task[:, None] & is_task[None, :], k=1)
    if not pair_mask.any():
        raise IailError("latent set: all task samples share one task, so there is no interclass distance")
    interclass = float(dist[pair_mask].mean())

    mean_intra = _mean_defined([r.intraclass for r in tasks])
    mean_align = _mean_defined([r.alignment_error for r in tasks])
    class_of_item = {task_key(i, "item"): task_key(i, "class") for i in latent.intents if i.phase == "picking"}
    picking = []
    for row in (r for r in tasks if r.phase == "picking"):
        cls = row.task.split(":", 1)[1]
        members = [r for r in items if class_of_item[r.task] == row.task]
        picking.append(
            PickingClassRow(
                item_class=cls,
                intraclass_same_item=_mean_defined([r.intraclass for r in members]),
                intraclass_same_class=row.intraclass,
                alignment_same_item=_mean_defined([r.alignment_error for r in members]),
                alignment_same_class=row.alignment_error,
            )
        )
    return LatentMetrics(
        global_interclass=interclass,
        separation_ratio=interclass / mean_intra if mean_intra else float("inf"),
        alignment_ratio=interclass / mean_align if mean_align else float("inf"),
        tasks=tasks,
        items=items,
        picking=picking,
        n_samples=int(is_task.sum()),
    )


@dataclass(frozen=True)
class SeedStat:
    """Mean and SD (ddof=1; 0 for one seed) of one quantity over training seeds."""

    mean: float | None
    sd: float | None
    n: int


def seed_stat(values: Sequence[float | None]) -> SeedStat:
    kept = np.asarray([v for v in values if v is not None], dtype=np.float64)
    if kept.size == 0:
        return SeedStat(None, None, 0)
    return SeedStat(float(kept.mean()), float(kept.std(ddof=1)) if kept.size > 1 else 0.0, int(kept.size))


@dataclass
class SeedSummary:
    """Tables 3-5 as mean +- SD over seeds, keyed by quantity name."""

    global_interclass: SeedStat
    separation_ratio: SeedStat
    alignment_ratio: SeedStat
    tasks: dict[str, tuple[SeedStat, SeedStat]] = field(default_factory=dict)  # task -> (intraclass, alignment)
    picking: dict[str, tuple[SeedStat, SeedStat, SeedStat, SeedStat]] = field(default_factory=dict)
    n_seeds: int = 0


def summarise_seeds(per_seed: Sequence[LatentMetrics]) -> SeedSummary:
    """Mean +- SD over the seeds' metrics, row by row (a row missing in a seed counts as undefined there)."""
    if not per_seed:
        raise IailError("latent metrics: no seeds to summarise")
    summary = SeedSummary(
        global_interclass=seed_stat([m.global_interclass for m in per_seed]),
        separation_ratio=seed_stat([m.separation_ratio for m in per_seed]),
        alignment_ratio=seed_stat([m.alignment_ratio for m in per_seed]),
        n_seeds=len(per_seed),
    )
    for name in sorted({r.task for m in per_seed for r in m.tasks}):
        rows = [next((r for r in m.tasks if r.task == name), None) for m in per_seed]
        summary.tasks[name] = (
            seed_stat([r.intraclass if r else None for r in rows]),
            seed_stat([r.alignment_error if r else None for r in rows]),
        )
    for cls in sorted({p.item_class for m in per_seed for p in m.picking}):
        rows = [next((p for p in m.picking if p.item_class == cls), None) for m in per_seed]
        summary.picking[cls] = tuple(  # type: ignore[assignment]
            seed_stat([getattr(p, attr) if p else None for p in rows])
            for attr in ("intraclass_same_item", "intraclass_same_class", "alignment_same_item", "alignment_same_class")
        )
    return summary


def tsne_projection(embeddings: np.ndarray, seed: int = 0, perplexity: float = 30.0) -> np.ndarray:
    """A 2-D t-SNE of the embeddings under the cosine metric (fig. S5), deterministic for a seed.

    sklearn's TSNE (installed with sentence-transformers) is used rather than our own implementation.
    """
    from sklearn.manifold import TSNE

    x = _unit(embeddings).astype(np.float64)
    n = x.shape[0]
    if n < 3:
        raise IailError(f"t-SNE: need at least 3 embeddings, got {n}")
    perplexity = min(perplexity, (n - 1) / 3.0)
    # Exact gradients: for the paper's ~120 held-out samples they are several times faster than Barnes-Hut here.
    method = "exact" if n <= 1000 else "barnes_hut"
    tsne = TSNE(n_components=2, perplexity=perplexity, metric="cosine", init="pca", random_state=seed, method=method)
    return tsne.fit_transform(x)
