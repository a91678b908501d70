"""Latent-space metrics on constructed embeddings whose distances are known, and against a brute-force loop."""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pytest

from iail_data.errors import IailError
from iail_data.intent import Intent, ItemRef
from iail_models.evaluation.latent_metrics import (
    LatentSet,
    latent_metrics,
    summarise_seeds,
    task_key,
    tsne_projection,
)

M1 = Intent("monitoring", place="M1")
D1 = Intent("delivery", place="D1")
WHITE = Intent("picking", place="I1", item=ItemRef("white_paper_cup", "cup"))
RED = Intent("picking", place="I2", item=ItemRef("red_plastic_cup", "cup"))
NONE = Intent("none")


def _basis(i: int, dim: int = 8) -> np.ndarray:
    v = np.zeros(dim)
    v[i] = 1.0
    return v


def _constructed() -> LatentSet:
    rows = [
        ("p", M1, _basis(0)),
        ("p", M1, _basis(0)),
        ("q", M1, _basis(1)),
        ("q", M1, 3.0 * _basis(1)),
        ("p", D1, _basis(2)),
        ("q", D1, _basis(2)),
        ("p", WHITE, _basis(3)),
        ("q", WHITE, _basis(3)),
        ("p", RED, _basis(4)),
        ("q", RED, _basis(4)),
        ("p", NONE, _basis(0)),  # not a task: left out everywhere
    ]
    return LatentSet(np.stack([r[2] for r in rows]), tuple(r[0] for r in rows), tuple(r[1] for r in rows))


def test_task_keys():
    assert task_key(M1) == "monitoring:M1" and task_key(D1) == "delivery:D1"
    assert task_key(WHITE, "item") == "picking:white_paper_cup" and task_key(WHITE, "class") == "picking:cup"
    assert task_key(Intent("prepare_handover", place="H1")) == "prepare_handover"
    assert task_key(Intent("monitoring", target="red_box")) == "monitoring:red_box"


def test_known_distances_and_ratios():
    m = latent_metrics(_constructed())
    assert m.n_samples == 10
    # M1: 6 pairs, the 4 across robots are orthogonal -> 4/6; the robots' centroids are orthogonal -> 1.
    assert m.task("monitoring:M1").intraclass == pytest.approx(2 / 3)
    assert m.task("monitoring:M1").alignment_error == pytest.approx(1.0)
    assert m.task("delivery:D1").intraclass == pytest.approx(0.0)
    assert m.task("delivery:D1").alignment_error == pytest.approx(0.0)
    # cup: two instances on orthogonal axes, both robots pick both -> class intraclass 4/6, centroids equal.
    assert m.task("picking:cup").intraclass == pytest.approx(2 / 3)
    assert m.task("picking:cup").alignment_error == pytest.approx(0.0)
    assert m.task("picking:white_paper_cup").intraclass == pytest.approx(0.0)
    (cup,) = m.picking
    assert cup.item_class == "cup" and cup.intraclass_same_item == pytest.approx(0.0)
    assert cup.intraclass_same_class == pytest.approx(2 / 3) and cup.alignment_same_class == pytest.approx(0.0)
    assert m.global_interclass == pytest.approx(1.0)
    assert m.separation_ratio == pytest.approx(1.0 / ((2 / 3 + 0 + 2 / 3) / 3))
    assert m.alignment_ratio == pytest.approx(1.0 / ((1.0 + 0 + 0) / 3))


def test_single_robot_task_has_no_alignment_error():
    latent = LatentSet(np.stack([_basis(0), _basis(0) + 0.1 * _basis(1), _basis(2)]), ("p", "p", "p"), (M1, M1, D1))
    m = latent_metrics(latent)
    assert m.task("monitoring:M1").alignment_error is None and m.task("delivery:D1").intraclass is None
    assert m.alignment_ratio == float("inf")


def _random_set(seed: int) -> LatentSet:
    rng = np.random.default_rng(seed)
    intents = [M1, D1, WHITE, RED]
    picks = [(r, intents[k]) for r in ("a", "b", "c") for k in range(4) for _ in range(3)]
    emb = rng.normal(size=(len(picks), 16)) + 3.0 * np.stack([_basis(intents.index(i), 16) for _, i in picks])
    return LatentSet(emb, tuple(r for r, _ in picks), tuple(i for _, i in picks))


def test_matches_brute_force_loops():
    latent = _random_set(3)
    unit = latent.embeddings / np.linalg.norm(latent.embeddings, axis=1, keepdims=True)

    def cd(i, j):
        return 1.0 - unit[i] @ unit[j]

    keys = [task_key(i) for i in latent.intents]
    inter = [cd(i, j) for i, j in combinations(range(len(keys)), 2) if keys[i] != keys[j]]
    m = latent_metrics(latent)
    assert m.global_interclass == pytest.approx(np.mean(inter))
    for row in m.tasks:
        idx = [i for i, k in enumerate(keys) if k == row.task]
        assert row.intraclass == pytest.approx(np.mean([cd(i, j) for i, j in combinations(idx, 2)]))
        cents = {r: unit[[i for i in idx if latent.robots[i] == r]].mean(0) for r in ("a", "b", "c")}
        errs = [
            1 - cents[x] @ cents[y] / np.linalg.norm(cents[x]) / np.linalg.norm(cents[y])
            for x, y in combinations(sorted(cents), 2)
        ]
        assert row.alignment_error == pytest.approx(np.mean(errs))
    assert m.separation_ratio == pytest.approx(m.global_interclass / np.mean([r.intraclass for r in m.tasks]))


def test_seed_summary_mean_and_sd():
    per_seed = [latent_metrics(_random_set(s)) for s in range(3)]
    summary = summarise_seeds(per_seed)
    seps = [m.separation_ratio for m in per_seed]
    assert summary.separation_ratio.mean == pytest.approx(np.mean(seps))
    assert summary.separation_ratio.sd == pytest.approx(np.std(seps, ddof=1))
    intra, align = summary.tasks["monitoring:M1"]
    assert intra.n == 3 and intra.mean == pytest.approx(np.mean([m.task("monitoring:M1").intraclass for m in per_seed]))
    assert set(summary.picking) == {"cup"}


def test_tsne_is_deterministic_per_seed():
    latent = _random_set(0)
    a = tsne_projection(latent.embeddings, seed=1)
    b = tsne_projection(latent.embeddings, seed=1)
    assert a.shape == (36, 2) and np.array_equal(a, b)


def test_bad_sets_are_one_line_errors():
    with pytest.raises(IailError, match="agree"):
        LatentSet(np.zeros((2, 3)), ("a",), (M1, M1))
    with pytest.raises(IailError, match="one task"):
        latent_metrics(LatentSet(np.eye(3), ("a", "b", "c"), (M1, M1, M1)))
