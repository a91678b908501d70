"""What a training loop reports to: params once, metrics per step; the registry supplies the MLflow-backed one."""

from __future__ import annotations

from typing import Any, Protocol


class Tracker(Protocol):
    run_id: str | None

    def log_params(self, params: dict[str, Any]) -> None: ...

    def log_metrics(self, metrics: dict[str, float], step: int) -> None: ...

    def flush(self) -> None: ...


class MemoryTracker:
    """Keeps metrics in memory: the tracker for runs that log nowhere (non-main DDP ranks, library use, tests)."""

    def __init__(self) -> None:
        self.run_id: str | None = None
        self.params: dict[str, Any] = {}
        self.history: dict[str, list[tuple[int, float]]] = {}

    def log_params(self, params: dict[str, Any]) -> None:
        self.params.update(params)

    def log_metrics(self, metrics: dict[str, float], step: int) -> None:
        for key, value in metrics.items():
            self.history.setdefault(key, []).append((step, float(value)))

    def flush(self) -> None:
        return None
