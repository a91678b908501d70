"""A saved model folder: weights in safetensors, a JSON config naming its kind; reading it never runs its code."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from safetensors.torch import load_file
from torch import nn

from iail_data.errors import IailError

WEIGHTS_FILE = "model.safetensors"
CONFIG_FILE = "config.json"


class ModelFileError(IailError):
    """A model folder is missing a file or its config does not describe the stored weights."""


def model_kind(directory: Path) -> str:
    """The `kind` field of a model folder's config.json (generator or intention bundle)."""
    return str(read_model_config(directory, None).get("kind"))


def read_model_config(directory: Path, kind: str | None) -> dict[str, Any]:
    path = directory / CONFIG_FILE
    if not path.exists():
        raise ModelFileError(f"{directory}: no {CONFIG_FILE} (not a saved IAIL model folder)")
    try:
        config = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ModelFileError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if kind is not None and config.get("kind") != kind:
        raise ModelFileError(f"{path}: field 'kind' is {config.get('kind')!r}, expected {kind!r}")
    return config


def load_weights(module: nn.Module, path: Path, prefix: str = "") -> None:
    """Load safetensors into a module, naming the first missing or mis-shaped tensor when they do not fit.

    An empty tensor the file lacks is not missing: a buffer added in a later version, empty in that model's config
    (a generator written before the exemplar prior has no `exemplar_*` tensors and 0 exemplars)."""
    if not path.exists():
        raise ModelFileError(f"{path.parent}: no {path.name}")
    tensors = load_file(str(path))
    if prefix:
        tensors = {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}
    expected = module.state_dict()
    for name, tensor in expected.items():
        if name not in tensors and tensor.numel() == 0:
            tensors[name] = tensor
        if name not in tensors:
            raise ModelFileError(f"{path}: tensor {prefix + name!r} is missing")
        if tuple(tensors[name].shape) != tuple(tensor.shape):
            raise ModelFileError(
                f"{path}: tensor {prefix + name!r} has shape {tuple(tensors[name].shape)}, "
                f"its config says {tuple(tensor.shape)}"
            )
    module.load_state_dict({k: tensors[k] for k in expected}, strict=True)
