"""Our per-episode stats against lerobot's own `compute_episode_stats`: equal values, dtypes and shapes."""

import numpy as np
import pytest
from lerobot.datasets.compute_stats import compute_episode_stats

from iail_data.episode_stats import episode_stats

FEATURES = {
    "observation.state": {"dtype": "float32", "shape": (5,)},
    "action": {"dtype": "float32", "shape": (3,)},
    "timestamp": {"dtype": "float32", "shape": (1,)},
    "frame_index": {"dtype": "int64", "shape": (1,)},
    "index": {"dtype": "int64", "shape": (1,)},
    "task": {"dtype": "string", "shape": (1,)},
}


def _episode(rng: np.random.Generator, n: int, *, constant: bool = False, ties: bool = False) -> dict:
    state = rng.normal(size=(n, 5)).astype(np.float32) * np.array([1, 10, 1e-3, 100, 1], np.float32)
    if constant:
        state[:, 1] = 2.5  # a column that never moves (a robot's fixed height)
    if ties:
        state[:, 2] = np.round(state[:, 2] * 1e3)  # few distinct values, many repeated
    action = rng.uniform(-3, 3, size=(n, 3)).astype(np.float32)
    action[: n // 2, 0] = 3.0  # saturated commands: a run of the maximum
    return {
        "observation.state": state,
        "action": action,
        "timestamp": np.arange(n) / 30.0,
        "frame_index": np.arange(n, dtype=np.int64),
        "index": np.arange(1000, 1000 + n, dtype=np.int64),
        "task": ["pick up the cup"] * n,
    }


def _assert_same(ours: dict, theirs: dict) -> None:
    assert ours.keys() == theirs.keys()
    for feature, stats in theirs.items():
        assert ours[feature].keys() == stats.keys(), feature
        for name, value in stats.items():
            mine = ours[feature][name]
            assert mine.dtype == value.dtype and mine.shape == value.shape, (feature, name, mine.dtype, value.dtype)
            np.testing.assert_array_equal(mine, value, err_msg=f"{feature} {name}")


@pytest.mark.parametrize("n", [2, 3, 20, 97])
@pytest.mark.parametrize("variant", ["plain", "constant", "ties"])
def test_equal_to_lerobot(n, variant):
    rng = np.random.default_rng(n * 7 + len(variant))
    columns = _episode(rng, n, constant=variant == "constant", ties=variant == "ties")
    _assert_same(episode_stats(columns, FEATURES), compute_episode_stats(columns, FEATURES))


def test_single_frame_goes_to_lerobot():
    columns = _episode(np.random.default_rng(0), 1)
    _assert_same(episode_stats(columns, FEATURES), compute_episode_stats(columns, FEATURES))


def test_equal_to_lerobot_on_many_random_episodes():
    """Lengths, scales, ties and constant columns drawn at random: every stat equal, every time."""
    rng = np.random.default_rng(1234)
    for _ in range(60):
        n, d = int(rng.integers(2, 80)), int(rng.integers(1, 9))
        x = rng.normal(size=(n, d)) * 10.0 ** rng.integers(-4, 4, size=d)
        x[:, rng.random(d) < 0.2] = rng.normal()  # constant columns
        x[rng.random((n, d)) < 0.2] = 0.0  # repeated values
        dtype = np.float32 if rng.random() < 0.7 else np.float64
        columns = {"observation.state": x.astype(dtype)}
        features = {"observation.state": {"dtype": np.dtype(dtype).name, "shape": (d,)}}
        _assert_same(episode_stats(columns, features), compute_episode_stats(columns, features))
