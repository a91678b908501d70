"""Automatic annotation of 10,000 episodes (goal: under 10 s): label generation and the dataset rewrite side by side."""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from iail_data.annotation import read_episode_labels
from iail_data.annotation.auto import auto_annotate, propose_labels
from iail_data.annotation.vocabulary import load_vocabulary
from iail_data.dataset_writer import Episode, write_episodes
from iail_data.intent import PHASES, Intent
from iail_data.paths import home_subdir
from iail_data.robot_spec import get_robot_spec

EPISODES = int(os.environ.get("BENCH_ANNOTATE_EPISODES", "10000"))
FRAMES = 20
GOAL_S = 10.0


def _intents(n: int, seed: int) -> list[Intent]:
    vocab = load_vocabulary()
    rng = np.random.default_rng(seed)
    items = list(vocab.items)
    place_of = {
        "monitoring": ["M1", "M2", "M3", "M4"],
        "picking": ["I1", "I2", "I3"],
        "prepare_handover": ["I2", "I3"],
        "complete_handover": ["I2", "I3"],
        "delivery": ["D1", "D2"],
    }
    out = []
    for _ in range(n):
        phase = PHASES[int(rng.integers(len(PHASES)))]
        place = place_of[phase][int(rng.integers(len(place_of[phase])))]
        item = None if phase == "monitoring" else vocab.item_ref(items[int(rng.integers(len(items)))])
        out.append(Intent(phase, place, item))
    return out


def _dataset(root: Path, n: int) -> None:
    spec = get_robot_spec("spark")
    rng = np.random.default_rng(0)
    state = rng.normal(size=(FRAMES, spec.state_dim))
    action = rng.normal(size=(FRAMES, spec.action_dim))
    context = np.zeros((FRAMES, spec.context_dim)) if spec.context_dim else None
    episodes = (
        Episode(state=state, action=action, task="recorded", context=context, metadata={"intent": i.to_dict()})
        for i in _intents(n, seed=1)
    )
    write_episodes(spec, episodes, root)


def _cached_dataset(n: int) -> Path:
    """The unannotated input, built once through the dataset writer (minutes for 10,000) and kept in the data home."""
    cached = home_subdir("bench") / f"annotate-spark-{n}x{FRAMES}"
    if not cached.exists():
        start = time.perf_counter()
        _dataset(cached, n)
        took = time.perf_counter() - start
        print(f"setup: wrote {n} episodes x {FRAMES} frames in {took:.1f} s (cached in {cached}; not timed)")
    return cached


def _layout_costs(root: Path) -> None:
    """The data-file write alone, side by side: lerobot's one row group per episode (what the store writes) against
    one row group per file, on the same annotated table."""
    from iail_data.annotation.store import _write_one_row_group_per_episode

    path = next((root / "data").rglob("*.parquet"))
    table = pq.ParquetFile(path).read().combine_chunks()
    target = root.parent / "layout.parquet"
    start = time.perf_counter()
    _write_one_row_group_per_episode(table, target)
    per_episode = time.perf_counter() - start
    start = time.perf_counter()
    pq.write_table(table, target, row_group_size=table.num_rows)
    single = time.perf_counter() - start
    print(
        f"data file write ({table.num_rows} frames): one row group per episode {per_episode:.2f} s, one per file "
        f"{single:.2f} s, ratio {per_episode / single:.0f}x"
    )


def main() -> None:
    scratch = Path(tempfile.mkdtemp(prefix="bench-annotate-"))
    try:
        root = scratch / "spark"
        shutil.copytree(_cached_dataset(EPISODES), root)
        vocab = load_vocabulary()

        start = time.perf_counter()
        proposals = propose_labels(root, vocab, variants=2, seed=0, created_at="2026-01-01T00:00:00Z")
        generate_s = time.perf_counter() - start

        start = time.perf_counter()
        result = auto_annotate(root, vocab, variants=2, seed=0, created_at="2026-01-01T00:00:00Z")
        total_s = time.perf_counter() - start

        start = time.perf_counter()
        labels = read_episode_labels(root)
        read_s = time.perf_counter() - start
        assert len(labels) == len(proposals) == EPISODES
        per_episode = sorted({len({lb.level for lb in lbs}) for lbs in labels.values()})
        print(f"episodes: {EPISODES}, labels: {result.labels}, levels per episode: {per_episode}")
        print(f"label generation alone: {generate_s:.2f} s")
        print(
            f"auto annotation (generate + write set + rewrite data/meta): {total_s:.2f} s "
            f"(goal < {GOAL_S:.0f} s: {'met' if total_s < GOAL_S else 'MISSED'})"
        )
        print(
            f"write share: {(total_s - generate_s) / total_s:.0%} of the total; "
            f"ratio total / generation {total_s / generate_s:.1f}x"
        )
        print(f"read the set back: {read_s:.2f} s ({EPISODES / read_s:,.0f} episodes/s)")
        _layout_costs(root)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
