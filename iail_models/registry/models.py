"""Registered models and their versions: register a folder, resolve a reference, aliases, lineage, comparison."""

from __future__ import annotations

import json
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlparse

from iail_models.registry.lineage import LINEAGE_FILE
from iail_models.registry.refs import ModelRef, parse_model_ref
from iail_models.registry.store import Registry, RegistryError

MODEL_ARTIFACT = "model"


@dataclass
class VersionInfo:
    name: str
    version: int
    aliases: list[str]
    tags: dict[str, str]
    run_id: str | None
    source: str
    created: int
    description: str = ""
    metrics: dict[str, float] = field(default_factory=dict)
    params: dict[str, str] = field(default_factory=dict)

    @property
    def ref(self) -> str:
        return f"models:/{self.name}/{self.version}"


def _mlflow_missing(exc: Exception) -> bool:
    from mlflow.exceptions import MlflowException

    return isinstance(exc, MlflowException) and getattr(exc, "error_code", "") in (
        "RESOURCE_DOES_NOT_EXIST",
        "INVALID_PARAMETER_VALUE",
        "NOT_FOUND",
    )


def check_alias(alias: str) -> str:
    """`alias` if MLflow would accept it as a model version's alias, else a RegistryError naming it.

    MLflow's own rules (its validators, not a copy of them): letters, digits, '_' and '-', and not `latest` or `vN`,
    which mean versions. Checked before anything is trained or logged, so a bad alias loses nothing and leaves no
    version behind without it."""
    from mlflow.exceptions import MlflowException
    from mlflow.utils.validation import _validate_alias_name, _validate_alias_name_reserved

    try:
        _validate_alias_name(alias)
        _validate_alias_name_reserved(alias)
    except MlflowException as exc:
        raise RegistryError(f"alias {alias!r}: {exc.message}") from None
    return alias


class ModelRegistry:
    """IAIL's view of MLflow's model registry."""

    def __init__(self, registry: Registry | None = None, uri: str | None = None):
        self.registry = registry or Registry(uri)
        self.client = self.registry.client

    # -- writing ---------------------------------------------------------------------------------------------------
    def register(
        self,
        name: str,
        folder: Path,
        run_id: str,
        tags: dict[str, str] | None = None,
        description: str = "",
        aliases: list[str] | None = None,
    ) -> VersionInfo:
        """Log `folder` as the run's `model` artifact and register it as the next version of `name`."""
        for alias in aliases or []:
            check_alias(alias)
        self.client.log_artifacts(run_id, str(folder), MODEL_ARTIFACT)
        run = self.client.get_run(run_id)
        try:
            self.client.get_registered_model(name)
        except Exception as exc:
            if not _mlflow_missing(exc):
                raise
            try:
                self.client.create_registered_model(name)
            except Exception:  # created concurrently by another process
                self.client.get_registered_model(name)
        source = f"{run.info.artifact_uri}/{MODEL_ARTIFACT}"
        mv = self.client.create_model_version(
            name, source, run_id=run_id, tags=tags or {}, description=description or None
        )
        for alias in aliases or []:
            self.client.set_registered_model_alias(name, alias, mv.version)
        return self.version_info(ModelRef(name, str(mv.version)))

    def set_alias(self, ref: str, alias: str) -> VersionInfo:
        check_alias(alias)
        info = self.version_info(parse_model_ref(ref))
        self.client.set_registered_model_alias(info.name, alias, str(info.version))
        return self.version_info(ModelRef(info.name, str(info.version)))

    def remove_alias(self, name: str, alias: str) -> None:
        self._model_version(ModelRef(name, alias=alias))
        self.client.delete_registered_model_alias(name, alias)

    def set_tags(self, ref: str, tags: dict[str, str]) -> None:
        info = self.version_info(parse_model_ref(ref))
        for k, v in tags.items():
            self.client.set_model_version_tag(info.name, str(info.version), k, v)

    # -- reading ---------------------------------------------------------------------------------------------------
    def _model_version(self, ref: ModelRef):
        try:
            if ref.alias:
                return self.client.get_model_version_by_alias(ref.name, ref.alias)
            if ref.version:
                return self.client.get_model_version(ref.name, ref.version)
            versions = self.client.search_model_versions(f"name = '{ref.name}'")
        except Exception as exc:
            if _mlflow_missing(exc):
                raise RegistryError(f"{ref}: not in the registry at {self.registry.uri}") from None
            raise
        if not versions:
            raise RegistryError(f"{ref}: no registered model {ref.name!r} in the registry at {self.registry.uri}")
        return max(versions, key=lambda v: int(v.version))

    def version_info(self, ref: ModelRef | str, with_run: bool = True) -> VersionInfo:
        ref = parse_model_ref(ref) if isinstance(ref, str) else ref
        mv = self._model_version(ref)
        metrics: dict[str, float] = {}
        params: dict[str, str] = {}
        if with_run and mv.run_id:
            run = self.client.get_run(mv.run_id)
            metrics, params = dict(run.data.metrics), dict(run.data.params)
        return VersionInfo(
            name=mv.name,
            version=int(mv.version),
            aliases=list(mv.aliases or []),
            tags=dict(mv.tags or {}),
            run_id=mv.run_id,
            source=mv.source,
            created=int(mv.creation_timestamp or 0),
            description=mv.description or "",
            metrics=metrics,
            params=params,
        )

    def list_models(self) -> list[dict[str, Any]]:
        out = []
        for rm in self.client.search_registered_models(max_results=1000):
            versions = self.client.search_model_versions(f"name = '{rm.name}'")
            latest = max((int(v.version) for v in versions), default=0)
            out.append(
                {
                    "name": rm.name,
                    "latest_version": latest,
                    "versions": len(versions),
                    "aliases": {a.alias: int(a.version) for a in (rm.aliases or [])}
                    if isinstance(rm.aliases, list)
                    else {k: int(v) for k, v in (rm.aliases or {}).items()},
                }
            )
        return sorted(out, key=lambda m: m["name"])

    def versions(self, name: str) -> list[VersionInfo]:
        found = self.client.search_model_versions(f"name = '{name}'")
        return sorted(
            (self.version_info(ModelRef(name, str(v.version)), with_run=False) for v in found), key=lambda v: v.version
        )

    def local_folder(self, ref: ModelRef | str, scratch: Path | None = None) -> Path:
        """A folder holding the version's files: the artifact store itself when it is local, else a download."""
        info = self.version_info(ref, with_run=False)
        parsed = urlparse(info.source)
        if parsed.scheme == "file":
            path = Path(unquote(parsed.path))
            if path.exists():
                return path
        from mlflow.artifacts import download_artifacts

        target = scratch or Path(tempfile.mkdtemp(prefix="iail-model-"))
        return Path(download_artifacts(artifact_uri=info.source, dst_path=str(target), tracking_uri=self.registry.uri))

    def lineage(self, ref: ModelRef | str) -> dict[str, Any]:
        info = self.version_info(ref)
        path = self.local_folder(ModelRef(info.name, str(info.version))) / LINEAGE_FILE
        lineage = json.loads(path.read_text()) if path.exists() else {}
        return {"model": info.ref, "run_id": info.run_id, **lineage}

    def compare(self, ref_a: str, ref_b: str) -> dict[str, Any]:
        """Metrics and params of two versions side by side, with what differs."""
        a, b = self.version_info(ref_a), self.version_info(ref_b)
        keys = sorted(set(a.metrics) | set(b.metrics))
        metrics = {k: {"a": a.metrics.get(k), "b": b.metrics.get(k)} for k in keys}
        for row in metrics.values():
            if row["a"] is not None and row["b"] is not None:
                row["delta"] = row["b"] - row["a"]
        pkeys = sorted(set(a.params) | set(b.params))
        params = {k: {"a": a.params.get(k), "b": b.params.get(k)} for k in pkeys if a.params.get(k) != b.params.get(k)}
        return {"a": a.ref, "b": b.ref, "metrics": metrics, "params_that_differ": params}


def stage_folder(parent: Path, name: str) -> Path:
    """A fresh scratch folder next to `parent` for building a model folder before it is logged or renamed."""
    parent.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(prefix=f".{name}.", suffix=".tmp", dir=parent))


def replace_folder(staged: Path, target: Path) -> Path:
    """Rename a fully written folder into place (the old one, if any, is removed only after the new one is there)."""
    old = None
    if target.exists():
        old = target.with_name(f".{target.name}.old")
        shutil.rmtree(old, ignore_errors=True)
        target.rename(old)
    staged.rename(target)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return target
