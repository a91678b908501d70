"""What a motion encoder's input must carry to tell a candidate that achieves its task from one that does not.

The measure behind the README's case for rollout features. One robot of the team world (Diablo by default, the one
whose candidates the intention space ranks worst): expert datasets, a generator trained on them, and executed
generator samples labelled with what they achieved (the "unknown" draw's executed mode). A classifier with the motion
encoder's size then learns the achieved task (or none) from four inputs, side by side, and is scored on fresh
candidates at held-out start states by the AUC of "achieves a task" against "does not":

- start state + flat actions (what the motion encoder reads today);
- the same + the executed state trajectory (the simulator's, a ceiling no robot has at run time);
- the same + the state trajectory predicted by a one-step dynamics model learned from the expert episodes'
  recorded transitions only (what a robot can have);
- start state + flat actions with an auxiliary head that regresses the executed trajectory (the cheaper idea).

This is a study of a design choice, not product code: the dynamics model and classifier here are deliberately
small and local. `python bench/bench_encoder_inputs.py [robot] [samples]`.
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
from iail_models.imitation.calibration import acceptance_key
from iail_models.training.generator_training import GeneratorTrainConfig, train_generator

EPISODES, HELD_OUT, TEST_SAMPLES, STEPS = 600, 40, 32, 4000


def _key(intent) -> tuple:
    return acceptance_key(intent) if intent.is_task else ("none",)


def _executed(world, robot, traj, actions_of):
    """Start state, actions, achieved key and executed states of every action sequence `actions_of(i)` gives."""
    executor = WorldExecutor(world, robot)
    rows = ([], [], [], [])
    for i in range(len(traj)):
        actions = actions_of(i)
        batch = world.execute_batch(robot, executor.start_state(traj.metadata[i], traj.states[i]), actions)
        rows[0].append(np.repeat(traj.states[i : i + 1], len(actions), 0))
        rows[1].append(actions)
        rows[2].extend(_key(y) for y in batch.intents)
        rows[3].append(batch.states)
    return np.concatenate(rows[0]), np.concatenate(rows[1]), rows[2], np.concatenate(rows[3])


class Dynamics:
    """s_{t+1} = s_t + f(s_t, a_t), learned on expert transitions; angles (columns that wrap at +-pi) enter as sin/cos
    and their increments are wrapped, and rollouts are clamped to the seen range widened by 10%."""

    def __init__(self, states: np.ndarray, actions: np.ndarray, steps: int = 6000):
        torch.manual_seed(0)
        body = states.shape[2]
        flat = states.reshape(-1, body)
        jumps = np.abs(np.diff(states, axis=1)).reshape(-1, body)
        self.angle = torch.as_tensor((jumps > np.pi).any(0) & (np.abs(flat) <= np.pi + 1e-6).all(0))
        s0 = torch.tensor(states[:, :-1].reshape(-1, body), dtype=torch.float32)
        delta = torch.tensor(states[:, 1:].reshape(-1, body), dtype=torch.float32) - s0
        delta[:, self.angle] = self._wrap(delta[:, self.angle])
        u = torch.tensor(actions[:, : states.shape[1] - 1].reshape(-1, actions.shape[2]), dtype=torch.float32)
        f = self._features(s0)
        self.f_mean, self.f_std = f.mean(0), f.std(0) + 1e-6
        self.u_mean, self.u_std = u.mean(0), u.std(0) + 1e-6
        self.d_mean, self.d_std = delta.mean(0), delta.std(0) + 1e-6
        self.low, self.high = s0.min(0).values, s0.max(0).values
        self.net = nn.Sequential(
            nn.Linear(f.shape[1] + u.shape[1], 128), nn.SiLU(), nn.Linear(128, 128), nn.SiLU(), nn.Linear(128, body)
        )
        x = torch.cat([(f - self.f_mean) / self.f_std, (u - self.u_mean) / self.u_std], 1)
        y = (delta - self.d_mean) / self.d_std
        opt = torch.optim.Adam(self.net.parameters(), 1e-3)
        for _ in range(steps):
            j = torch.randint(0, len(x), (512,))
            loss = ((self.net(x[j]) - y[j]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()

    @staticmethod
    def _wrap(x: torch.Tensor) -> torch.Tensor:
        return torch.remainder(x + torch.pi, 2 * torch.pi) - torch.pi

    def _features(self, s: torch.Tensor) -> torch.Tensor:
        return torch.cat([s[:, ~self.angle], torch.sin(s[:, self.angle]), torch.cos(s[:, self.angle])], 1)

    @torch.no_grad()
    def rollout(self, start: np.ndarray, actions: np.ndarray) -> np.ndarray:
        x = torch.tensor(start, dtype=torch.float32)
        a = torch.tensor(actions, dtype=torch.float32)
        span = self.high - self.low
        out = [x]
        for t in range(a.shape[1]):
            inp = torch.cat([(self._features(x) - self.f_mean) / self.f_std, (a[:, t] - self.u_mean) / self.u_std], 1)
            x = x + self.net(inp) * self.d_std + self.d_mean
            x[:, self.angle] = self._wrap(x[:, self.angle])
            x = torch.maximum(torch.minimum(x, self.high + 0.1 * span), self.low - 0.1 * span)
            out.append(x)
        return torch.stack(out, 1).numpy()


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

    es, ea, ey, er = _executed(world, robot, train, lambda i: train.actions[i : i + 1].astype(float))
    gs, ga, gy, gr = _executed(world, robot, train, sampled(train, per, 0))
    ts, ta, ty, tr = _executed(world, robot, held, sampled(held, TEST_SAMPLES, 10**6))
    dynamics = Dynamics(er, ea)
    xs, xa, xr = np.concatenate([es, gs]), np.concatenate([ea, ga]), np.concatenate([er, gr])
    keys = sorted(set(ey + gy) | set(ty))
    y_train = np.array([keys.index(k) for k in ey + gy])
    y_test = np.array([keys.index(k) for k in ty])
    none = keys.index(("none",))
    pr, pt = dynamics.rollout(xr[:, 0], xa), dynamics.rollout(tr[:, 0], ta)

    def flat(s, a, *more):
        return np.concatenate([s, a.reshape(len(a), -1), *(m.reshape(len(m), -1) for m in more)], 1)

    error = np.abs(pt[:, -1] - tr[:, -1]).mean(0)
    print(f"{robot}: {len(y_train)} labelled trajectories ({len(ey)} expert), {len(y_test)} held-out candidates "
          f"({np.mean(y_test == none):.0%} achieve nothing); built in {time.perf_counter() - start:.0f} s")  # fmt: skip
    print(f"  learned dynamics, final-state error on held-out candidates: {np.round(error, 3).tolist()} "
          f"(spread {np.round(tr[:, -1].std(0), 3).tolist()})")  # fmt: skip
    rows = [
        ("start state + actions (today's encoder input)", flat(xs, xa), flat(ts, ta), None),
        ("+ executed states (simulator, ceiling)", flat(xs, xa, xr), flat(ts, ta, tr), None),
        ("+ learned-dynamics rollout", flat(xs, xa, pr), flat(ts, ta, pt), None),
        ("start state + actions, auxiliary rollout head", flat(xs, xa), flat(ts, ta), xr.reshape(len(xr), -1)),
    ]
    for name, x_train, x_test, aux in rows:
        print(f"  {name:48s} success AUC {_auc(x_train, y_train, x_test, y_test, none, aux):.3f}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "diablo", int(sys.argv[2]) if len(sys.argv) > 2 else 6000)
