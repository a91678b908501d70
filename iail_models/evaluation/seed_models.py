"""One training seed's evaluation models from what a user names: IAIL's bundle and generators (from the registry or
folders) and the two baselines, trained here on the same datasets IAIL was trained on."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from iail_data.errors import IailError
from iail_models.baselines.density import DensityConfig, train_density_baseline
from iail_models.baselines.description import DescriptionBaseline, DescriptionConfig, train_language_policy
from iail_models.data import LabelledDataset, load_labelled_dataset
from iail_models.evaluation.paper_numbers import Pair
from iail_models.evaluation.protocols import SeedModels
from iail_models.imitation.decision_rules import PAPERS, DecisionRules
from iail_models.imitation.from_registry import build_imitator


@dataclass(frozen=True)
class BaselineSettings:
    density: DensityConfig = field(default_factory=DensityConfig)
    description: DescriptionConfig = field(default_factory=DescriptionConfig)


def load_robot_datasets(roots: Sequence[Path | str], robots: Sequence[str]) -> dict[str, LabelledDataset]:
    """Each robot's labelled dataset, keyed by the dataset's robot type; every robot must have one."""
    out: dict[str, LabelledDataset] = {}
    for root in roots:
        ds = load_labelled_dataset(root)
        if ds.robot in out:
            raise IailError(f"{root}: a second dataset for robot {ds.robot!r} (first: {out[ds.robot].root})")
        out[ds.robot] = ds
    missing = [r for r in robots if r not in out]
    if missing:
        raise IailError(f"baselines need a dataset per robot; none given for {', '.join(missing)} (use --data)")
    return out


def build_seed_models(
    seed: int,
    bundle_ref: str | Path,
    robots: Sequence[str],
    pairs: Sequence[Pair],
    methods: Sequence[str],
    datasets: dict[str, LabelledDataset] | None = None,
    generators: dict[str, str | Path] | None = None,
    registry_uri: str | None = None,
    settings: BaselineSettings = BaselineSettings(),
    on_trained: Callable[[str], None] | None = None,
    rules: DecisionRules = PAPERS,
) -> tuple[SeedModels, dict[str, str]]:
    """IAIL's imitator for the robots, deciding by `rules`, plus each requested baseline trained with this seed; and
    what was used."""
    imitator, bundle = build_imitator(bundle_ref, list(robots), generators, registry_uri, rules=rules)
    provenance = bundle.extra.get("provenance", {})
    versions = {f"seed {seed} intention bundle": _describe(bundle_ref, provenance)}
    for robot in robots:
        versions[f"seed {seed} generator {robot}"] = str((generators or {}).get(robot, f"iail-generator-{robot}"))
    models = SeedModels(seed=seed, imitator=imitator if "iail" in methods else None)
    needs_data = any(m in methods for m in ("density", "description"))
    if needs_data and not datasets:
        raise IailError("the baselines train on the robots' datasets: pass them with --data (or use --methods iail)")
    if "density" in methods:
        cfg = replace(settings.density, seed=seed)
        for d, le in sorted({tuple(sorted(p)) for p in pairs}):
            fit = train_density_baseline(
                imitator.generators[d],
                imitator.generators[le],
                (datasets[d].trajectories.states, datasets[d].trajectories.actions),
                (datasets[le].trajectories.states, datasets[le].trajectories.actions),
                cfg,
            )
            models.density[Pair(d, le)] = fit
            models.density[Pair(le, d)] = fit if d == le else fit.reversed()
            if on_trained:
                on_trained(f"density {d} <-> {le}")
        versions[f"seed {seed} density"] = f"trained here: {cfg.steps} steps, seed {seed}"
    if "description" in methods:
        cfg = replace(settings.description, seed=seed)
        texts = list(bundle.vocabulary) or sorted(
            {t for ds in datasets.values() for labels in ds.labels for t in labels}
        )
        for learner in sorted({p.learner for p in pairs}):
            ds = datasets[learner]
            policy = train_language_policy(
                learner,
                ds.trajectories.states,
                ds.trajectories.actions,
                ds.labels,
                bundle.encode_text,
                ds.trajectories.normalizer,
                cfg,
            )
            models.description[learner] = DescriptionBaseline(bundle, texts, policy)
            if on_trained:
                on_trained(f"description policy {learner}")
        versions[f"seed {seed} description"] = f"trained here: {cfg.steps} steps, seed {seed}"
    return models, versions


def _describe(ref: str | Path, provenance: dict) -> str:
    if provenance.get("source") == "registry":
        return f"models:/{provenance['name']}/{provenance['version']} (from {ref})"
    return str(ref)
