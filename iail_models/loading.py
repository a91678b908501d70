"""Taking a model from wherever a user names it: a local folder, `models:/NAME@ALIAS` or `models:/NAME/VERSION`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from iail_models.bundle import IntentionBundle
from iail_models.generator import Generator
from iail_models.registry.models import ModelRegistry
from iail_models.registry.refs import parse_model_ref
from iail_models.registry.store import RegistryError


def model_folder(ref: str | Path, registry_uri: str | None = None) -> tuple[Path, dict[str, Any]]:
    """The folder a reference names and its provenance (registry name and version, or the local path)."""
    path = Path(ref)
    text = str(ref)
    if not text.startswith("models:/") and path.exists():
        if not path.is_dir():
            raise RegistryError(f"{path}: a model is a folder (config.json + model.safetensors), not a file")
        return path, {"source": "folder", "path": str(path.resolve())}
    try:
        parsed = parse_model_ref(text)
    except RegistryError:
        raise RegistryError(f"{text}: no such model folder, and not a models:/NAME@ALIAS reference") from None
    reg = ModelRegistry(uri=registry_uri)
    info = reg.version_info(parsed, with_run=False)
    folder = reg.local_folder(info.ref)
    return folder, {"source": "registry", "name": info.name, "version": info.version, "registry": reg.registry.uri}


def load_generator(ref: str | Path, registry_uri: str | None = None) -> Generator:
    folder, _ = model_folder(ref, registry_uri)
    return Generator.load(folder)


def load_bundle(
    ref: str | Path, datasets: list[Path | str] | None = None, registry_uri: str | None = None
) -> IntentionBundle:
    """The bundle, checked against `datasets` when given (one line naming the robot and the mismatch)."""
    folder, provenance = model_folder(ref, registry_uri)
    bundle = IntentionBundle.load(folder)
    bundle.extra["provenance"] = provenance
    if datasets:
        bundle.check_datasets(list(datasets))
    return bundle


class GeneratorSampler:
    """A generator behind the annotation tool's sampler protocol: numpy in, numpy out, and where it came from."""

    def __init__(self, generator: Generator, provenance: dict[str, Any] | None = None):
        self.generator = generator
        self._provenance = dict(provenance or {})
        self._last_seed: int | None = None

    @classmethod
    def from_ref(cls, ref: str | Path, registry_uri: str | None = None) -> GeneratorSampler:
        folder, provenance = model_folder(ref, registry_uri)
        return cls(Generator.load(folder), provenance)

    @property
    def robot(self) -> str:
        return self.generator.config.robot

    def sample(self, states: np.ndarray, n_per_state: int, seed: int) -> np.ndarray:
        """(N, S) states in dataset units -> (N, n, H, A) action sequences, z drawn from the prior with `seed`."""
        self._last_seed = int(seed)
        return np.asarray(self.generator.sample(np.asarray(states, dtype=np.float32), n_per_state, seed=seed))

    def provenance(self) -> dict[str, Any]:
        return {"robot": self.robot, **self._provenance, "seed": self._last_seed}
