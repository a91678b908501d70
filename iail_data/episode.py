"""One recorded trajectory, as the simulated world and the ingesters hand it to the dataset writer.

Its own module, apart from `dataset_writer`, so that running a world does not import lerobot (about 20 s here).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Episode:
    """One trajectory tau = (s, a) as recorded: per-frame state, context and action plus episode-level facts.

    `task` is the most detailed label (LeRobot's episode task); `metadata` is JSON-able and travels with the dataset
    (the simulated world's structured intent, an ingest's source file and time range, ...).
    """

    state: np.ndarray
    action: np.ndarray
    task: str
    context: np.ndarray | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def length(self) -> int:
        return int(self.state.shape[0])
