"""How good each generator's candidates are where it matters: prior samples at held-out start states, executed in the
simulated world. Imitation can only choose among the candidates a generator offers, so this bounds what the team
protocol can reach, and it is measured on states the generator never saw (on its training states a small VAE can
look perfect by remembering them)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from iail_data.annotation.sim_executor import WorldExecutor
from iail_data.errors import IailError
from iail_data.intent import INTENT_METADATA_KEY, Intent
from iail_data.sim.world import World
from iail_data.trajectory import load_trajectories


@dataclass(frozen=True)
class GeneratorQuality:
    robot: str
    heldout: str
    states: int
    samples_per_state: int
    task_rate: float  # executed sample achieves some task (neither nothing nor an invalid motion)
    expert_phase_rate: float  # achieves the phase (picking, delivery...) the expert achieved from that state
    expert_intent_rate: float  # achieves exactly the expert's intent (the same item, place)

    def to_dict(self) -> dict:
        return asdict(self)


def generator_quality(
    generator, root: Path | str, world: World, samples_per_state: int = 8, limit: int | None = 40, seed: int = 0
) -> GeneratorQuality:
    """Execute `samples_per_state` prior samples at each of (up to `limit`) held-out start states of `root`."""
    traj = load_trajectories(root)
    idx = np.arange(len(traj))
    if limit is not None and len(idx) > limit:
        idx = np.sort(np.random.default_rng(seed).choice(idx, limit, replace=False))
    expert = []
    for i in idx:
        stored = traj.metadata[int(i)].get(INTENT_METADATA_KEY)
        if stored is None:
            raise IailError(
                f"{root}: episode {int(traj.episode_index[i])} has no stored intent (not a simulated dataset)"
            )
        expert.append(Intent.from_dict(stored))
    actions = np.asarray(generator.sample(traj.states[idx], samples_per_state, seed=seed), dtype=np.float32)
    k = samples_per_state
    flat = actions.reshape(len(idx) * k, traj.horizon, traj.action_dim)
    metadata = [traj.metadata[int(i)] for i in idx for _ in range(k)]
    outcomes = WorldExecutor(world, traj.robot)(metadata, np.repeat(traj.states[idx], k, axis=0), flat)
    wanted = [e for e in expert for _ in range(k)]
    return GeneratorQuality(
        robot=traj.robot,
        heldout=str(root),
        states=len(idx),
        samples_per_state=k,
        task_rate=float(np.mean([o.is_task for o in outcomes])),
        expert_phase_rate=float(np.mean([o.phase == e.phase for o, e in zip(outcomes, wanted, strict=True)])),
        expert_intent_rate=float(np.mean([o.to_dict() == e.to_dict() for o, e in zip(outcomes, wanted, strict=True)])),
    )
