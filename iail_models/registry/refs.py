"""Model references: `models:/NAME@ALIAS`, `models:/NAME/VERSION`, `NAME@ALIAS`, `NAME/VERSION`, `NAME` (latest)."""

from __future__ import annotations

import re
from dataclasses import dataclass

from iail_models.registry.store import RegistryError

GENERATOR_PREFIX = "iail-generator-"
INTENTION_MODEL = "iail-intention"
_NAME = r"[A-Za-z0-9][A-Za-z0-9_.\-]*"
_REF = re.compile(rf"^(?:models:/)?(?P<name>{_NAME})(?:@(?P<alias>{_NAME})|/(?P<version>\d+))?$")


def generator_model_name(robot: str) -> str:
    return f"{GENERATOR_PREFIX}{robot}"


@dataclass(frozen=True)
class ModelRef:
    name: str
    version: str | None = None
    alias: str | None = None

    def __str__(self) -> str:
        if self.alias:
            return f"models:/{self.name}@{self.alias}"
        if self.version:
            return f"models:/{self.name}/{self.version}"
        return f"models:/{self.name}"


def parse_model_ref(ref: str) -> ModelRef:
    match = _REF.match(ref.strip())
    if not match:
        raise RegistryError(
            f"{ref!r} is not a model reference (use models:/NAME@ALIAS, models:/NAME/VERSION or a local folder)"
        )
    return ModelRef(match["name"], match["version"], match["alias"])
