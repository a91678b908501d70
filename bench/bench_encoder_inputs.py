"""What a motion encoder's input must carry to tell a candidate that achieves its task from one that does not.

The measure behind the README's case for rollout features. One robot of the team world (Diablo by default, the one
whose candidates the intention space ranks worst): expert datasets, a generator trained on them, and executed
generator samples labelled with what they achieved (the "unknown" draw's executed mode). A classifier with the motion
encoder's size then learns the achieved task (or none) from four inputs, side by side, and is scored on fresh
candidates at held-out start states by the AUC of "achieves a task" against "does not":

- start state + flat actions (what the motion encoder reads today);
- the same + the executed state trajectory (the simulator's, a ceiling no robot has at run time);
- the same + the state trajectory predicted by a one-step dynamics model learned from the expert episodes'
  recorded transitions only (what a robot can have), and by one learned from the executed generator samples too
  (what `iail train intention --rollout --dynamics-from-samples` fits when the "unknown" samples were executed);
- the same + the executed states and the context perceived along them, and a learned rollout of both (the context
  adds inputs the classifier does not use well: Pepper 0.985 -> 0.954 executed, 0.913 -> 0.893 learned);
- the same + the body part of a rollout whose model also reads and predicts the context, fitted on the executed
  samples too: whether a grasp closes on an item depends on where the items are, which only the context says. It
  does not help: in one run for Pepper (600 episodes, 6,000 samples) its final `holding` error was 0.086 against
  0.078 without the context, its position errors larger, its AUC 0.927 against 0.922 (experts only: 0.921);
- start state + flat actions with an auxiliary head that regresses the executed trajectory (the cheaper idea).

This is a study of a design choice: the classifier is local to it, the dynamics model is the product's
(`iail_models.dynamics`, what `iail train intention --rollout` fits).
`python bench/bench_encoder_inputs.py [robot] [samples]`.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from iail_data.annotation.sim_executor import WorldExecutor
from iail_data.sim.generate import generate_datasets
from iail_data.sim.loader import load_world
from iail_data.trajectory import load_trajectories
from iail_models.dynamics import fit_forward_model
from iail_models.imitation.calibration import acceptance_key
from iail_models.training.generator_training import GeneratorTrainConfig, train_generator

EPISODES, HELD_OUT, TEST_SAMPLES, STEPS = 600, 40, 32, 4000


def _key(intent) -> tuple:
    return acceptance_key(intent) if intent.is_task else ("none",)


def _executed(world, robot, traj, actions_of):
    """Start state, actions, achieved key, executed states and the context perceived along them (noise-free) of every
    action sequence `actions_of(i)` gives."""
    executor = WorldExecutor(world, robot)
    rows = ([], [], [], [], [])
    for i in range(len(traj)):
        actions = actions_of(i)
        ws = executor.start_state(traj.metadata[i], traj.states[i])
        batch = world.execute_batch(robot, ws, actions)
        rows[0].append(np.repeat(traj.states[i : i + 1], len(actions), 0))
        rows[1].append(actions)
        rows[2].extend(_key(y) for y in batch.intents)
        rows[3].append(batch.states)
        rows[4].append(np.stack([world.perceive_frames(robot, ws, states, None, 0.0) for states in batch.states]))
    return (*(np.concatenate(r) for r in rows[:2]), rows[2], *(np.concatenate(r) for r in rows[3:]))


def _auc(x_train, y_train, x_test, y_test, none: int, aux=None) -> float:
    """Success-vs-failure AUC of a 2 x 256 SiLU classifier (4,000 Adam steps); `aux` (targets) adds a regression head
    on the same trunk."""
    torch.manual_seed(0)
    mean, std = x_train.mean(0), x_train.std(0) + 1e-6
    xt = torch.tensor((x_train - mean) / std, dtype=torch.float32)
    xe = torch.tensor((x_test - mean) / std, dtype=torch.float32)
    yt = torch.as_tensor(y_train)
    trunk = nn.Sequential(nn.Linear(xt.shape[1], 256), nn.SiLU(), nn.Linear(256, 256), nn.SiLU())
    head = nn.Linear(256, int(max(y_train.max(), y_test.max())) + 1)
    params = [*trunk.parameters(), *head.parameters()]
    if aux is not None:
        targets = torch.tensor((aux - aux.mean(0)) / (aux.std(0) + 1e-6), dtype=torch.float32)
        aux_head = nn.Linear(256, targets.shape[1])
        params += list(aux_head.parameters())
    opt = torch.optim.Adam(params, 1e-3)
    for _ in range(STEPS):
        j = torch.randint(0, len(xt), (256,))
        h = trunk(xt[j])
        loss = nn.functional.cross_entropy(head(h), yt[j])
        if aux is not None:
            loss = loss + ((aux_head(h) - targets[j]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        success = 1 - head(trunk(xe)).softmax(1)[:, none].numpy()
    ok = y_test != none
    return float((success[ok][:, None] > success[~ok][None, :]).mean())


@torch.no_grad()
def _rollout(model, start: np.ndarray, actions: np.ndarray) -> np.ndarray:
    return model.rollout(*(torch.as_tensor(x, dtype=torch.float32) for x in (start, actions))).numpy()


def main(robot: str = "diablo", samples: int = 6000) -> None:
    world = load_world("team")
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        generate_datasets(world, EPISODES, 0, Path(tmp) / "train", robots=[robot])
        generate_datasets(world, HELD_OUT, 1, Path(tmp) / "heldout", robots=[robot])
        train = load_trajectories(Path(tmp) / "train" / robot)
        held = load_trajectories(Path(tmp) / "heldout" / robot)
    generator = train_generator(train, GeneratorTrainConfig(steps=3000, checkpoint_every=10**9)).model.eval()
    per = max(1, samples // len(train))

    def sampled(traj, count, offset):
        return lambda i: np.asarray(generator.sample(traj.states[i : i + 1], count, seed=offset + i)[0], float)

    es, ea, ey, er, ec = _executed(world, robot, train, lambda i: train.actions[i : i + 1].astype(float))
    gs, ga, gy, gr, gc = _executed(world, robot, train, sampled(train, per, 0))
    ts, ta, ty, tr, tc = _executed(world, robot, held, sampled(held, TEST_SAMPLES, 10**6))
    # The product's dynamics model (`iail_models.dynamics`), fitted on the expert episodes' executed states; and one
    # fitted on the states with the context perceived along them (what the datasets record per frame).
    dynamics, _ = fit_forward_model(er[:, :-1], ea)
    full = [np.concatenate([r, c], -1) for r, c in ((er, ec), (gr, gc), (tr, tc))]
    context_dynamics, _ = fit_forward_model(full[0][:, :-1], ea)
    xs, xa, xr = np.concatenate([es, gs]), np.concatenate([ea, ga]), np.concatenate([er, gr])
    xf = np.concatenate(full[:2])
    # What `iail train intention --rollout --dynamics-from-samples` fits on executed "unknown" samples.
    sample_dynamics, _ = fit_forward_model(xr[:, :-1], xa)
    keys = sorted(set(ey + gy) | set(ty))
    y_train = np.array([keys.index(k) for k in ey + gy])
    y_test = np.array([keys.index(k) for k in ty])
    none = keys.index(("none",))
    pr, pt = _rollout(dynamics, xr[:, 0], xa), _rollout(dynamics, tr[:, 0], ta)
    pfr, pft = _rollout(context_dynamics, xf[:, 0], xa), _rollout(context_dynamics, full[2][:, 0], ta)
    psr, pst = _rollout(sample_dynamics, xr[:, 0], xa), _rollout(sample_dynamics, tr[:, 0], ta)
    # The context as part of the predicted state, fitted on the executed samples too; only its body part is read.
    sample_context_dynamics, _ = fit_forward_model(xf[:, :-1], xa)
    body = er.shape[-1]
    pcr = _rollout(sample_context_dynamics, xf[:, 0], xa)[..., :body]
    pct = _rollout(sample_context_dynamics, full[2][:, 0], ta)[..., :body]

    def flat(s, a, *more):
        return np.concatenate([s, a.reshape(len(a), -1), *(m.reshape(len(m), -1) for m in more)], 1)

    print(f"{robot}: {len(y_train)} labelled trajectories ({len(ey)} expert), {len(y_test)} held-out candidates "
          f"({np.mean(y_test == none):.0%} achieve nothing); built in {time.perf_counter() - start:.0f} s")  # fmt: skip
    print(f"  final-state error on held-out candidates (spread {np.round(tr[:, -1].std(0), 3).tolist()}):")
    fits = (("experts", pt), ("experts + executed samples", pst), ("+ samples, context too", pct))
    for name, predicted in fits:
        print(f"    dynamics fitted on {name:27s} {np.round(np.abs(predicted[:, -1] - tr[:, -1]).mean(0), 3).tolist()}")
    rows = [
        ("start state + actions (today's encoder input)", flat(xs, xa), flat(ts, ta), None),
        ("+ executed states (simulator, ceiling)", flat(xs, xa, xr), flat(ts, ta, tr), None),
        ("+ learned-dynamics rollout (experts)", flat(xs, xa, pr), flat(ts, ta, pt), None),
        ("+ learned rollout (experts + executed samples)", flat(xs, xa, psr), flat(ts, ta, pst), None),
        ("+ executed states and context (simulator)", flat(xs, xa, xf), flat(ts, ta, full[2]), None),
        ("+ learned rollout of states and context", flat(xs, xa, pfr), flat(ts, ta, pft), None),
        ("+ body of a context-reading rollout (+ samples)", flat(xs, xa, pcr), flat(ts, ta, pct), None),
        ("start state + actions, auxiliary rollout head", flat(xs, xa), flat(ts, ta), xr.reshape(len(xr), -1)),
    ]
    for name, x_train, x_test, aux in rows:
        print(f"  {name:48s} success AUC {_auc(x_train, y_train, x_test, y_test, none, aux):.3f}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "diablo", int(sys.argv[2]) if len(sys.argv) > 2 else 6000)
