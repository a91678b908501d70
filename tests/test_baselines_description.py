"""Description baseline: nearest-annotation description through the bundle, and a policy that follows the text."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from iail_data.trajectory import Normalizer
from iail_models.annotation_encoder import AnnotationEncoder, AnnotationEncoderConfig
from iail_models.baselines.description import (
    DescriptionBaseline,
    DescriptionConfig,
    LanguagePolicy,
    train_language_policy,
)
from iail_models.bundle import IntentionBundle
from iail_models.imitation.imitator import Demonstration
from iail_models.motion_encoder import MotionEncoder, MotionEncoderConfig

BLUE, RED, UNKNOWN = "monitor the blue box", "monitor the red box", "unknown"


@pytest.fixture(scope="module")
def bundle() -> IntentionBundle:
    torch.manual_seed(0)
    annotation = AnnotationEncoder(AnnotationEncoderConfig(embed_dim=16, width=32))
    # Backbone embeddings given directly: the encoder uses its cache and never loads the sentence model.
    annotation.load_cache([BLUE, RED, UNKNOWN], torch.randn(3, 384, generator=torch.Generator().manual_seed(1)))
    encoder = MotionEncoder(
        MotionEncoderConfig(robot="demo", state_dim=3, horizon=5, action_dim=2, embed_dim=16, width=32, layers=2)
    )
    return IntentionBundle({"demo": encoder.eval()}, annotation.eval(), unknown_text=UNKNOWN)


def _learner_data(n: int = 200):
    rng = np.random.default_rng(0)
    states = rng.normal(size=(n, 4)).astype(np.float32)
    blue = rng.random(n) < 0.5
    actions = np.where(blue[:, None, None], 1.0, -1.0) * np.ones((n, 5, 3)) + 0.05 * rng.normal(size=(n, 5, 3))
    labels = [[BLUE] if b else [RED] for b in blue]
    norm = Normalizer(states.mean(0), states.std(0), actions.reshape(-1, 3).mean(0), actions.reshape(-1, 3).std(0))
    return states, actions.astype(np.float32), labels, norm


@pytest.fixture(scope="module")
def policy(bundle) -> LanguagePolicy:
    states, actions, labels, norm = _learner_data()
    cfg = DescriptionConfig(steps=250, batch_size=64, width=32, layers=2, seed=3)
    return train_language_policy("learner", states, actions, labels, bundle.encode_text, norm, cfg)


def test_policy_follows_the_text(bundle, policy):
    states = _learner_data()[0][:20]
    blue = policy.act(states, bundle.encode_text([BLUE] * 20))
    red = policy.act(states, bundle.encode_text([RED] * 20))
    assert blue.shape == (20, 5, 3)
    assert abs(blue.mean() - 1.0) < 0.25 and abs(red.mean() + 1.0) < 0.25


def test_description_is_the_nearest_annotation_never_unknown(bundle, policy):
    baseline = DescriptionBaseline(bundle, [BLUE, RED, UNKNOWN], policy)
    assert baseline.texts == [BLUE, RED] and baseline.learner == "learner"
    rng = np.random.default_rng(5)
    s, a = rng.normal(size=(30, 3)).astype(np.float32), rng.normal(size=(30, 5, 2)).astype(np.float32)
    emb = bundle.encode_motion("demo", torch.as_tensor(s), torch.as_tensor(a))
    expected = (emb @ bundle.encode_text([BLUE, RED]).T).argmax(1).tolist()
    assert baseline.describe_batch("demo", s, a) == expected
    demo = Demonstration(robot="demo", state=s[0], actions=a[0])
    assert baseline.describe(demo) == [BLUE, RED][expected[0]]
    learner_state = _learner_data()[0][0]
    np.testing.assert_allclose(
        baseline.act(demo, learner_state),
        baseline.act_batch("demo", s[:1], a[:1], learner_state[None])[0],
        rtol=1e-5,
        atol=1e-6,
    )


def test_policy_same_seed_same_bytes_and_round_trip(bundle, policy, tmp_path):
    states, actions, labels, norm = _learner_data()
    again = train_language_policy("learner", states, actions, labels, bundle.encode_text, norm, policy.config)
    for a, b in zip(policy.state_dict().values(), again.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    policy.save(tmp_path / "policy")
    loaded = LanguagePolicy.load(tmp_path / "policy")
    text = bundle.encode_text([RED, BLUE])
    np.testing.assert_array_equal(loaded.act(states[:2], text), policy.act(states[:2], text))
