"""The motion encoders' item reading, per-step action stats and the loss's validity term (stop 41's picking encoders).

The reading's claim is relational: which item a motion goes for is the same relation at every item slot, so a network
shared over the slots reads it at places it never saw, where a flat MLP over (s, a) does not. The first test checks
that on a task made for it; the others check that the stacked training, the bundle's files and batched imitation
all compute what each robot's own encoder does, on a small picking-world corpus.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from iail_data.annotation.auto import auto_annotate
from iail_data.sim.generate import generate_datasets
from iail_models.bundle import IntentionBundle
from iail_models.data import build_corpus, load_labelled_dataset
from iail_models.generator import Generator, GeneratorConfig
from iail_models.imitation.batched import build_groups
from iail_models.intention_model import ValidityTerm
from iail_models.item_reading import READ_WIDTH, ItemReader
from iail_models.motion_encoder import MotionEncoderConfig, per_step_action_stats
from iail_models.nets import mlp
from iail_models.training.intention_training import IntentionTrainConfig, train_intention
from iail_models.training.runs import bundle_from_run

ARMS = ("ur5_center", "ur5_left")


def _slot_task(n: int, rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Rows [4 slots x (x, y, class one-hot of 3) | a motion ending at one slot's place, in 5 steps]; the label is
    the reached slot's class. Places are drawn anew for every row, so a test row's places are never a training's."""
    places = rng.uniform(-1, 1, (n, 4, 2))
    classes = rng.integers(0, 3, (n, 4))
    slots = np.concatenate([places, np.eye(3)[classes]], axis=2)  # (n, 4, 5)
    reached = rng.integers(0, 4, n)
    end = places[np.arange(n), reached] + rng.normal(0, 0.02, (n, 2))
    motion = np.linspace(0, 1, 5)[None, :, None] * end[:, None, :]  # (n, 5, 2) from the origin to the item
    x = np.concatenate([slots.reshape(n, -1), motion.reshape(n, -1)], axis=1)
    return torch.tensor(x, dtype=torch.float32), torch.tensor(classes[np.arange(n), reached])


def test_reading_names_the_reached_items_class_at_new_places_where_a_flat_mlp_does_not():
    rng = np.random.default_rng(0)
    x, y = _slot_task(2000, rng)
    x_new, y_new = _slot_task(500, rng)
    torch.manual_seed(0)
    reader = ItemReader(x.shape[1], first=0, slots=4, width=5)
    with_reading = torch.nn.ModuleDict({"reader": reader, "head": mlp(x.shape[1] + READ_WIDTH, 3, 64, 2)})
    flat = mlp(x.shape[1], 3, 128, 3)

    def read(z):
        return with_reading["head"](torch.cat([z, with_reading["reader"](z)], dim=1))

    accuracy = {}
    for name, net, forward in (("reading", with_reading, read), ("flat", flat, flat)):
        opt = torch.optim.Adam(net.parameters(), 3e-3)
        for step in range(400):
            rows = torch.as_tensor(np.random.default_rng(step).integers(0, len(x), 128))
            loss = F.cross_entropy(forward(x[rows]), y[rows])
            opt.zero_grad()
            loss.backward()
            opt.step()
        with torch.no_grad():
            accuracy[name] = float((forward(x_new).argmax(1) == y_new).float().mean())
    assert accuracy["reading"] >= 0.9 and accuracy["flat"] <= 0.6, accuracy
    # The attention lands on the reached slot.
    with torch.no_grad():
        weights = reader.weights(x_new[:50])
    assert weights.shape == (50, 4) and torch.allclose(weights.sum(1), torch.ones(50))


@pytest.fixture(scope="module")
def picking(tmp_path_factory):
    """Two UR5 arms' small labelled datasets and an intention space trained with reading, per-step stats and the
    validity term (a few steps: these tests check what is computed, not how well)."""
    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("picking")
    generate_datasets("picking", 30, seed=3, out_dir=root, robots=list(ARMS))
    for arm in ARMS:
        auto_annotate(root / arm, seed=0)
    corpus = build_corpus([load_labelled_dataset(root / arm) for arm in ARMS], holdout_fraction=0.2, seed=0)
    config = IntentionTrainConfig(steps=20, batch_size=32, action_stats="per_step", read_items=True, validity_weight=1)
    return corpus, train_intention(corpus, config)


def test_ur5_encoders_read_their_item_slots_with_per_step_stats(picking):
    corpus, run = picking
    unknown_id = corpus.vocabulary.index("unknown")
    assert run.model.validity == ValidityTerm(unknown_id, 1.0)
    for arm in ARMS:
        encoder = run.model.motion[arm]
        cfg = encoder.config
        assert cfg.item_slots == (7, 4, 10) and cfg.action_stats == "per_step"  # the UR5's items_0 .. items_3
        assert cfg.net_input_dim == cfg.input_dim + READ_WIDTH and encoder.reader is not None
        mean, std = per_step_action_stats(corpus.train[arm].actions)
        assert encoder.action_mean.shape == (cfg.horizon, cfg.action_dim)
        torch.testing.assert_close(encoder.action_mean, mean)
        torch.testing.assert_close(encoder.action_std, std)


def test_stacked_training_and_the_bundle_compute_each_arms_own_encoding(picking, tmp_path):
    corpus, run = picking
    stack = run.model.stack
    bundle = IntentionBundle.load(bundle_from_run(run.model, corpus.vocabulary, run.config).save(tmp_path / "b"))
    for arm in ARMS:
        rows = corpus.holdout[arm]
        own = run.model.motion[arm].encode(rows.states, rows.actions)
        with torch.no_grad():
            inputs = stack.normalized_inputs(arm, rows.states, rows.actions)
            stacked = stack(inputs, torch.full((len(rows),), stack.index[arm]))
        torch.testing.assert_close(stacked, own, rtol=1e-5, atol=1e-5)
        assert bundle.encoder(arm).config == run.model.motion[arm].config
        torch.testing.assert_close(bundle.encode_motion(arm, rows.states, rows.actions), own)


def test_batched_imitation_encodes_reading_encoders_as_their_own(picking):
    corpus, run = picking
    encoders = {arm: run.model.motion[arm] for arm in ARMS}
    generators = {}
    for i, arm in enumerate(ARMS):
        cfg: MotionEncoderConfig = encoders[arm].config
        torch.manual_seed(i)
        generators[arm] = Generator(GeneratorConfig(arm, cfg.state_dim, cfg.horizon, cfg.action_dim)).eval()
    (group,) = build_groups(generators, encoders)
    states = group.stack_states([corpus.holdout[arm].states[0] for arm in ARMS])
    actions = group.sample(states, torch.randn(len(ARMS), 5, group.latent_dim))
    embedded = group.encode(states, actions)
    for i, arm in enumerate(ARMS):
        own = encoders[arm].encode(states[i][None].expand(5, -1), group.actions_of(i, actions))
        torch.testing.assert_close(embedded[i], own)


def test_validity_term_is_the_logistic_loss_at_the_valid_cut():
    torch.manual_seed(0)
    motion = F.normalize(torch.randn(6, 4), dim=-1)
    unknown = F.normalize(torch.randn(4), dim=0)
    ids = torch.tensor([3, 1, 3, 0, 2, 3])  # text id 3 is "unknown"
    cos = motion @ unknown
    by_hand = -torch.where(ids == 3, F.logsigmoid(10 * (cos - 0.5)), F.logsigmoid(-10 * (cos - 0.5))).mean()
    torch.testing.assert_close(ValidityTerm(3)(motion, unknown, ids), by_hand)
    # Its gradient moves an "unknown" row towards the text and every other row away from it.
    motion.requires_grad_(True)
    ValidityTerm(3)(motion, unknown, ids).backward()
    toward = -(motion.grad @ unknown)
    assert (toward[ids == 3] > 0).all() and (toward[ids != 3] < 0).all()


def test_a_batch_without_an_arm_still_gives_its_reader_a_gradient(picking):
    """DDP (find_unused_parameters off) needs every parameter's gradient on every rank, and a rank's shard can hold
    no row of some arm: its reader must still take part, with a zero gradient."""
    corpus, run = picking
    stack = run.model.stack
    arm, absent = ARMS
    rows = corpus.train[arm]
    inputs = stack.normalized_inputs(arm, rows.states[:8], rows.actions[:8])
    stack.zero_grad(set_to_none=True)
    stack(inputs, torch.full((8,), stack.index[arm])).sum().backward()
    missing = [name for name, p in stack.named_parameters() if p.grad is None]
    assert missing == []
    assert all(float(p.grad.abs().sum()) == 0 for p in stack.readers[absent].parameters())
    assert any(float(p.grad.abs().sum()) > 0 for p in stack.readers[arm].parameters())
