"""Where the registry lives and how to talk to it: an MLflow client on a URI, SQLite under the data home by default."""

from __future__ import annotations

import logging
import os
from pathlib import Path
from urllib.parse import urlparse

from iail_data.errors import IailError
from iail_data.paths import home_subdir

REGISTRY_URI_ENV = "IAIL_REGISTRY_URI"
DEFAULT_DB_NAME = "mlflow.db"


class RegistryError(IailError):
    """A registry reference that does not resolve, or a registry that cannot be reached."""


def quiet_mlflow() -> None:
    """MLflow and alembic log set-up chatter at INFO and draw download bars; our CLI output stays clean."""
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
    os.environ.setdefault("MLFLOW_LOGGING_LEVEL", "ERROR")
    os.environ.setdefault("MLFLOW_TRACKING_INSECURE_TLS", "false")
    for name in ("mlflow", "alembic", "sqlalchemy", "urllib3"):
        logging.getLogger(name).setLevel(logging.WARNING if name != "mlflow" else logging.ERROR)


def default_registry_uri() -> str:
    return f"sqlite:///{home_subdir('registry') / DEFAULT_DB_NAME}"


def resolve_registry_uri(uri: str | None = None) -> str:
    """An explicit URI, else $IAIL_REGISTRY_URI, else the SQLite file under `iail_home()/registry`."""
    return uri or os.environ.get(REGISTRY_URI_ENV) or default_registry_uri()


def artifact_root_for(uri: str) -> str | None:
    """Artifacts of a SQLite registry sit beside its database file; a server decides for itself (None)."""
    parsed = urlparse(uri)
    if parsed.scheme != "sqlite":
        return None
    db_path = Path(uri.removeprefix("sqlite:///"))
    return (db_path.parent / "artifacts").resolve().as_uri()


class Registry:
    """One MLflow client used for both tracking (runs, metrics) and the model registry."""

    def __init__(self, uri: str | None = None):
        quiet_mlflow()
        from mlflow import MlflowClient

        quiet_mlflow()  # importing mlflow configures its loggers again
        self.uri = resolve_registry_uri(uri)
        if not self.uri.startswith("sqlite:///"):
            self.client = MlflowClient(tracking_uri=self.uri, registry_uri=self.uri)
            return
        # MLflow creates and migrates a SQLite database's tables when a client first opens it. Two commands opening a
        # new home at once (two trainings started side by side) would both do it, and one would fail ("table
        # experiments already exists", "duplicate column name"); so the client is made, and both its stores first
        # used, under a lock file beside the database.
        from filelock import FileLock

        db = Path(self.uri.removeprefix("sqlite:///"))
        db.parent.mkdir(parents=True, exist_ok=True)
        with FileLock(db.with_name(db.name + ".lock")):
            self.client = MlflowClient(tracking_uri=self.uri, registry_uri=self.uri)
            self.client.search_experiments(max_results=1)
            self.client.search_registered_models(max_results=1)

    def experiment_id(self, name: str) -> str:
        """The experiment's id, created on first use with its artifacts under the registry's artifact root."""
        found = self.client.get_experiment_by_name(name)
        if found is not None:
            return found.experiment_id
        root = artifact_root_for(self.uri)
        location = f"{root}/{name}" if root else None
        try:
            return self.client.create_experiment(name, artifact_location=location)
        except Exception:  # another process created it between our look-up and create: use theirs
            found = self.client.get_experiment_by_name(name)
            if found is None:
                raise
            return found.experiment_id
