"""Hard negatives for the motion encoders: the candidates a trained intention space ranks first, executed.

Imitation executes the argmax of Eq. 10 over thousands of a learner's candidates, and that is where a motion
encoder's errors are largest: a near miss that reads as the demonstrated pick outranks the real grasps (Pepper's
substitute in Fig. 3D, docs/lab-notebook.md "Stop 44"). Prior samples drawn one per state rarely land there. A
`RankedSampler` draws K candidates at each of a dataset's starts and keeps the one the space ranks highest against
that episode's own motion, which is what imitating the episode would execute; labelled by execution (`iail annotate
unknown --rank-with`), the ones that miss teach the next intention space what its predecessor got wrong.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from iail_models.bundle import IntentionBundle
from iail_models.generator import Generator
from iail_models.imitation.scoring import overall, v_aligned, v_valid


class RankedSampler:
    """A generator's candidates at each start, the best of `candidates` by Eq. 10 against the episode's own motion
    (encoded with the robot's own motion encoder, as a demonstrator's would be)."""

    def __init__(
        self,
        generator: Generator,
        bundle: IntentionBundle,
        candidates: int = 1024,
        provenance: dict[str, Any] | None = None,
        bundle_provenance: dict[str, Any] | None = None,
        progress: Callable[[int], None] = lambda _n: None,
    ):
        if candidates < 1:
            raise ValueError(f"candidates must be at least 1, got {candidates}")
        self.robot = generator.config.robot
        bundle.encoder(self.robot)  # one line naming the robot when the bundle has no encoder for it
        self.generator, self.bundle, self.candidates = generator, bundle, candidates
        self._provenance = dict(provenance or {})
        self._bundle_provenance = dict(bundle_provenance or {})
        self._last_seed: int | None = None
        self.progress = progress  # called with 1 after each start: thousands of starts take minutes

    def rank(self, states: np.ndarray, demonstrations: np.ndarray, seed: int) -> np.ndarray:
        """(N, S) starts and their episodes' (N, H, A) actions -> (N, H, A): at each start the best of K candidates.
        One start at a time, so memory stays at K candidates whatever N is; start i draws with seed + i."""
        self._last_seed = int(seed)
        states = np.asarray(states, dtype=np.float32)
        chosen = np.empty_like(np.asarray(demonstrations, dtype=np.float32))
        with torch.no_grad():
            demos = torch.as_tensor(self.bundle.encode_motion(self.robot, states, demonstrations))
            unknown = self.bundle.unknown_encoding()
            for i in range(len(states)):
                drawn = np.asarray(self.generator.sample(states[i : i + 1], self.candidates, seed=seed + i))[0]
                embedded = torch.as_tensor(
                    self.bundle.encode_motion(self.robot, np.repeat(states[i : i + 1], self.candidates, 0), drawn)
                )
                score = overall(v_valid(embedded, unknown), v_aligned(embedded, demos[i]))
                chosen[i] = drawn[int(torch.argmax(score))]
                self.progress(1)
        return chosen

    def provenance(self) -> dict[str, Any]:
        return {
            "robot": self.robot,
            **self._provenance,
            "seed": self._last_seed,
            "ranked_by": {**self._bundle_provenance, "candidates": self.candidates, "score": "Eq. 10 against the "
                          "episode's own motion"},
        }  # fmt: skip
