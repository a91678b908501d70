"""Untrained models (weights from a seed) for every robot of a world: what tests of a protocol's contract run on,
where imitation quality is not the question."""

from __future__ import annotations

import torch

from iail_models.annotation_encoder import AnnotationEncoder, AnnotationEncoderConfig
from iail_models.generator import Generator, GeneratorConfig
from iail_models.motion_encoder import MotionEncoder, MotionEncoderConfig


def untrained_models(world):
    """(generators, motion encoders, annotation encoder knowing only "unknown") for each robot of `world`."""
    torch.manual_seed(0)
    gens, encs = {}, {}
    for r in world.robots:
        spec = world.spec(r)
        s = spec.state_dim + spec.context_dim
        gens[r] = Generator(
            GeneratorConfig(robot=r, state_dim=s, horizon=spec.horizon, action_dim=spec.action_dim, width=32, layers=2)
        ).eval()
        encs[r] = MotionEncoder(
            MotionEncoderConfig(
                robot=r, state_dim=s, horizon=spec.horizon, action_dim=spec.action_dim, embed_dim=16, width=32, layers=2
            )
        ).eval()
    annotation = AnnotationEncoder(AnnotationEncoderConfig(embed_dim=16, width=32))
    annotation.load_cache(["unknown"], torch.randn(1, 384, generator=torch.Generator().manual_seed(0)))
    return gens, encs, annotation
