"""Moving arrays between numpy and torch at the models' edge: float32 tensors in, the caller's type out."""

from __future__ import annotations

import numpy as np
import torch


def as_tensor(values: torch.Tensor | np.ndarray, device: torch.device | None = None) -> torch.Tensor:
    """A float32 tensor view of an array or tensor (no copy when it already is one)."""
    if isinstance(values, torch.Tensor):
        return values.to(dtype=torch.float32, device=device)
    return torch.as_tensor(np.asarray(values, dtype=np.float32), device=device)


def like_input(result: torch.Tensor, template: torch.Tensor | np.ndarray) -> torch.Tensor | np.ndarray:
    """Return `result` as numpy when the caller passed numpy, as a tensor otherwise."""
    if isinstance(template, torch.Tensor):
        return result
    return result.detach().cpu().numpy()


def torch_generator(seed: int | None, generator: torch.Generator | None) -> torch.Generator | None:
    """An explicit generator wins; a seed makes a fresh one; neither uses torch's global RNG."""
    if generator is not None:
        return generator
    if seed is None:
        return None
    return torch.Generator().manual_seed(int(seed))
