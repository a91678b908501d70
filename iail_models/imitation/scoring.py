"""The paper's two scores of a candidate trajectory, Eqs. 6 and 7, on unit embeddings in the intention space."""

from __future__ import annotations

import torch


def v_valid(candidates: torch.Tensor, unknown: torch.Tensor) -> torch.Tensor:
    """Eq. 6: V_valid = -exp(cos(f_psi_i(tau), f_xi("unknown"))). Higher = further from "unknown" = more valid.

    `candidates` (..., D) and `unknown` (D,) are unit vectors, so the cosine is a dot product.
    """
    return -torch.exp(candidates @ unknown)


def v_aligned(candidates: torch.Tensor, demonstration: torch.Tensor) -> torch.Tensor:
    """Eq. 7: V_aligned = exp(cos(f_psi_i(tau), f_psi_j(tau_j))) for every candidate against one demonstration.

    `demonstration` is (D,) or broadcastable to `candidates` (..., D); a text instruction's f_xi embedding works the
    same way (the paper's Discussion: switch the encoder from f_psi to f_xi).
    """
    if demonstration.dim() == 1:
        return torch.exp(candidates @ demonstration)
    return torch.exp((candidates * demonstration).sum(-1))


def overall(valid: torch.Tensor, aligned: torch.Tensor) -> torch.Tensor:
    """Eq. 10: V = V_aligned + V_valid."""
    return aligned + valid
