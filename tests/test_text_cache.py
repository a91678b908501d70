"""The on-disk cache of backbone embeddings: a text is embedded once per machine; off, elsewhere, or broken, it only
costs time."""

from __future__ import annotations

import logging
import sqlite3

import pytest
import torch

from iail_models import text_cache
from iail_models.annotation_encoder import backbone_identity, embed_texts
from iail_models.parallel import run_per_robot
from tests.parallel_jobs import store_texts


@pytest.fixture
def cache_on(monkeypatch, isolated_home):
    monkeypatch.delenv("IAIL_TEXT_CACHE", raising=False)
    return text_cache.cache_path(backbone_identity()["weights_sha256"])


def _rows(path) -> dict[str, bytes]:
    with sqlite3.connect(path) as conn:
        return dict(conn.execute("SELECT text, vector FROM embedding").fetchall())


def test_texts_are_embedded_once_and_read_back_from_the_cache(cache_on, monkeypatch):
    path = cache_on
    assert path.parent.parent.name == "iail-home" and not path.exists()
    first = embed_texts(["pick the cup", "deliver the cup to D2"])
    assert set(_rows(path)) == {"pick the cup", "deliver the cup to D2"}
    # A vector the backbone would never give, stored for a text: embed_texts returns it, so it read the cache.
    marker = torch.full((1, 384), 0.5)
    text_cache.store(path, ["monitor M1"], marker)
    again = embed_texts(["deliver the cup to D2", "monitor M1", "hand over the cup"])
    assert torch.equal(again[0], first[1]) and torch.equal(again[1], marker[0])
    assert set(_rows(path)) == {"pick the cup", "deliver the cup to D2", "monitor M1", "hand over the cup"}
    text_cache.store(path, ["pick the cup"], torch.zeros(1, 384))  # a text already there keeps its first vector
    assert torch.equal(embed_texts(["pick the cup"])[0], first[0])
    # The one new text is the backbone's own embedding (batched differently: equal up to the last bits).
    monkeypatch.setenv("IAIL_TEXT_CACHE", "off")
    torch.testing.assert_close(again[2], embed_texts(["hand over the cup"])[0], rtol=0, atol=1e-6)


def test_off_writes_nothing_and_a_path_puts_the_file_there(monkeypatch, isolated_home, tmp_path):
    monkeypatch.setenv("IAIL_TEXT_CACHE", "off")
    assert text_cache.cache_path("ab" * 32) is None
    off = embed_texts(["pick the cup"])
    assert not (isolated_home / "cache").exists()
    monkeypatch.setenv("IAIL_TEXT_CACHE", str(tmp_path / "shared-cache"))
    path = text_cache.cache_path(backbone_identity()["weights_sha256"])
    assert path.parent == tmp_path / "shared-cache"
    on = embed_texts(["pick the cup"])
    assert set(_rows(path)) == {"pick the cup"}
    torch.testing.assert_close(on, off, rtol=0, atol=1e-6)


def test_a_broken_cache_file_costs_only_time(cache_on, caplog):
    path = cache_on
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"not a sqlite file " * 64)
    with caplog.at_level(logging.WARNING, logger="iail_models.text_cache"):
        out = embed_texts(["pick the cup", "monitor M1"])
    assert out.shape == (2, 384) and torch.isfinite(out).all()
    assert any("unreadable" in r.message and str(path) in r.message for r in caplog.records)
    assert any("not written" in r.message for r in caplog.records)


def test_worker_processes_write_one_cache_side_by_side(cache_on):
    """The quickstart's workers embed at the same time: every row of both lands, none is lost to a lock."""
    path = cache_on
    jobs = [(str(path), [f"text {w}-{i}" for i in range(300)], float(w)) for w in range(4)]
    assert run_per_robot(store_texts, jobs, workers=2) == [300, 300, 300, 300]
    rows = _rows(path)
    assert len(rows) == 1200
    got = text_cache.cached(path, ["text 3-7", "text 0-299", "never stored"], 384)
    assert set(got) == {"text 3-7", "text 0-299"} and float(got["text 3-7"][0]) == 3.0
