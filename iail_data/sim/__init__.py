"""The simulated heterogeneous-robot world: team, monitoring and picking worlds, experts, oracle, scenarios."""

from iail_data.sim.loader import list_worlds, load_world, load_world_from
from iail_data.sim.scenarios import (
    CATEGORIES,
    DemoStep,
    Scenario,
    categorise,
    demonstration,
    load_scenarios,
    sample_scenarios,
    save_scenarios,
)
from iail_data.sim.state import ItemState, WorldState
from iail_data.sim.world import BatchExecution, Execution, World


def __getattr__(name: str):
    # Dataset generation writes LeRobot datasets, and importing lerobot takes about 20 s here: only the code that
    # generates pays for it, not everything that runs a world (`iail imitate --world`, the evaluations' workers).
    if name in ("GenerateSummary", "generate_datasets"):
        from iail_data.sim import generate

        return getattr(generate, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "CATEGORIES",
    "BatchExecution",
    "DemoStep",
    "Execution",
    "GenerateSummary",
    "ItemState",
    "Scenario",
    "World",
    "WorldState",
    "categorise",
    "demonstration",
    "generate_datasets",
    "list_worlds",
    "load_scenarios",
    "load_world",
    "load_world_from",
    "sample_scenarios",
    "save_scenarios",
]
