"""An MLflow run as a training tracker: params once, per-step metrics batched, final status on close."""

from __future__ import annotations

import json
import time
from typing import Any

from iail_models.registry.store import Registry

MAX_PARAM_CHARS = 6000  # MLflow's limit on a param value


class MlflowTracker:
    """Logs to a new run, or to an existing one when resuming (`run_id`)."""

    def __init__(
        self,
        registry: Registry,
        experiment: str,
        run_name: str | None = None,
        run_id: str | None = None,
        tags: dict[str, str] | None = None,
        flush_every: int = 200,
    ):
        from mlflow.entities import Metric

        self._metric = Metric
        self.registry = registry
        client = registry.client
        if run_id:
            self.run_id = run_id
            client.update_run(run_id, status="RUNNING")
        else:
            run = client.create_run(registry.experiment_id(experiment), run_name=run_name, tags=tags or {})
            self.run_id = run.info.run_id
        self._pending: list[Any] = []
        self.flush_every = flush_every

    def log_params(self, params: dict[str, Any]) -> None:
        from mlflow.entities import Param

        items = [Param(k, _param_text(v)) for k, v in params.items()]
        for i in range(0, len(items), 100):
            self.registry.client.log_batch(self.run_id, params=items[i : i + 100])

    def log_metrics(self, metrics: dict[str, float], step: int) -> None:
        now = int(time.time() * 1000)
        self._pending.extend(self._metric(k, float(v), now, step) for k, v in metrics.items())
        if len(self._pending) >= self.flush_every:
            self.flush()

    def set_tags(self, tags: dict[str, str]) -> None:
        for k, v in tags.items():
            self.registry.client.set_tag(self.run_id, k, v)

    def flush(self) -> None:
        while self._pending:
            batch, self._pending = self._pending[:1000], self._pending[1000:]
            self.registry.client.log_batch(self.run_id, metrics=batch)

    def finish(self, status: str = "FINISHED") -> None:
        self.flush()
        self.registry.client.set_terminated(self.run_id, status=status)


def _param_text(value: Any) -> str:
    text = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
    return text[:MAX_PARAM_CHARS]
