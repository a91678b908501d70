"""The contrastive losses: the paper's Eqs. 2-5 written out by hand, and what the improved loss changes."""

from __future__ import annotations

import math

import pytest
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


def test_each_label_positives_score_every_label_against_the_negatives_alone():
    # One row labelled with texts 0 (detailed) and 1 (concise), text 2 a negative; logits written out by hand.
    text = _unit(torch.eye(3))
    ids = torch.tensor([0, 1, 2])
    m = _unit(torch.tensor([[0.2, 1.0, 0.1], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]))
    sets = torch.tensor([[0, 1], [1, -1], [2, -1]])
    each = ImprovedLoss(init_temperature=0.5, label_positives="each")
    anyof = ImprovedLoss(init_temperature=0.5)
    logits = 2.0 * m @ text.T
    positives = torch.tensor([[True, True, False], [False, True, False], [False, False, True]])

    def row_term(i: int) -> float:  # mean over the row's positives of -log(e^p / (e^p + sum of its negatives' e^n))
        negatives = torch.logsumexp(logits[i][~positives[i]], 0)
        return float(torch.stack([F.softplus(negatives - logits[i, p]) for p in positives[i].nonzero()]).mean())

    def column_term(j: int) -> float:  # the text -> motion side is the positive set's mass in both
        col = logits[:, j]
        return float(torch.logsumexp(col, 0) - torch.logsumexp(col[positives[:, j]], 0))

    want = sum(row_term(i) for i in range(3)) / 3 + sum(column_term(j) for j in range(3)) / 3
    got = float(each(m, text[ids], ids, sets).detach())
    assert math.isclose(got, want, rel_tol=1e-5)
    # Row 0 sits near its concise label: `any` is content with that, `each` still charges the far detailed label.
    assert got > float(anyof(m, text[ids], ids, sets).detach())


def test_each_equals_any_where_every_row_has_one_positive():
    g = torch.Generator().manual_seed(6)
    m, t = _unit(torch.randn(6, 8, generator=g)), _unit(torch.randn(6, 8, generator=g))
    ids = torch.arange(6)
    each = make_loss("improved", 0.2, label_positives="each")(m, t, ids)
    anyof = make_loss("improved", 0.2)(m, t, ids)
    assert math.isclose(float(each.detach()), float(anyof.detach()), rel_tol=1e-5)


def test_label_positives_names_the_bad_value():
    with pytest.raises(ValueError, match="label_positives must be one of any, each, got 'all'"):
        ImprovedLoss(label_positives="all")
