"""How good each generator's candidates are where it matters: prior samples at held-out start states, executed in the
simulated world. Imitation can only choose among the candidates a generator offers, so this bounds what the team
protocol can reach, and it is measured on states the generator never saw (on its training states a small VAE can
look perfect by remembering them).

With an intention bundle it also measures the other half: whether association picks a good candidate when there is
one. Each held-out expert trajectory is demonstrated to its own robot (the easiest case, no embodiment gap) and the
candidate with the highest V = V_aligned + V_valid (Eqs. 6-10, thresholds aside) is compared with the oracle that
knows every candidate's outcome. A large gap between "some candidate does it" and "the chosen one does" says the
intention space, not the generator, is what loses the task.

It also replays each held-out expert's own recorded actions through the robot's driver from the same start, without
and with the world's actuator noise: what a generator that reproduced the expert exactly would achieve. The recorded
actions came from a closed-loop expert that corrected its own noise on the way, so even they can fail when replayed
(with an open-loop driver, Pepper's picks: the hand must meet the item within 6 cm after a drive whose heading noise
grows with distance); that share of the failures is the execution's, not the generator's."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from iail_data.annotation.sim_executor import WorldExecutor
from iail_data.errors import IailError
from iail_data.intent import INTENT_METADATA_KEY, Intent
from iail_data.sim.world import World
from iail_data.trajectory import load_trajectories
from iail_models.imitation.calibration import acceptance_key
from iail_models.imitation.scoring import overall, v_aligned, v_valid


@dataclass(frozen=True)
class GeneratorQuality:
    robot: str
    heldout: str
    states: int
    samples_per_state: int
    task_rate: float  # executed sample achieves some task (neither nothing nor an invalid motion)
    expert_phase_rate: float  # achieves the phase (picking, delivery...) the expert achieved from that state
    expert_intent_rate: float  # achieves exactly the expert's intent (the same item, place)
    # With a bundle: self-imitation of the held-out expert among the same samples (None without one).
    oracle_rate: float | None = None  # some sample achieves what imitation accepts (acceptance_key) of the expert's
    chosen_rate: float | None = None  # the sample with the highest V does
    selection_auc: float | None = None  # P(V of an accepted sample > V of a rejected one), states with both
    # The held-out expert's recorded actions replayed achieve its exact intent: noise-free as the samples
    # above, and under the world's actuator noise as the team protocol executes (a file before these: None).
    replay_rate: float | None = None
    replay_noisy_rate: float | None = None
    # The decoded posterior mean of each held-out expert trajectory, executed, achieves its exact intent: how precise
    # the decoder is once z is right. Far above `expert_intent_rate`, the prior's z is what loses the task
    # (`bench/bench_item_selecting_decoder.py`). None for a candidate source without an encoder, or a file before it.
    posterior_rate: float | None = None
    # Where the samples' z came from (`Generator.prior_description`); None for a candidate source without a prior.
    prior: str | None = None

    def to_dict(self) -> dict:
        return asdict(self)


def generator_quality(
    generator,
    root: Path | str,
    world: World,
    samples_per_state: int = 16,
    limit: int | None = 40,
    seed: int = 0,
    bundle=None,
) -> GeneratorQuality:
    """Execute `samples_per_state` prior samples at each of (up to `limit`) held-out start states of `root`; with
    `bundle` (an IntentionBundle), also choose among them by V as self-imitation of each held-out trajectory."""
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
    executor = WorldExecutor(world, traj.robot)
    outcomes = executor(metadata, np.repeat(traj.states[idx], k, axis=0), flat)
    wanted = [e for e in expert for _ in range(k)]
    selection = {}
    if bundle is not None:
        accepted = np.array(
            [o.is_task and acceptance_key(o) == acceptance_key(e) for o, e in zip(outcomes, wanted, strict=True)]
        ).reshape(len(idx), k)
        selection = _selection(bundle, traj, idx, flat, accepted)
    return GeneratorQuality(
        robot=traj.robot,
        heldout=str(root),
        states=len(idx),
        samples_per_state=k,
        task_rate=float(np.mean([o.is_task for o in outcomes])),
        expert_phase_rate=float(np.mean([o.phase == e.phase for o, e in zip(outcomes, wanted, strict=True)])),
        expert_intent_rate=float(np.mean([o.to_dict() == e.to_dict() for o, e in zip(outcomes, wanted, strict=True)])),
        **selection,
        **_replay(executor, traj, idx, expert, seed),
        posterior_rate=_posterior_rate(generator, executor, traj, idx, expert),
        prior=generator.prior_description() if hasattr(generator, "prior_description") else None,
    )


def _posterior_rate(generator, executor: WorldExecutor, traj, idx: np.ndarray, expert: list[Intent]) -> float | None:
    if not hasattr(generator, "reconstruct"):
        return None
    decoded = np.asarray(generator.reconstruct(traj.states[idx], traj.actions[idx]), dtype=np.float32)
    achieved = executor([traj.metadata[int(i)] for i in idx], traj.states[idx], decoded)
    return float(np.mean([a.to_dict() == e.to_dict() for a, e in zip(achieved, expert, strict=True)]))


def _replay(executor: WorldExecutor, traj, idx: np.ndarray, expert: list[Intent], seed: int) -> dict[str, float]:
    """Each held-out episode's recorded actions run through the driver from its rebuilt start, noise-free and noisy."""
    rng = np.random.default_rng(seed)
    clean, noisy = [], []
    for i, intent in zip(idx, expert, strict=True):
        ws = executor.start_state(traj.metadata[int(i)], traj.states[int(i)])
        actions = traj.actions[int(i)].astype(float)
        clean.append(executor.world.outcome(traj.robot, ws, actions).to_dict() == intent.to_dict())
        noisy.append(executor.world.outcome(traj.robot, ws, actions, rng).to_dict() == intent.to_dict())
    return {"replay_rate": float(np.mean(clean)), "replay_noisy_rate": float(np.mean(noisy))}


def _selection(bundle, traj, idx: np.ndarray, flat: np.ndarray, accepted: np.ndarray) -> dict[str, float | None]:
    """Oracle vs chosen-by-V rates and the AUC of V, with each held-out trajectory as its own demonstration."""
    n, k = accepted.shape
    with torch.no_grad():
        states = torch.as_tensor(traj.states[idx])
        demos = bundle.encode_motion(traj.robot, states, torch.as_tensor(traj.actions[idx])).float()  # (n, D)
        cands = bundle.encode_motion(traj.robot, states.repeat_interleave(k, 0), torch.as_tensor(flat)).float()
        cands = cands.reshape(n, k, -1)
        v = overall(v_valid(cands, bundle.unknown_encoding().float()), v_aligned(cands, demos[:, None, :])).numpy()
    chosen = accepted[np.arange(n), v.argmax(axis=1)]
    aucs = [
        float((v[i][accepted[i]][:, None] > v[i][~accepted[i]][None, :]).mean())
        for i in range(n)
        if accepted[i].any() and not accepted[i].all()
    ]
    return {
        "oracle_rate": float(accepted.any(axis=1).mean()),
        "chosen_rate": float(chosen.mean()),
        "selection_auc": float(np.mean(aucs)) if aucs else None,
    }
