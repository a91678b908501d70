"""Shared test set-up: every test gets its own data home and runs offline."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
# Off for the whole session (module-scoped fixtures included), so that no test's numbers depend on which texts an
# earlier test embedded (`iail_models.text_cache`); tests/test_text_cache.py turns it on where it tests it.
os.environ["IAIL_TEXT_CACHE"] = "off"


@pytest.fixture(autouse=True)
def isolated_home(tmp_path, monkeypatch):
    """Nothing a test writes lands in the user's real data home or lerobot cache."""
    home = tmp_path / "iail-home"
    monkeypatch.setenv("IAIL_HOME", str(home))
    monkeypatch.setenv("HF_LEROBOT_HOME", str(tmp_path / "lerobot-home"))
    return home
