"""Push a LeRobot v3 dataset directory to a hub and pull one back into the local cache, atomically on both ends."""

from __future__ import annotations

import json
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from huggingface_hub import hf_hub_download
from huggingface_hub.errors import EntryNotFoundError, RevisionNotFoundError
from lerobot.datasets.dataset_metadata import CODEBASE_VERSION

from iail_data.dataset_inspect import DatasetOpenError, open_metadata, validate_dataset
from iail_data.hub.card import dataset_card_text
from iail_data.hub.connection import HubError, HubTarget, hub_session, hub_target
from iail_data.hub.folders import PULL_RECORD, commit_folder, download_revision
from iail_data.paths import home_subdir


@dataclass(frozen=True)
class PushResult:
    repo_id: str
    endpoint: str
    url: str
    commit: str
    tag: str
    files_sent: int
    files_deleted: int
    episodes: int
    frames: int


@dataclass(frozen=True)
class PullResult:
    repo_id: str
    endpoint: str
    revision: str
    commit: str
    root: Path
    files: int
    episodes: int
    frames: int
    robot_type: str | None


def default_pull_dir(repo_id: str) -> Path:
    """Where `iail pull dataset ORG/NAME` puts a dataset: `<IAIL_HOME>/datasets/ORG/NAME`."""
    org, name = repo_id.split("/")
    return home_subdir("datasets") / org / name


def push_dataset(
    root: Path | str,
    repo_id: str,
    *,
    endpoint: str | None = None,
    token: str | None = None,
    branch: str | None = None,
    private: bool | None = None,
    license: str | None = "apache-2.0",
) -> PushResult:
    """Publish a dataset the way lerobot's `LeRobotDataset.push_to_hub` does, in one commit.

    The same steps as lerobot's push_to_hub (create the dataset repo, upload the folder without `images/`, write
    lerobot's dataset card, move the `v3.0` tag lerobot's reader resolves to the new revision), called through an
    `HfApi` bound to the chosen endpoint and token instead of lerobot's method, because that method (a) builds `HfApi()`
    from import-time settings, so `--endpoint` cannot reach it, (b) validates the card against the hard-coded
    https://huggingface.co/api/validate-yaml, which a self-hosted hub without internet never passes, and (c) uploads
    data and card in two commits, so a failure between them leaves a half-pushed repo. Here files, card and the
    removal of files the local dataset no longer has are one commit: the repo holds the old state or the new one.
    """
    root = Path(root)
    target = hub_target(repo_id, endpoint, token, token_required=True)
    meta = open_metadata(root, repo_id=target.repo_id)
    report = validate_dataset(root)
    if not report.ok:
        raise HubError(
            f"{root}: not pushed, {len(report.problems)} problem(s), first: {report.problems[0]} "
            f"(run `iail dataset validate {root}`)"
        )
    card = dataset_card_text(root, target.repo_id, meta, license=license).encode()
    pushed = commit_folder(
        target,
        root,
        repo_type="dataset",
        card=card,
        branch=branch,
        private=private,
        message=f"iail push: {meta.total_episodes} episodes of {meta.robot_type}",
    )
    api = target.api()
    # The data is on the hub now; a failure below must still say so and not report the push as done.
    tag_action = f"tag {target.repo_id}@{pushed.commit[:12]} as {CODEBASE_VERSION} (files pushed, tag not)"
    with hub_session(target, tag_action):
        try:
            api.delete_tag(target.repo_id, tag=CODEBASE_VERSION, repo_type="dataset")
        except RevisionNotFoundError:
            pass
        api.create_tag(target.repo_id, tag=CODEBASE_VERSION, revision=pushed.commit, repo_type="dataset")
    return PushResult(
        repo_id=target.repo_id,
        endpoint=target.endpoint,
        url=pushed.url,
        commit=pushed.commit,
        tag=CODEBASE_VERSION,
        files_sent=pushed.files_sent,
        files_deleted=pushed.files_deleted,
        episodes=meta.total_episodes,
        frames=meta.total_frames,
    )


def pull_dataset(
    repo_id: str,
    *,
    revision: str | None = None,
    dest: Path | str | None = None,
    endpoint: str | None = None,
    token: str | None = None,
) -> PullResult:
    """Download one revision (default `main`) of a dataset repo into `dest` (default: the local cache).

    The revision is resolved to its commit first and everything is fetched at that commit, so a push landing
    mid-download cannot mix two versions. `meta/info.json` is read before anything else: a dataset that is not
    LeRobot v3.0 is refused with nothing written. The download goes to a temporary sibling of `dest` and replaces
    it with renames only once complete and readable by lerobot.
    """
    target = hub_target(repo_id, endpoint, token, token_required=False)
    revision = revision or "main"
    dest = Path(dest) if dest is not None else default_pull_dir(target.repo_id)
    _check_replaceable(dest, target.repo_id)
    dest.parent.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".pull", dir=dest.parent))
    staging = scratch / dest.name
    try:
        with hub_session(target, f"pull {target.repo_id}@{revision}"):
            commit = target.api().dataset_info(target.repo_id, revision=revision).sha
            assert commit is not None, "the hub answered repo info without a commit id"
            _check_remote_format(target, commit, revision, staging)
        download_revision(target, repo_type="dataset", revision=commit, staging=staging)
        try:
            meta = open_metadata(staging, repo_id=target.repo_id)
        except DatasetOpenError as exc:
            raise HubError(
                f"{target.repo_id}@{revision}: pulled files are not a readable dataset "
                f"({str(exc).replace(str(staging), 'dataset')})"
            ) from None
        files = sum(1 for p in staging.rglob("*") if p.is_file())
        record = {"repo_id": target.repo_id, "endpoint": target.endpoint, "revision": revision, "commit": commit}
        (staging / PULL_RECORD).write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
        _swap_into_place(staging, dest)
        return PullResult(
            repo_id=target.repo_id,
            endpoint=target.endpoint,
            revision=revision,
            commit=commit,
            root=dest,
            files=files,
            episodes=meta.total_episodes,
            frames=meta.total_frames,
            robot_type=meta.robot_type,
        )
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _check_remote_format(target: HubTarget, commit: str, revision: str, staging: Path) -> None:
    where = f"{target.repo_id}@{revision}"
    try:
        info_path = hf_hub_download(
            target.repo_id,
            "meta/info.json",
            repo_type="dataset",
            revision=commit,
            local_dir=staging,
            endpoint=target.endpoint,
            token=target.token,
        )
    except EntryNotFoundError:
        raise HubError(f"{where}: not a LeRobot dataset (no meta/info.json); nothing was pulled") from None
    try:
        version = json.loads(Path(info_path).read_text()).get("codebase_version")
    except json.JSONDecodeError as exc:
        raise HubError(f"{where}: meta/info.json is not valid JSON ({exc.msg}); nothing was pulled") from None
    if version != CODEBASE_VERSION:
        raise HubError(
            f"{where}: meta/info.json codebase_version is {version!r}; only LeRobot {CODEBASE_VERSION} "
            "datasets can be pulled (nothing was pulled)"
        )


def pull_record(root: Path | str) -> dict[str, str] | None:
    """Where a pulled dataset came from (repo id, endpoint, revision asked for, commit), or None if not pulled."""
    path = Path(root) / PULL_RECORD
    try:
        return json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def _check_replaceable(dest: Path, repo_id: str) -> None:
    """A pull replaces an earlier pull of the same repo, never a directory that is something else."""
    if not dest.exists():
        return
    record = pull_record(dest)
    if record is None or record.get("repo_id") != repo_id:
        raise HubError(f"{dest}: already exists and is not an earlier pull of {repo_id}; choose another --output")


def _swap_into_place(staging: Path, dest: Path) -> None:
    if dest.exists():
        retired = staging.parent / (dest.name + ".old")
        dest.rename(retired)
        staging.rename(dest)
    else:
        staging.rename(dest)
