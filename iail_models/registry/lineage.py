"""Lineage of a model version: the exact datasets (repo id, path, content hash), annotation sets, code version."""

from __future__ import annotations

import hashlib
import json
import subprocess
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from iail_data.paths import PROJECT_ROOT

HASHED_FOLDERS = ("data", "meta")
LINEAGE_FILE = "lineage.json"


def dataset_content_hash(root: Path | str) -> str:
    """sha256 over every file under data/ and meta/ (sorted relative path, then bytes): equal data, equal hash."""
    root = Path(root)
    digest = hashlib.sha256()
    for folder in HASHED_FOLDERS:
        for path in sorted(p for p in (root / folder).rglob("*") if p.is_file()):
            digest.update(path.relative_to(root).as_posix().encode() + b"\0")
            with path.open("rb") as fh:
                for block in iter(lambda: fh.read(1 << 20), b""):
                    digest.update(block)
            digest.update(b"\0")
    return digest.hexdigest()


def dataset_lineage(
    root: Path | str, role: str = "expert", annotation_version: str | None = None, repo_id: str | None = None
) -> dict[str, Any]:
    root = Path(root).resolve()
    info = json.loads((root / "meta" / "info.json").read_text())
    return {
        "repo_id": repo_id or f"local/{root.name}",
        "path": str(root),
        "robot": info.get("robot_type"),
        "role": role,
        "episodes": info.get("total_episodes"),
        "content_sha256": dataset_content_hash(root),
        "annotation_set_version": annotation_version,
    }


def code_version() -> dict[str, Any]:
    """The package version and, when the code is a git checkout, its commit and whether it had local changes."""
    try:
        pkg = version("iail")
    except PackageNotFoundError:
        pkg = "unknown"
    out: dict[str, Any] = {"iail_version": pkg, "git_commit": None, "git_dirty": None}
    try:
        commit = subprocess.run(
            ["git", "-C", str(PROJECT_ROOT), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10
        )
        if commit.returncode == 0:
            out["git_commit"] = commit.stdout.strip()
            status = subprocess.run(
                ["git", "-C", str(PROJECT_ROOT), "status", "--porcelain", "--untracked-files=no"],
                capture_output=True,
                text=True,
                timeout=10,
            )
            out["git_dirty"] = bool(status.stdout.strip()) if status.returncode == 0 else None
    except (OSError, subprocess.TimeoutExpired):
        pass
    return out
