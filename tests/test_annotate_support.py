"""Datasets the annotation tests share (no tests here): small spark / dual_arm datasets written through the writer."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from iail_data.dataset_writer import Episode, write_episodes
from iail_data.intent import Intent, ItemRef
from iail_data.robot_spec import get_robot_spec

YELLOW_TAPE = ItemRef("yellow_tape", "tape", {"colour": "yellow", "material": "plastic", "shape": "roll"})
WHITE_CUP = ItemRef("white_paper_cup", "cup", {"colour": "white", "material": "paper", "shape": "tapered"})


def spark_dataset(
    root: Path,
    intents: list[Intent | None],
    ends: list[tuple[float, float]] | None = None,
    loads: list[float] | None = None,
    length: int = 8,
    seed: int = 0,
) -> Path:
    """A spark dataset whose episode i carries intents[i] in its metadata (None: no intent) and drives from the arm
    bay to ends[i] (default the origin) with basket load loads[i] throughout (default empty)."""
    spec = get_robot_spec("spark")
    rng = np.random.default_rng(seed)
    episodes = []
    for i, intent in enumerate(intents):
        end = ends[i] if ends else (0.0, 0.0)
        t = np.linspace(0.0, 1.0, length)[:, None]
        xy = t * np.asarray(end)[None, :]
        load = np.full((length, 1), loads[i] if loads else 0.0)
        state = np.concatenate([xy, rng.normal(size=(length, 1)) * 0.1, load], axis=1)
        action = rng.normal(size=(length, spec.action_dim))
        metadata = {"intent": intent.to_dict()} if intent is not None else {"source": "bag"}
        context = np.zeros((length, spec.context_dim)) if spec.context_dim else None
        episodes.append(
            Episode(state=state, action=action, task=f"recorded episode {i}", context=context, metadata=metadata)
        )
    write_episodes(spec, episodes, root)
    return root
