"""Many robots' generators and motion encoders evaluated as one batched matmul per layer.

Robots whose networks have the same layer shapes (copies of one body, or bodies of equal sizes) are stacked into
(R, out, in) weight tensors once; a step then costs one `baddbmm` per layer for the whole group instead of one small
matmul per robot. This is what lets a thousand robots x 256 candidates fit in the bench's one-second budget; for a
handful of robots it is the same arithmetic as calling each model. torch.func.vmap over stacked module states would
also work, but it re-traces per call and does not batch the normalisation buffers, so the plain stacked form is used.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn


@dataclass
class _StackedMLP:
    weights: list[torch.Tensor]  # each (R, out, in)
    biases: list[torch.Tensor]  # each (R, 1, out)

    @classmethod
    def from_modules(cls, nets: list[nn.Sequential]) -> _StackedMLP:
        layers = [[m for m in net if isinstance(m, nn.Linear)] for net in nets]
        acts = [[type(m) for m in net if not isinstance(m, nn.Linear)] for net in nets]
        if any(a != [nn.SiLU] * (len(layers[0]) - 1) for a in acts):
            raise ValueError("batched evaluation supports Linear/SiLU stacks only")
        weights = [torch.stack([ls[i].weight.detach() for ls in layers]) for i in range(len(layers[0]))]
        biases = [torch.stack([ls[i].bias.detach() for ls in layers]).unsqueeze(1) for i in range(len(layers[0]))]
        return cls(weights, biases)

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """x (R, K, in) -> (R, K, out), SiLU between layers as in `iail_models.nets.mlp`."""
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.baddbmm(b, x, w.transpose(1, 2))
            if i < last:
                x = F.silu(x)
        return x


def _stack(models: list[nn.Module], name: str) -> torch.Tensor:
    return torch.stack([getattr(m, name).detach() for m in models]).unsqueeze(1)  # (R, 1, dim)


class BatchedGroup:
    """One group of robots with identical network shapes: sample, then encode, for all of them at once."""

    def __init__(self, robots: list[str], generators: list[nn.Module], encoders: list[nn.Module]):
        self.robots = robots
        g0 = generators[0].config
        self.horizon, self.action_dim, self.latent_dim = g0.horizon, g0.action_dim, g0.latent_dim
        self.decoder = _StackedMLP.from_modules([g.decoder for g in generators])
        self.encoder = _StackedMLP.from_modules([e.net for e in encoders])
        self.g_state = (_stack(generators, "state_mean"), _stack(generators, "state_std"))
        self.g_action = (_stack(generators, "action_mean"), _stack(generators, "action_std"))
        self.e_state = (_stack(encoders, "state_mean"), _stack(encoders, "state_std"))
        self.e_action = (_stack(encoders, "action_mean"), _stack(encoders, "action_std"))

    @torch.no_grad()
    def sample(self, states: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """states (R, S), z (R, K, Z) from the prior -> actions (R, K, H, A) in dataset units (the decoder's mean)."""
        r, k = z.shape[0], z.shape[1]
        s_gen = ((states.unsqueeze(1) - self.g_state[0]) / self.g_state[1]).expand(r, k, -1)
        out = self.decoder(torch.cat([s_gen, z], dim=2)).reshape(r, k, self.horizon, self.action_dim)
        return out * self.g_action[1].unsqueeze(1) + self.g_action[0].unsqueeze(1)

    @torch.no_grad()
    def encode(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """states (R, S), actions (R, K, H, A) -> (R, K, D) unit embeddings from each robot's own motion encoder."""
        r, k = actions.shape[0], actions.shape[1]
        s_enc = ((states.unsqueeze(1) - self.e_state[0]) / self.e_state[1]).expand(r, k, -1)
        a_enc = (actions - self.e_action[0].unsqueeze(1)) / self.e_action[1].unsqueeze(1)
        return F.normalize(self.encoder(torch.cat([s_enc, a_enc.flatten(2)], dim=2)), dim=-1)


def shape_signature(generator: nn.Module, encoder: nn.Module) -> tuple:
    """Robots with equal signatures can share a batched group."""

    def shapes(net: nn.Sequential) -> tuple:
        return tuple(tuple(m.weight.shape) for m in net if isinstance(m, nn.Linear))

    return shapes(generator.decoder), shapes(encoder.net), generator.config.latent_dim


def build_groups(generators: dict[str, nn.Module], encoders: dict[str, nn.Module]) -> list[BatchedGroup]:
    by_sig: dict[tuple, list[str]] = {}
    for robot in generators:
        by_sig.setdefault(shape_signature(generators[robot], encoders[robot]), []).append(robot)
    return [
        BatchedGroup(robots, [generators[r] for r in robots], [encoders[r] for r in robots])
        for robots in by_sig.values()
    ]
