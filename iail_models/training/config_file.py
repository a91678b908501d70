"""Training configs from a YAML/JSON file, overridden by whatever flags were given; unknown keys are an error."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import yaml

from iail_data.errors import IailError


class ConfigFileError(IailError):
    """A training config file that cannot be read or names fields the trainer does not have."""


def load_train_config[T](cls: type[T], path: Path | None, overrides: dict[str, Any]) -> T:
    """`cls` defaults <- the file's fields <- the non-None overrides."""
    values: dict[str, Any] = {}
    if path is not None:
        try:
            raw = yaml.safe_load(Path(path).read_text()) or {}
        except FileNotFoundError:
            raise ConfigFileError(f"{path}: no such config file") from None
        except yaml.YAMLError as exc:
            raise ConfigFileError(f"{path}: not valid YAML/JSON ({str(exc).splitlines()[0]})") from None
        if not isinstance(raw, dict):
            raise ConfigFileError(f"{path}: expected a mapping of config fields")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(raw) - known)
        if unknown:
            raise ConfigFileError(f"{path}: unknown field {unknown[0]!r} (known: {', '.join(sorted(known))})")
        values.update(raw)
    values.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        raise ConfigFileError(f"{path or 'flags'}: {exc}") from None
