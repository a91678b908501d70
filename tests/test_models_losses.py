"""The contrastive losses: the paper's Eqs. 2-5 written out by hand, and what the improved loss changes."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from iail_models.losses import ImprovedLoss, PaperLoss, make_loss


def _unit(x: torch.Tensor) -> torch.Tensor:
    return F.normalize(x, dim=-1)


def test_paper_loss_is_equations_2_to_5():
    g = torch.Generator().manual_seed(0)
    m, t = _unit(torch.randn(6, 8, generator=g)), _unit(torch.randn(6, 8, generator=g))
    eps = torch.exp(m @ t.T)  # Eq. 5: exp of the cosine similarity
    n = m.shape[0]
    tau_to_l = -sum(math.log(eps[i, i] / eps[i].sum()) for i in range(n)) / n  # Eq. 3
    l_to_tau = -sum(math.log(eps[i, i] / eps[:, i].sum()) for i in range(n)) / n  # Eq. 4
    got = PaperLoss()(m, t, torch.arange(n))
    assert math.isclose(float(got), tau_to_l + l_to_tau, rel_tol=1e-5)  # Eq. 2


def test_improved_loss_does_not_push_apart_rows_sharing_a_text():
    g = torch.Generator().manual_seed(1)
    text = _unit(torch.randn(2, 8, generator=g))
    ids = torch.tensor([0, 0, 0, 1])
    t = text[ids]
    m = t.clone()  # every motion sits exactly on its own text
    improved = ImprovedLoss(init_temperature=0.05)(m, t, ids)
    paper = PaperLoss()(m, t, ids)
    # The paper's loss still counts the three rows of text 0 as each other's negatives: it stays above 2 log 3 - ish.
    assert float(paper) > 1.0
    # With de-duplicated columns and multi-positive targets, a perfect embedding has a loss near zero.
    assert float(improved.detach()) < 0.05


def test_improved_loss_gradient_reaches_the_temperature():
    loss = make_loss("improved", 0.1)
    g = torch.Generator().manual_seed(2)
    m = _unit(torch.randn(5, 4, generator=g)).requires_grad_(True)
    t = _unit(torch.randn(5, 4, generator=g))
    loss(m, t, torch.tensor([0, 1, 1, 2, 3])).backward()
    assert loss.logit_scale.grad is not None and float(loss.logit_scale.grad.abs()) > 0
    assert math.isclose(loss.scale, 10.0, rel_tol=1e-6)
