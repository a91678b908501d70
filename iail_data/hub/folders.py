"""A local folder as one hub commit, and one hub revision as a local folder: what every push and pull is made of."""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from huggingface_hub import CommitOperationAdd, CommitOperationDelete, snapshot_download

from iail_data.hub.connection import HubError, HubTarget, hub_session, hub_target
from iail_data.paths import home_subdir

CARD_FILE = "README.md"
# Never uploaded: lerobot's push_to_hub leaves out `images/`; `.cache/` is huggingface_hub's local-dir bookkeeping.
# `.iail_hub.json` is the record a pull leaves of where a folder came from.
PULL_RECORD = ".iail_hub.json"
NOT_PUSHED = ("images/", ".cache/", ".git/", PULL_RECORD)
NOT_PULLED = [".gitattributes"]


@dataclass(frozen=True)
class FolderPush:
    repo_id: str
    repo_type: str
    endpoint: str
    url: str
    commit: str
    files_sent: int
    files_deleted: int


@dataclass(frozen=True)
class FolderPull:
    repo_id: str
    repo_type: str
    endpoint: str
    revision: str
    commit: str
    root: Path
    files: int
    fresh: bool  # False when the commit was already in the local cache and left as it was


def commit_folder(
    target: HubTarget,
    folder: Path,
    *,
    repo_type: str,
    message: str,
    card: bytes | None = None,
    branch: str | None = None,
    private: bool | None = None,
) -> FolderPush:
    """Create the repo if needed and make it hold exactly `folder` (plus `card` as README.md) in ONE commit.

    Files the repo has but the folder no longer has are deleted in the same commit, so the revision is the folder,
    not a mix of two pushes; a commit either lands whole or not at all.
    """
    local = _local_files(Path(folder), skip_card=card is not None)
    api = target.api()
    with hub_session(target, f"push {folder} to {target.repo_id}"):
        url = api.create_repo(target.repo_id, repo_type=repo_type, private=private, exist_ok=True)
        if branch:
            api.create_branch(target.repo_id, branch=branch, repo_type=repo_type, exist_ok=True)
        remote = set(api.list_repo_files(target.repo_id, repo_type=repo_type, revision=branch))
        keep = set(local) | {".gitattributes"} | ({CARD_FILE} if card is not None else set())
        stale = sorted(remote - keep)
        operations: list[CommitOperationAdd | CommitOperationDelete] = [
            CommitOperationAdd(path_in_repo=rel, path_or_fileobj=str(path)) for rel, path in local.items()
        ]
        if card is not None:
            operations.append(CommitOperationAdd(path_in_repo=CARD_FILE, path_or_fileobj=card))
        operations += [CommitOperationDelete(path_in_repo=rel) for rel in stale]
        info = api.create_commit(
            target.repo_id, operations=operations, commit_message=message, repo_type=repo_type, revision=branch
        )
    return FolderPush(
        target.repo_id, repo_type, target.endpoint, str(url), info.oid, len(operations) - len(stale), len(stale)
    )


def download_revision(target: HubTarget, *, repo_type: str, revision: str, staging: Path) -> str:
    """Resolve `revision` to its commit and download that commit's files into `staging`; returns the commit id.

    Resolving first means a push landing mid-download cannot mix two versions.
    """
    api = target.api()
    with hub_session(target, f"pull {target.repo_id}@{revision}"):
        info = api.repo_info(target.repo_id, repo_type=repo_type, revision=revision)
        commit = info.sha
        assert commit is not None, "the hub answered repo info without a commit id"
        snapshot_download(
            target.repo_id,
            repo_type=repo_type,
            revision=commit,
            local_dir=staging,
            endpoint=target.endpoint,
            token=target.token,
            ignore_patterns=NOT_PULLED,
        )
    shutil.rmtree(staging / ".cache", ignore_errors=True)
    return commit


def push_folder(
    folder: Path | str,
    repo_id: str,
    *,
    repo_type: str = "model",
    message: str | None = None,
    endpoint: str | None = None,
    token: str | None = None,
    branch: str | None = None,
    private: bool | None = None,
) -> FolderPush:
    """Publish a folder as it is (e.g. a registry export with its own README.md model card)."""
    folder = Path(folder)
    target = hub_target(repo_id, endpoint, token, token_required=True)
    return commit_folder(
        target,
        folder,
        repo_type=repo_type,
        message=message or f"iail push: {folder.name}",
        branch=branch,
        private=private,
    )


def default_folder_cache(repo_id: str, repo_type: str, commit: str) -> Path:
    """Where a pulled folder lives by default: `<IAIL_HOME>/hub/<type>s/ORG/NAME/<commit>` (a commit never changes)."""
    org, name = repo_id.split("/")
    return home_subdir("hub") / f"{repo_type}s" / org / name / commit


def pull_folder(
    repo_id: str,
    dest: Path | str | None = None,
    *,
    repo_type: str = "model",
    revision: str | None = None,
    endpoint: str | None = None,
    token: str | None = None,
) -> FolderPull:
    """Download one revision into `dest` (default: the commit's folder in the local hub cache).

    Staged beside the target and renamed in when complete. An explicit `dest` must not exist yet; the default
    cache folder of a commit already pulled is kept as it is, since a commit's files never change.
    """
    target = hub_target(repo_id, endpoint, token, token_required=False)
    revision = revision or "main"
    if dest is not None and Path(dest).exists():
        raise HubError(f"{dest}: already exists, choose a new folder to pull into")
    parent = Path(dest).parent if dest is not None else home_subdir("hub")
    parent.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(prefix=".iail.", suffix=".pull", dir=parent))
    staging = scratch / "folder"
    try:
        commit = download_revision(target, repo_type=repo_type, revision=revision, staging=staging)
        files = sum(1 for p in staging.rglob("*") if p.is_file())
        final = Path(dest) if dest is not None else default_folder_cache(target.repo_id, repo_type, commit)
        fresh = not final.exists()
        if fresh:
            final.parent.mkdir(parents=True, exist_ok=True)
            staging.rename(final)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return FolderPull(target.repo_id, repo_type, target.endpoint, revision, commit, final, files, fresh)


def _local_files(root: Path, skip_card: bool) -> dict[str, Path]:
    out: dict[str, Path] = {}
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root).as_posix()
        if not path.is_file() or any(rel.startswith(p) for p in NOT_PUSHED) or (skip_card and rel == CARD_FILE):
            continue
        out[rel] = path
    return out
