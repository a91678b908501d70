"""Run under torchrun by test_train_ddp.py: trains a generator and an intention space, rank 0 writes the losses."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from iail_models.training.generator_training import GeneratorTrainConfig
from iail_models.training.intention_training import IntentionTrainConfig
from iail_models.training.runs import run_generator_training, run_intention_training

GEN = GeneratorTrainConfig(steps=15, batch_size=32, checkpoint_every=1000, seed=2)
INT = IntentionTrainConfig(steps=15, batch_size=32, checkpoint_every=1000, seed=2, holdout_fraction=0.0)
# Encoders that read items, at a batch so small that a rank's shard often holds no row of some arm.
READING = IntentionTrainConfig(
    steps=15, batch_size=4, checkpoint_every=1000, seed=2, holdout_fraction=0.0, read_items=True,
    action_stats="per_step",
)  # fmt: skip


def main(out: Path, boat: Path, diablo: Path, run_root: Path, *arms: Path) -> None:
    gen = run_generator_training("cuboat", boat, GEN, run_dir=run_root / "gen", register=False)
    inten = run_intention_training([boat, diablo], INT, run_dir=run_root / "int", register=False)
    reading = run_intention_training(list(arms), READING, run_dir=run_root / "read", register=False)
    if gen.model_dir is not None:  # rank 0 saves the model; the others only train
        out.write_text(json.dumps({"generator": gen.losses, "intention": inten.losses, "reading": reading.losses}))


if __name__ == "__main__":
    main(*(Path(a) for a in sys.argv[1:]))
