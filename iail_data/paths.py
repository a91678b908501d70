"""Where things live: the shipped descriptions under `datasets/` and the data home everything is written to."""

from __future__ import annotations

import os
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[1]


def descriptions_dir() -> Path:
    """The reviewed, committed descriptions of data (robot specs, contracts, vocabularies, worlds)."""
    return Path(os.environ.get("IAIL_DATASETS_DIR", PROJECT_ROOT / "datasets"))


def robots_dir() -> Path:
    return descriptions_dir() / "robots"


def iail_home() -> Path:
    """The data home for everything the tool writes when no path is given (datasets, registry, reports, recordings).

    `IAIL_HOME` wins; otherwise a folder under the user's cache directory, as huggingface_hub and lerobot do.
    """
    if env := os.environ.get("IAIL_HOME"):
        return Path(env).expanduser()
    cache = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(cache).expanduser() / "iail"


def home_subdir(name: str) -> Path:
    """One of the data home's fixed subfolders (`datasets`, `registry`, `reports`, `recordings`), created on use."""
    path = iail_home() / name
    path.mkdir(parents=True, exist_ok=True)
    return path
