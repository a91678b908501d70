"""Publishing to a Hugging Face-compatible hub: datasets pushed with their card, and pulled into the local cache."""

from iail_data.hub.connection import HubError, HubTarget, check_repo_id, resolve_endpoint, resolve_token
from iail_data.hub.datasets import PullResult, PushResult, default_pull_dir, pull_dataset, push_dataset

__all__ = [
    "HubError",
    "HubTarget",
    "PullResult",
    "PushResult",
    "check_repo_id",
    "default_pull_dir",
    "pull_dataset",
    "push_dataset",
    "resolve_endpoint",
    "resolve_token",
]
