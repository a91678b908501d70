"""The small multilayer perceptron every IAIL model is built from (3 layers of width 128 in the reference setup)."""

from __future__ import annotations

from torch import nn


def mlp(in_dim: int, out_dim: int, width: int = 128, layers: int = 3) -> nn.Sequential:
    """`layers` linear maps (layers - 1 hidden ones of size `width`) with SiLU between them, none after the last."""
    if layers < 1:
        raise ValueError(f"an MLP needs at least one layer, got {layers}")
    dims = [in_dim] + [width] * (layers - 1) + [out_dim]
    modules: list[nn.Module] = []
    for i in range(layers):
        modules.append(nn.Linear(dims[i], dims[i + 1]))
        if i < layers - 1:
            modules.append(nn.SiLU())
    return nn.Sequential(*modules)
