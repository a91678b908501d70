"""`viz embeddings` at scale: 20,000 trajectories encoded, projected and written as a recording (goal: under 10 s)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from iail_models.motion_encoder import MotionEncoder, MotionEncoderConfig
from iail_models.viz.embeddings import EmbeddingSet, save_embedding_view

TRAJECTORIES = 20_000
ROBOTS = ("diablo", "pepper", "spark", "cuboat")
LABELS = 200
UNKNOWN_SHARE = 0.1
STATE_DIM, HORIZON, ACTION_DIM, EMBED = 12, 20, 4, 64


def _unit(x: np.ndarray) -> np.ndarray:
    return (x / np.linalg.norm(x, axis=-1, keepdims=True)).astype(np.float32)


def _embedding_set(n: int, points: np.ndarray, rng: np.random.Generator) -> EmbeddingSet:
    texts = [f"pick item {i} and deliver it to D{i % 2 + 1}" for i in range(LABELS)]
    label_of = rng.integers(0, LABELS, n)
    tasks = [texts[i] for i in label_of]
    for i in np.flatnonzero(rng.random(n) < UNKNOWN_SHARE):
        tasks[i] = "unknown"
    robots = [ROBOTS[i % len(ROBOTS)] for i in range(n)]
    return EmbeddingSet(
        points[:n],
        robots,
        tasks,
        list(ROBOTS),
        texts,
        _unit(rng.normal(size=(LABELS, EMBED))),
        "unknown",
        _unit(rng.normal(size=EMBED)),
    )


def main() -> None:
    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    # The real encoder class, untrained: encoding costs the same as with trained weights.
    encoder = MotionEncoder(MotionEncoderConfig("bench", STATE_DIM, HORIZON, ACTION_DIM, embed_dim=EMBED)).eval()
    states = rng.normal(size=(TRAJECTORIES, STATE_DIM)).astype(np.float32)
    actions = rng.normal(size=(TRAJECTORIES, HORIZON, ACTION_DIM)).astype(np.float32)
    t = time.perf_counter()
    with torch.no_grad():
        points = np.asarray(encoder.encode(states, actions), dtype=np.float32)
    encode_s = time.perf_counter() - t
    with tempfile.TemporaryDirectory() as tmp:
        timings = {}
        for n in (2_000, TRAJECTORIES):
            es = _embedding_set(n, points, rng)
            t = time.perf_counter()
            summary = save_embedding_view(es, Path(tmp) / f"emb{n}.rrd")
            timings[n] = time.perf_counter() - t
            size = summary.path.stat().st_size / 1e6
            print(
                f"{n:6d} trajectories ({summary.unknown_samples} unknown, {summary.anchors} label anchors): "
                f"recording {timings[n]:.2f} s, {size:.1f} MB"
            )
    total = encode_s + timings[TRAJECTORIES]
    print(f"encode {TRAJECTORIES} trajectories      {encode_s:.2f} s")
    print(f"encode + PCA + write at {TRAJECTORIES}: {total:.2f} s (goal < 10 s: {'met' if total < 10 else 'MISSED'})")
    print(f"time ratio 20,000 / 2,000 trajectories: {timings[TRAJECTORIES] / timings[2_000]:.2f}x for 10x the points")


if __name__ == "__main__":
    main()
