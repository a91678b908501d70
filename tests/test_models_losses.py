"""The contrastive losses: the paper's Eqs. 2-5 written out by hand, and what the improved loss changes."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from iail_models.losses import ImprovedLoss, PaperLoss, _label_columns, make_loss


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


def test_improved_loss_counts_every_label_of_a_row_as_its_positive():
    # Two rows, two texts: row 0 drew the detailed text 0, row 1 drew the concise text 1, which is also a label of
    # row 0 (one hierarchy). Both motions sit between the two texts.
    text = _unit(torch.tensor([[1.0, 0.0], [0.0, 1.0]]))
    ids = torch.tensor([0, 1])
    m = _unit(torch.tensor([[1.0, 1.0], [1.0, 1.0]]))
    loss = ImprovedLoss(init_temperature=0.05)
    sets = torch.tensor([[0, 1], [1, -1]])  # row 0 is labelled with texts 0 and 1, row 1 with text 1
    alone = float(loss(m, text[ids], ids).detach())
    with_sets = float(loss(m, text[ids], ids, sets).detach())
    # Row 0's similarity to its other label is no longer a negative: its motion -> text term drops to zero.
    assert with_sets < alone
    per_row = [0.0, math.log(2.0)]  # row 1 still splits its mass between text 0 and text 1
    per_text = [math.log(2.0), 0.0]  # text 0 has one positive of two equal rows; text 1 has both
    assert math.isclose(with_sets, sum(per_row) / 2 + sum(per_text) / 2, rel_tol=1e-4)


def test_paper_loss_ignores_row_labels():
    g = torch.Generator().manual_seed(3)
    m, t = _unit(torch.randn(4, 8, generator=g)), _unit(torch.randn(4, 8, generator=g))
    ids = torch.arange(4)
    sets = torch.arange(4).repeat(4, 1)
    assert float(PaperLoss()(m, t, ids, sets)) == float(PaperLoss()(m, t, ids))


def test_label_columns_equal_a_rows_by_vocabulary_mask():
    g = torch.Generator().manual_seed(5)
    rows, vocabulary, most = 64, 40, 5
    counts = torch.randint(1, most + 1, (rows,), generator=g)
    row_labels = torch.full((rows, most), -1)
    mask = torch.zeros(rows, vocabulary, dtype=torch.bool)
    for i, n in enumerate(counts.tolist()):
        ids = torch.randperm(vocabulary, generator=g)[:n]
        row_labels[i, :n] = ids
        mask[i, ids] = True
    unique_ids = torch.unique(torch.randint(0, vocabulary, (30,), generator=g))
    assert torch.equal(_label_columns(row_labels, unique_ids), mask[:, unique_ids])
