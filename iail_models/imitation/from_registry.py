"""Building an Imitator from what a user names: an intention bundle reference and each learner's generator."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from iail_models.bundle import IntentionBundle
from iail_models.imitation.chain_check import ChainCheck
from iail_models.imitation.decision_rules import PAPERS, DecisionRules
from iail_models.imitation.imitator import ImitationError, Imitator
from iail_models.imitation.intent_check import IntentCheck
from iail_models.imitation.thresholds import Thresholds
from iail_models.loading import load_bundle, load_generator
from iail_models.registry.refs import generator_model_name
from iail_models.registry.store import RegistryError


def bundle_thresholds(bundle: IntentionBundle) -> Thresholds:
    """The thresholds stored with a bundle (the paper's fixed pair until `calibrate` has replaced them)."""
    stored = bundle.extra.get("imitation_thresholds")  # where versions before the merge of the two classes kept them
    return Thresholds.from_dict(stored) if stored else bundle.thresholds


def generator_ref(robot: str, alias: str = "production") -> str:
    return f"models:/{generator_model_name(robot)}@{alias}"


def load_learner_generators(
    learners: list[str], generators: dict[str, str | Path] | None = None, registry_uri: str | None = None
) -> dict[str, Any]:
    """Each learner's generator: an explicit reference when given, else its registry model's `production` alias,
    else that model's latest version."""
    out = {}
    for robot in learners:
        ref = (generators or {}).get(robot)
        if ref is not None:
            out[robot] = load_generator(ref, registry_uri)
            continue
        try:
            out[robot] = load_generator(generator_ref(robot), registry_uri)
        except RegistryError:
            try:
                out[robot] = load_generator(f"models:/{generator_model_name(robot)}", registry_uri)
            except RegistryError:
                raise ImitationError(
                    f"learner {robot!r}: no generator registered as {generator_model_name(robot)!r}; "
                    f"train one with `iail train generator --robot {robot}`"
                ) from None
    return out


def build_imitator(
    bundle_ref: str | Path,
    learners: list[str],
    generators: dict[str, str | Path] | None = None,
    registry_uri: str | None = None,
    threshold_mode: str = "stored",
    rules: DecisionRules = PAPERS,
) -> tuple[Imitator, IntentionBundle]:
    """`threshold_mode`: `stored` (what the bundle carries: calibrated when calibrated), `pairs` (the aligned
    thresholds calibrated on expert pairs, where calibration on decisions replaced them), or `fixed` (the paper's).
    `rules`: how a step's candidates become a decision (`DecisionRules`; its intent check needs a calibrated bundle)."""
    bundle = load_bundle(bundle_ref, registry_uri=registry_uri)
    for robot in learners:
        bundle.encoder(robot)  # one clear line when the bundle does not know a learner
    gens = load_learner_generators(learners, generators, registry_uri)
    for robot, gen in gens.items():
        enc = bundle.encoder(robot).config
        if (gen.config.state_dim, gen.config.horizon, gen.config.action_dim) != (
            enc.state_dim,
            enc.horizon,
            enc.action_dim,
        ):
            raise ImitationError(
                f"learner {robot!r}: generator sizes (state {gen.config.state_dim}, horizon {gen.config.horizon}, "
                f"action {gen.config.action_dim}) do not match the bundle's encoder (state {enc.state_dim}, "
                f"horizon {enc.horizon}, action {enc.action_dim})"
            )
    thresholds = bundle_thresholds(bundle)
    if threshold_mode == "fixed":
        thresholds = thresholds.fixed()
    elif threshold_mode == "pairs":
        thresholds = thresholds.on_pairs()
    elif threshold_mode != "stored":
        raise ImitationError(f"threshold mode {threshold_mode!r}: use 'stored', 'pairs' or 'fixed'")
    imitator = Imitator(
        gens, dict(bundle.motion_encoders), bundle.encode_text, bundle.unknown_text, thresholds,
        consensus=rules.consensus, min_passing=rules.min_passing, allocation=rules.allocation,
        pick_consensus=rules.pick_consensus,
    )  # fmt: skip
    if rules.intent_check:
        imitator.intent_check = IntentCheck.from_bundle(bundle)
    if rules.exact_first:
        imitator.exact_check = IntentCheck.from_bundle(bundle, exact=True)
    if rules.chain_check:
        imitator.chain_check = ChainCheck.from_bundle(bundle)
    return imitator, bundle
