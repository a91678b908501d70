"""The single place that imports lerobot's dataset classes, so every module gets them with the same quiet set-up."""

from __future__ import annotations

import logging
import os

# Trajectory datasets hold no video; lerobot still probes torchcodec's FFmpeg libraries on first read and logs a
# multi-page traceback when they are absent. It falls back to pyav by itself, so the warning only hides real output.
logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
os.environ.setdefault("HF_HUB_OFFLINE", "1")

from lerobot.datasets.compute_stats import (  # noqa: E402
    DEFAULT_QUANTILES,
    aggregate_feature_stats,
    aggregate_stats,
    compute_episode_stats,
)
from lerobot.datasets.dataset_metadata import CODEBASE_VERSION, LeRobotDatasetMetadata  # noqa: E402
from lerobot.datasets.feature_utils import get_hf_features_from_features  # noqa: E402
from lerobot.datasets.io_utils import load_info, load_stats, write_info, write_stats  # noqa: E402
from lerobot.datasets.language import (  # noqa: E402
    LANGUAGE_PERSISTENT,
    language_feature_info,
    language_persistent_arrow_type,
)
from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: E402
from lerobot.datasets.utils import check_version_compatibility, update_chunk_file_indices  # noqa: E402
from lerobot.utils.utils import flatten_dict  # noqa: E402

__all__ = [
    "CODEBASE_VERSION",
    "DEFAULT_QUANTILES",
    "LANGUAGE_PERSISTENT",
    "LeRobotDataset",
    "LeRobotDatasetMetadata",
    "aggregate_feature_stats",
    "aggregate_stats",
    "check_version_compatibility",
    "compute_episode_stats",
    "flatten_dict",
    "get_hf_features_from_features",
    "language_feature_info",
    "language_persistent_arrow_type",
    "load_info",
    "load_stats",
    "update_chunk_file_indices",
    "write_info",
    "write_stats",
]
