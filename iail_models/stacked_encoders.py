"""Every robot's motion encoder as one stack of weights, so a joint training step runs one batched matmul per layer.

Seven robots' small MLPs called one by one cost seven times the per-op overhead in forward and backward; stacked
(inputs zero-padded to the widest robot, rows padded to the largest group) they cost one `baddbmm` per layer. The
maths is the per-robot MLP's: padded input columns meet zero-gradient weight rows and padded rows are dropped.
`encoder(robot)` gives back an ordinary `MotionEncoder` holding that robot's slice of the weights.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from iail_data.trajectory import Normalizer
from iail_models.motion_encoder import MotionEncoder, encoder_inputs


class StackedMotionEncoders(nn.Module):
    def __init__(self, encoders: dict[str, MotionEncoder]):
        super().__init__()
        self.robots = sorted(encoders)
        self.index = {r: i for i, r in enumerate(self.robots)}
        self.configs = {r: encoders[r].config for r in self.robots}
        self.in_dims = [c.net_input_dim for c in self.configs.values()]
        self.in_max = max(self.in_dims)
        linears = {r: [m for m in encoders[r].net if isinstance(m, nn.Linear)] for r in self.robots}
        depth = {len(v) for v in linears.values()}
        if len(depth) != 1:
            raise ValueError("stacked motion encoders need the same number of layers for every robot")
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for layer in range(depth.pop()):
            first = linears[self.robots[0]][layer]
            rows = self.in_max if layer == 0 else first.in_features
            w = torch.zeros(len(self.robots), rows, first.out_features)
            for i, r in enumerate(self.robots):
                lin = linears[r][layer]
                w[i, : lin.in_features] = lin.weight.detach().T
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(torch.stack([linears[r][layer].bias.detach() for r in self.robots])))
        for r in self.robots:
            for name in ("state_mean", "state_std", "action_mean", "action_std"):
                self.register_buffer(f"{name}_{r}", getattr(encoders[r], name).clone())
        # The fixed dynamics models of encoders that read rollout features (not trained here).
        self.dynamics = nn.ModuleDict({r: encoders[r].dynamics for r in self.robots if encoders[r].dynamics})
        # The item readings (`iail_models.item_reading`), trained with the stack: each fills its robot's columns
        # after the input, where the MLP's first layer reads it.
        self.readers = nn.ModuleDict({r: encoders[r].reader for r in self.robots if encoders[r].reader is not None})

    def normalized_inputs(self, robot: str, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """(N, in_max): the robot's encoder input (`iail_models.motion_encoder.encoder_inputs`), zero-padded to the
        widest robot's input."""
        stats = tuple(getattr(self, f"{n}_{robot}") for n in ("state_mean", "state_std", "action_mean", "action_std"))
        dynamics = self.dynamics[robot] if robot in self.dynamics else None
        x = encoder_inputs(self.configs[robot], stats, dynamics, states, actions)
        return F.pad(x, (0, self.in_max - x.shape[1]))

    def forward(self, inputs: torch.Tensor, robot_of: torch.Tensor) -> torch.Tensor:
        """Unit vectors for rows `inputs` (N, in_max) whose robots `robot_of` (N,) are non-decreasing."""
        present, counts = torch.unique_consecutive(robot_of, return_counts=True)
        if len(self.readers):
            inputs = self._with_readings(inputs, present, counts)
        n_max = int(counts.max())
        group = torch.repeat_interleave(torch.arange(len(present)), counts)
        starts = torch.repeat_interleave(counts.cumsum(0) - counts, counts)
        slot = group * n_max + (torch.arange(inputs.shape[0]) - starts)
        h = inputs.new_zeros(len(present) * n_max, self.in_max).index_copy(0, slot, inputs)
        h = h.reshape(len(present), n_max, self.in_max)
        last = len(self.weights) - 1
        everyone = len(present) == len(self.robots)  # the usual case: no gather (and no scatter in backward)
        for layer, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            w_used, b_used = (w, b) if everyone else (w[present], b[present])
            h = torch.baddbmm(b_used.unsqueeze(1), h, w_used)
            if layer < last:
                h = F.silu(h)
        return F.normalize(h.reshape(len(present) * n_max, -1)[slot], dim=-1)

    def _with_readings(self, inputs: torch.Tensor, present: torch.Tensor, counts: torch.Tensor) -> torch.Tensor:
        """The rows of robots with an item reader get its reading in their columns after the input."""
        chunks = list(torch.split(inputs, counts.tolist()))
        for j, i in enumerate(present.tolist()):
            robot = self.robots[i]
            if robot in self.readers:
                width = self.configs[robot].input_dim
                reading = self.readers[robot](chunks[j][:, :width])
                chunks[j] = chunks[j] + F.pad(reading, (width, self.in_max - width - reading.shape[1]))
        out = torch.cat(chunks)
        if torch.is_grad_enabled():
            # A batch (or one DDP rank's shard of it) may hold no row of a robot with a reader. DDP waits for a
            # gradient of every parameter, so an absent robot's reader still runs, on no rows: its gradient is 0.
            names = {self.robots[i] for i in present.tolist()}
            for robot, reader in self.readers.items():
                if robot not in names:
                    out = out + reader(inputs.new_zeros(0, self.configs[robot].input_dim)).sum()
        return out

    def encoder(self, robot: str) -> MotionEncoder:
        """An ordinary MotionEncoder with this robot's current weights (a copy)."""
        i = self.index[robot]
        cfg = self.configs[robot]
        norm = Normalizer(
            *(getattr(self, f"{n}_{robot}").numpy() for n in ("state_mean", "state_std", "action_mean", "action_std"))
        )
        enc = MotionEncoder(cfg, norm)
        linears = [m for m in enc.net if isinstance(m, nn.Linear)]
        if enc.dynamics is not None:
            enc.dynamics.load_state_dict(self.dynamics[robot].state_dict())
        if enc.reader is not None:
            enc.reader.load_state_dict(self.readers[robot].state_dict())
        with torch.no_grad():
            for layer, lin in enumerate(linears):
                lin.weight.copy_(self.weights[layer][i, : lin.in_features].T)
                lin.bias.copy_(self.biases[layer][i])
        enc.eval()
        return enc
