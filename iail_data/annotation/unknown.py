"""'Unknown' samples: action sequences drawn from a robot's generator at states from its dataset, stored and labelled
as a companion LeRobot dataset (`<root>-unknown`) with their provenance.

Three labelling modes:
- `paper`: every sample is "unknown", as the paper does for real robots that cannot be asked what a sample would do;
- `executed` (the default when an executor is given, such as the simulated world's): each sample is executed and
  labelled by what it achieved with the label generator's levels; only samples achieving nothing or something
  invalid are "unknown". Its frames are the executed trajectory, as a recorder would store it;
- `novelty`: for real data without an executor, only samples far from the robot's own trajectories are kept (and
  labelled "unknown"); a sample is far when its distance to the nearest dataset trajectory exceeds the given quantile
  of the dataset's own nearest-neighbour distances.

Samples can also be hard negatives: drawn with a `RankingSampler`, each is the candidate of many that an intention
space ranks highest against its episode's own motion (what imitation would execute to imitate that episode), and
with `misses_only` only those that do not achieve their episode's intent are stored (`iail_models.hard_negatives`).

The data side never imports the model code: it takes any object with `sample()` and `provenance()`, or `rank()`.
"""

from __future__ import annotations

import shutil
import tempfile
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from scipy.spatial import cKDTree

from iail_data.annotation.labels import UNKNOWN_LABEL, LabelGenerator
from iail_data.annotation.store import AnnotationError, Label, now_iso, write_annotation_set
from iail_data.annotation.vocabulary import Vocabulary, load_vocabulary
from iail_data.dataset_writer import Episode, write_episodes
from iail_data.intent import INTENT_METADATA_KEY, Intent
from iail_data.robot_spec import get_robot_spec
from iail_data.trajectory import Trajectories, load_trajectories

MODES = ("paper", "executed", "novelty")
UNKNOWN_METADATA_KEY = "unknown_sample"  # where a companion episode keeps its provenance


class ActionSampler(Protocol):
    """What the data side needs of a generator: actions for states, and where they came from."""

    def sample(self, states: np.ndarray, n_per_state: int, seed: int) -> np.ndarray:
        """(N, S) states in dataset units -> (N, n_per_state, H, A) action sequences, z from the prior."""
        ...

    def provenance(self) -> dict[str, Any]: ...


@runtime_checkable
class RankingSampler(Protocol):
    """A sampler that picks, at each state, one action sequence by how it compares with the episode's own."""

    def rank(self, states: np.ndarray, demonstrations: np.ndarray, seed: int) -> np.ndarray:
        """(N, S) states and the episodes' own (N, H, A) actions -> (N, H, A): one chosen action sequence each."""
        ...

    def provenance(self) -> dict[str, Any]: ...


@dataclass
class ExecutedSamples:
    """What executing M samples gave: the outcome of each and its trajectory as a recorder would store it."""

    intents: list[Intent]
    state_frames: np.ndarray  # (M, H, state_dim): the robot's state before each action; frame 0 is the sample's s
    context_frames: np.ndarray | None  # (M, H, context_dim) perceived along them; None for a robot without context


class Executor(Protocol):
    """What the data side needs of a world to label samples by execution (`iail_data.annotation.sim_executor`)."""

    def execute(
        self, metadata: list[dict[str, Any]], states: np.ndarray, actions: np.ndarray, taken_away: bool = False
    ) -> ExecutedSamples:
        """metadata of each sample's source episode, states (M, S) and actions (M, H, A) in dataset units;
        `taken_away`: from the starts `take_away` made."""
        ...

    def take_away(self, metadata: dict[str, Any], state: np.ndarray, seed: int) -> np.ndarray | None:
        """The state s of an episode's start with the item it acts on gone (its class, from everywhere), as the
        robot would sense it; None when the episode acts on no item lying in the world."""
        ...


@dataclass
class UnknownResult:
    root: Path
    out: Path
    mode: str
    drawn: int
    stored: int
    unknown: int
    version: str
    provenance: dict[str, Any]
    achieved: dict[str, int] = field(default_factory=dict)  # intent key -> samples (executed mode)
    novelty_threshold: float | None = None
    missed: int | None = None  # with misses_only: samples that did not achieve their episode's intent (all stored)

    @property
    def valid_rate(self) -> float:
        """Share of stored samples that achieved a task (executed mode); 0 for the other modes."""
        return (self.stored - self.unknown) / self.stored if self.stored else 0.0


def companion_root(root: Path | str) -> Path:
    root = Path(root)
    return root.with_name(f"{root.name}-unknown")


def _features(states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    return np.concatenate([states.reshape(len(states), -1), actions.reshape(len(actions), -1)], axis=1)


def novelty_scores(traj: Trajectories, states: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of each sample (s, a) to its nearest dataset trajectory, and the dataset's own leave-one-out
    nearest-neighbour distances, both in the dataset's z-scored feature space (scipy's KD-tree does the search)."""
    data = _features(traj.states, traj.actions).astype(np.float64)
    mean, std = data.mean(axis=0), data.std(axis=0)
    std = np.where(std > 1e-6, std, 1.0)
    z_data = (data - mean) / std
    z_samples = (_features(states, actions).astype(np.float64) - mean) / std
    tree = cKDTree(z_data)
    sample_d, _ = tree.query(z_samples, k=1)
    if len(z_data) > 1:
        self_d, _ = tree.query(z_data, k=2)
        own = self_d[:, 1]
    else:
        own = np.zeros(1)
    return np.asarray(sample_d), np.asarray(own)


def _frames(
    s: np.ndarray, h: int, sd: int, executed: ExecutedSamples | None, k: int
) -> tuple[np.ndarray, np.ndarray | None]:
    """Sample k's recorded frames (state (H, sd), context (H, C) or None). An executed sample is stored as it ran, so
    a dynamics model can learn from it (`iail_models.dynamics`); one that never ran has no trajectory, so its state
    is repeated on every frame. Either way frame 0 is s, which is what the trajectory tensor reads back."""
    context = np.repeat(s[None, sd:], h, axis=0) if len(s) > sd else None
    if executed is None:
        return np.repeat(s[None, :sd], h, axis=0), context
    state = np.array(executed.state_frames[k], dtype=np.float32)
    state[0] = s[:sd]
    if context is not None and executed.context_frames is not None:
        context = np.array(executed.context_frames[k], dtype=np.float32)
        context[0] = s[sd:]
    return state, context


def _taken_away_starts(
    traj: Trajectories, executor: Executor, count: int, rng: np.random.Generator, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """`count` (episode row, state with the target taken away) pairs, rows in a seeded order, each row used again
    only once every row whose episode acts on a lying item has been."""
    rows, states = [], []
    for row in map(int, rng.permutation(len(traj))):
        state = executor.take_away(traj.metadata[row], traj.states[row], seed=seed * 1_000_003 + row)
        if state is not None:
            rows.append(row)
            states.append(state)
            if len(rows) == count:
                break
    if not rows:
        raise AnnotationError(f"{traj.root}: no episode acts on an item lying in the world, so none can be taken away")
    eligible = list(rows)
    while len(rows) < count:  # fewer eligible episodes than samples: go round them again with fresh sensing
        row = eligible[len(rows) % len(eligible)]
        states.append(executor.take_away(traj.metadata[row], traj.states[row], seed=seed * 1_000_003 + row + len(rows)))
        rows.append(row)
    rows_arr = np.array(rows)
    order = np.argsort(rows_arr, kind="stable")  # grouped by episode, as the executor batches them
    return rows_arr[order], np.stack(states)[order].astype(traj.states.dtype)


def draw_unknown_samples(
    root: Path | str,
    sampler: ActionSampler | RankingSampler,
    count: int,
    seed: int = 0,
    mode: str | None = None,
    executor: Executor | None = None,
    out: Path | str | None = None,
    novelty_quantile: float = 0.95,
    variants: int = 2,
    vocab: Vocabulary | None = None,
    replace: bool = False,
    created_at: str | None = None,
    take_away: bool = False,
    phases: tuple[str, ...] = (),
    misses_only: bool = False,
) -> UnknownResult:
    """Draw `count` samples at states picked (seeded) from the dataset and write the labelled companion dataset.

    `take_away` (executed mode): draw them instead where the episode's target item is gone, its whole class taken
    away: the generator, which has only seen worlds with the item, reaches for it anyway, and executed those motions
    achieve nothing (or pick something else). They teach the motion encoder that the same reach means "unknown"
    when the context shows nothing of the class there (Fig. 3D's world with no cup).

    `phases`: draw only at episodes whose intent is of one of these phases ("picking"). `misses_only` (executed
    mode): store only the samples that did not achieve their own episode's intent; with a `RankingSampler` those are
    the hard negatives, near misses the intention space ranked first."""
    root = Path(root)
    mode = mode or ("executed" if executor is not None else "paper")
    if mode not in MODES:
        raise AnnotationError(f"unknown-sample mode {mode!r} is not one of {', '.join(MODES)}")
    if mode == "executed" and executor is None:
        raise AnnotationError(f"{root}: mode 'executed' needs an executor (a simulated world); use paper or novelty")
    if count < 1:
        raise AnnotationError(f"count must be at least 1, got {count}")
    out = Path(out) if out is not None else companion_root(root)
    if out.exists() and not replace:
        raise AnnotationError(f"{out}: already exists (pass replace to draw a new set)")
    if misses_only and mode != "executed":
        raise AnnotationError(f"{root}: keeping only the misses needs mode 'executed', not {mode!r}")
    traj = load_trajectories(root)
    spec = get_robot_spec(traj.robot)
    rng = np.random.default_rng(seed)
    rows = _rows_of_phases(traj, phases)
    if take_away:
        if mode != "executed":
            raise AnnotationError(f"{root}: taking the target away needs mode 'executed', not {mode!r}")
        if phases:
            raise AnnotationError(f"{root}: taking the target away picks its own episodes; leave the phases out")
        picks, states = _taken_away_starts(traj, executor, count, rng, seed)
    else:
        picks = np.sort(rng.choice(rows, size=count, replace=count > len(rows)))
        states = traj.states[picks]
    if isinstance(sampler, RankingSampler):
        actions = np.asarray(sampler.rank(states, traj.actions[picks], seed))[:, None]
    else:
        actions = np.asarray(sampler.sample(states, 1, seed))
    want = (count, 1, traj.horizon, traj.action_dim)
    if actions.shape != want:
        raise AnnotationError(f"sampler returned actions of shape {actions.shape}, the dataset needs {want}")
    actions = actions[:, 0].astype(np.float32)
    if not np.isfinite(actions).all():
        raise AnnotationError("sampler returned non-finite actions")
    provenance = dict(sampler.provenance())
    stamp = created_at or now_iso()
    annotator = str(provenance.get("name") or provenance.get("path") or "generator")

    keep = np.ones(count, dtype=bool)
    threshold = None
    scores = np.zeros(count)
    intents: list[Intent | None] = [None] * count
    executed: ExecutedSamples | None = None
    if mode == "novelty":
        scores, own = novelty_scores(traj, states, actions)
        threshold = float(np.quantile(own, novelty_quantile))
        keep = scores > threshold
        if not keep.any():
            raise AnnotationError(
                f"{root}: none of the {count} samples lies farther from the data than its {novelty_quantile:.0%} "
                f"nearest-neighbour distance ({threshold:.3f}); draw more or lower the quantile"
            )
    elif mode == "executed":
        assert executor is not None
        executed = executor.execute([traj.metadata[int(p)] for p in picks], states, actions, taken_away=take_away)
        intents = list(executed.intents)
        if len(intents) != count or len(executed.state_frames) != count:
            raise AnnotationError(
                f"executor returned {len(intents)} outcomes and {len(executed.state_frames)} trajectories for "
                f"{count} samples"
            )
        if misses_only:
            keep = np.array([_missed(i, traj.metadata[int(p)]) for i, p in zip(intents, picks, strict=True)])
            if not keep.any():
                raise AnnotationError(
                    f"{root}: every one of the {count} samples achieved its episode's intent, so there is no miss to "
                    "store; draw more"
                )

    vocab = vocab or load_vocabulary()
    generator = LabelGenerator(vocab, variants=variants, seed=seed)
    episodes: list[Episode] = []
    labels: dict[int, list[Label]] = {}
    achieved: Counter[str] = Counter()
    sd = spec.state_dim
    for k in np.flatnonzero(keep):
        intent = intents[k]
        if intent is not None:
            achieved[intent.key()] += 1
            these = generator.labels(intent, salt=int(k), source="sim", annotator=annotator, created_at=stamp)
        else:
            these = [Label(UNKNOWN_LABEL, 0, "generated", annotator, stamp)]
        source_episode = int(traj.episode_index[picks[k]])
        metadata: dict[str, Any] = {
            UNKNOWN_METADATA_KEY: {
                "mode": mode,
                "generator": provenance,
                "seed": seed,
                "sample": int(k),
                "source_dataset": str(root.resolve()),
                "source_episode": source_episode,
                "state_frames": "executed" if executed is not None else "initial state repeated",
                **({"taken_away": "the target's item class"} if take_away else {}),
                **({"novelty": float(scores[k]), "novelty_threshold": threshold} if mode == "novelty" else {}),
            }
        }
        if intent is not None:
            metadata[INTENT_METADATA_KEY] = intent.to_dict()
        labels[len(episodes)] = these
        state, context = _frames(states[k], actions.shape[1], sd, executed, k)
        episodes.append(Episode(state=state, action=actions[k], task=these[0].text, context=context, metadata=metadata))

    out.parent.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".unknown", dir=out.parent))
    try:
        staged = scratch / out.name
        write_episodes(spec, episodes, staged)
        version = write_annotation_set(staged, labels, note=f"unknown samples, mode {mode}", created_at=stamp)
        if out.exists():
            out.rename(scratch / f"{out.name}.old")
        staged.rename(out)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    unknown = sum(1 for lbs in labels.values() if lbs[0].text == UNKNOWN_LABEL)
    return UnknownResult(
        root=root,
        out=out,
        mode=mode,
        drawn=count,
        stored=len(episodes),
        unknown=unknown,
        version=version,
        provenance=provenance,
        achieved=dict(sorted(achieved.items())),
        novelty_threshold=threshold,
        missed=int(keep.sum()) if misses_only else None,
    )


def _missed(outcome: Intent | None, episode: dict[str, Any]) -> bool:
    """The sample did not achieve what its source episode did."""
    own = episode.get(INTENT_METADATA_KEY)
    return outcome is None or own is None or outcome.key() != Intent.from_dict(own).key()


def _rows_of_phases(traj: Trajectories, phases: tuple[str, ...]) -> np.ndarray:
    """The dataset rows whose episode's intent is of one of `phases` (every row when none is named)."""
    if not phases:
        return np.arange(len(traj))
    found = [(m.get(INTENT_METADATA_KEY) or {}).get("phase") for m in traj.metadata]
    rows = np.flatnonzero([phase in phases for phase in found])
    if not len(rows):
        have = ", ".join(sorted({p for p in found if p})) or "none recorded"
        raise AnnotationError(f"{traj.root}: no episode of phase {' or '.join(phases)} (its phases: {have})")
    return rows
