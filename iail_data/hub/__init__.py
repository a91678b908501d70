"""Publishing to a Hugging Face-compatible hub: datasets (with their card) and folders pushed, pulled back locally."""

from iail_data.hub.connection import HubError, HubTarget, check_repo_id, resolve_endpoint, resolve_token
from iail_data.hub.datasets import (
    PullResult,
    PushResult,
    default_pull_dir,
    pull_dataset,
    pull_record,
    push_dataset,
)
from iail_data.hub.folders import FolderPull, FolderPush, pull_folder, push_folder

__all__ = [
    "FolderPull",
    "FolderPush",
    "HubError",
    "HubTarget",
    "PullResult",
    "PushResult",
    "check_repo_id",
    "default_pull_dir",
    "pull_dataset",
    "pull_folder",
    "pull_record",
    "push_dataset",
    "push_folder",
    "resolve_endpoint",
    "resolve_token",
]
