"""Description-based baseline: demonstration -> nearest annotation text -> a learner's language-conditioned policy.

The encoder side is IAIL's own contrastively trained intention space (the bundle's motion encoders and annotation
encoder, the same weights): a demonstration is embedded with its robot's motion encoder f_psi_j and described by the
annotation text whose f_xi embedding is nearest (cosine), never "unknown". The decoder is a language-conditioned
policy per learner, pi_i(a | s, text): an MLP of the generator decoder's width and depth from the normalised state
and the text's f_xi embedding to the normalised action sequence, trained by mean squared error to reproduce each
annotated trajectory of the learner given any one of its labels (the same annotated data IAIL trains on). Nothing
checks whether the learner can do what the text says: it always acts.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file
from torch import nn

from iail_data.errors import IailError
from iail_data.trajectory import Normalizer
from iail_models.bundle import IntentionBundle
from iail_models.imitation.imitator import Demonstration
from iail_models.model_files import CONFIG_FILE, WEIGHTS_FILE, load_weights, read_model_config
from iail_models.nets import mlp
from iail_models.tensors import as_tensor
from iail_models.threads import single_thread

POLICY_KIND = "iail-language-policy"


@dataclass(frozen=True)
class DescriptionConfig:
    steps: int = 1500
    batch_size: int = 256
    learning_rate: float = 1e-3
    width: int = 128
    layers: int = 3
    seed: int = 0


class LanguagePolicy(nn.Module):
    """pi(a | s, text embedding) for one learner; inputs and outputs in the learner's dataset units."""

    def __init__(
        self,
        robot: str,
        state_dim: int,
        horizon: int,
        action_dim: int,
        text_dim: int,
        normalizer: Normalizer | None = None,
        config: DescriptionConfig = DescriptionConfig(),
    ):
        super().__init__()
        self.robot, self.horizon, self.action_dim, self.text_dim, self.config = (
            robot,
            horizon,
            action_dim,
            text_dim,
            config,
        )
        self.net = mlp(state_dim + text_dim, horizon * action_dim, config.width, config.layers)
        norm = normalizer or Normalizer(
            np.zeros(state_dim), np.ones(state_dim), np.zeros(action_dim), np.ones(action_dim)
        )
        self.register_buffer("state_mean", as_tensor(norm.state_mean).reshape(state_dim))
        self.register_buffer("state_std", as_tensor(norm.state_std).reshape(state_dim))
        self.register_buffer("action_mean", as_tensor(norm.action_mean).reshape(action_dim))
        self.register_buffer("action_std", as_tensor(norm.action_std).reshape(action_dim))

    def forward_normalised(self, s_n: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([s_n, text], dim=1)).reshape(-1, self.horizon, self.action_dim)

    @torch.no_grad()
    def act(self, states, text_embeddings) -> np.ndarray:
        """(B, S) states and (B, D) text embeddings -> (B, H, A) actions."""
        s_n = (as_tensor(states) - self.state_mean) / self.state_std
        return (self.forward_normalised(s_n, as_tensor(text_embeddings)) * self.action_std + self.action_mean).numpy()

    def save(self, directory: Path | str) -> Path:
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        save_file({k: v.detach().contiguous() for k, v in self.state_dict().items()}, str(directory / WEIGHTS_FILE))
        config = {
            "kind": POLICY_KIND,
            "robot": self.robot,
            "state_dim": int(self.state_mean.shape[0]),
            "horizon": self.horizon,
            "action_dim": self.action_dim,
            "text_dim": self.text_dim,
            "config": asdict(self.config),
        }
        (directory / CONFIG_FILE).write_text(json.dumps(config, indent=2, sort_keys=True))
        return directory

    @classmethod
    def load(cls, directory: Path | str) -> LanguagePolicy:
        directory = Path(directory)
        raw = read_model_config(directory, POLICY_KIND)
        policy = cls(
            raw["robot"],
            raw["state_dim"],
            raw["horizon"],
            raw["action_dim"],
            raw["text_dim"],
            config=DescriptionConfig(**raw["config"]),
        )
        load_weights(policy, directory / WEIGHTS_FILE)
        return policy.eval()


def train_language_policy(
    robot: str,
    states: np.ndarray,
    actions: np.ndarray,
    labels: Sequence[Sequence[str]],
    encode_texts,
    normalizer: Normalizer,
    config: DescriptionConfig = DescriptionConfig(),
) -> LanguagePolicy:
    """Fit pi_i on every (trajectory, label) pair of the learner's annotated data; `encode_texts` is f_xi."""
    rows = [(i, t) for i, texts in enumerate(labels) for t in texts]
    if not rows:
        raise IailError(f"description baseline: robot {robot!r} has no labelled trajectories")
    texts = sorted({t for _, t in rows})
    with torch.no_grad():
        table = as_tensor(encode_texts(texts)).float()
    text_index = {t: k for k, t in enumerate(texts)}
    traj = torch.tensor([i for i, _ in rows])
    text = torch.tensor([text_index[t] for _, t in rows])
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed)
        policy = LanguagePolicy(
            robot, states.shape[1], actions.shape[1], actions.shape[2], table.shape[1], normalizer, config
        )
    s_n = (as_tensor(states) - policy.state_mean) / policy.state_std
    a_n = (as_tensor(actions) - policy.action_mean) / policy.action_std
    opt = torch.optim.Adam(policy.parameters(), lr=config.learning_rate)
    rng = np.random.default_rng(config.seed)
    policy.train()
    with single_thread():
        for _ in range(config.steps):
            k = torch.from_numpy(rng.integers(0, len(rows), size=min(config.batch_size, len(rows))))
            pred = policy.forward_normalised(s_n[traj[k]], table[text[k]])
            loss = ((pred - a_n[traj[k]]) ** 2).flatten(1).sum(1).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
    return policy.eval()


class DescriptionBaseline:
    """Describe the demonstration with its nearest annotation text, then let the learner's policy act it out."""

    def __init__(self, bundle: IntentionBundle, texts: Sequence[str], policy: LanguagePolicy):
        self.bundle = bundle
        self.policy = policy
        self.texts = [t for t in dict.fromkeys(texts) if t != bundle.unknown_text]
        if not self.texts:
            raise IailError("description baseline: no annotation texts to describe demonstrations with")
        with torch.no_grad():
            self.text_embeddings = as_tensor(bundle.encode_text(self.texts)).float()

    @property
    def learner(self) -> str:
        return self.policy.robot

    @torch.no_grad()
    def describe_batch(self, robot: str, states, actions) -> list[int]:
        """Index into `texts` of the nearest annotation for each of a robot's trajectories."""
        emb = as_tensor(self.bundle.encode_motion(robot, as_tensor(states), as_tensor(actions))).float()
        return (emb @ self.text_embeddings.T).argmax(dim=1).tolist()

    def describe(self, demo: Demonstration) -> str:
        if demo.instruction is not None:
            return demo.instruction
        return self.texts[
            self.describe_batch(demo.robot, np.asarray(demo.state)[None], np.asarray(demo.actions)[None])[0]
        ]

    def act_batch(self, robot: str, demo_states, demo_actions, learner_states) -> np.ndarray:
        """Demonstrations by `robot` (B, S_d), (B, H, A_d) and learner states (B, S_l) -> (B, H_l, A_l)."""
        idx = self.describe_batch(robot, demo_states, demo_actions)
        return self.policy.act(learner_states, self.text_embeddings[idx])

    def act(self, demo: Demonstration, learner_state: np.ndarray) -> np.ndarray:
        text = self.describe(demo)
        with torch.no_grad():
            emb = as_tensor(self.bundle.encode_text([text])).float()
        return self.policy.act(np.asarray(learner_state)[None], emb)[0]
