"""Episode-level metadata that later stages need (structured intents, provenance), stored inside the dataset."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

# Inside meta/ so that it travels with the dataset (copies, hub pushes) and lerobot ignores it.
EPISODE_METADATA_FILE = "meta/iail/episodes.jsonl"


def read_episode_metadata(root: Path | str) -> list[dict[str, Any]]:
    """One record per episode, ordered by episode index; empty when the dataset was not written by us."""
    path = Path(root) / EPISODE_METADATA_FILE
    if not path.exists():
        return []
    records = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return sorted(records, key=lambda r: r["episode_index"])


def episode_metadata_by_index(root: Path | str) -> dict[int, dict[str, Any]]:
    return {int(r["episode_index"]): r for r in read_episode_metadata(root)}
