"""`iail sim`: the simulated worlds: list them, generate expert datasets, sample evaluation scenarios."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from cli.common import IailTyper, JsonFlag, console, print_json, progress_bar
from iail_data.paths import home_subdir

app = IailTyper(help="Simulated heterogeneous-robot worlds: expert datasets, executor + oracle, scenarios.")

WorldOpt = Annotated[str, typer.Option("--world", "-w", help="team | monitoring | picking")]
SeedOpt = Annotated[int, typer.Option("--seed", help="Random seed; the same seed gives the same bytes.")]


@app.command()
def worlds(as_json: JsonFlag = False) -> None:
    """List the worlds with their robots, areas, noise and how their robots' drivers execute a planned motion."""
    from iail_data.sim import list_worlds, load_world

    rows = []
    for name in list_worlds():
        world = load_world(name)
        rows.append(
            {
                "world": name,
                "robots": world.robots,
                "areas": list(world.file.areas) or list(world.file.targets),
                "description": world.file.description,
                "noise": world.file.noise.model_dump(),
                "tracking_gain": world.tracking_gain,
            }
        )
    if as_json:
        print_json(rows)
        return
    table = Table("world", "robots", "areas / targets", "driver")
    for row in rows:
        driver = f"tracking, gain {row['tracking_gain']:g}" if row["tracking_gain"] else "open loop"
        table.add_row(row["world"], ", ".join(row["robots"]), ", ".join(row["areas"]) or "-", driver)
    console.print(table)


@app.command()
def generate(
    world: WorldOpt = "team",
    episodes_per_robot: Annotated[int, typer.Option("--episodes-per-robot", "-n", help="Episodes per robot.")] = 100,
    seed: SeedOpt = 0,
    out: Annotated[
        Path | None, typer.Option("--out", help="Output folder (default: IAIL_HOME/datasets/sim-<world>).")
    ] = None,
    robots: Annotated[list[str] | None, typer.Option("--robot", help="Only these robots (repeatable).")] = None,
    workers: Annotated[int, typer.Option("--workers", help="Robots generated in parallel processes.")] = 1,
    as_json: JsonFlag = False,
) -> None:
    """Write one LeRobot dataset per robot of a world, each episode with its executed structured intent."""
    from iail_data.sim import generate_datasets, load_world

    w = load_world(world)
    chosen = robots or w.robots
    out = out or home_subdir("datasets") / f"sim-{world}"
    with progress_bar(f"generating {world}", episodes_per_robot * len(chosen), enabled=not as_json) as bar:
        summary = generate_datasets(
            w, episodes_per_robot, seed, out, robots=chosen, progress=bar.advance, workers=workers
        )
    if as_json:
        print_json(summary)
        return
    table = Table("robot", "episodes", "frames", "attempts", "intents", "dataset")
    for r in summary.robots:
        phases = Counter(k.split(":")[0].split("@")[0] for k in r.intents for _ in range(r.intents[k]))
        table.add_row(
            r.robot,
            str(r.episodes),
            str(r.frames),
            str(r.attempts),
            ", ".join(f"{p} {n}" for p, n in sorted(phases.items())),
            str(r.root),
        )
    console.print(table)
    console.print(f"{summary.episodes} episodes in {summary.out_dir} (world {summary.world}, seed {summary.seed})")


@app.command()
def scenarios(
    world: WorldOpt = "team",
    count: Annotated[int, typer.Option("--count", help="How many scenarios.")] = 30,
    seed: SeedOpt = 0,
    out: Annotated[Path, typer.Option("--out", help="Scenario JSON file to write.")] = Path("scenarios.json"),
    chains: Annotated[
        bool,
        typer.Option(
            "--chains",
            help="Also show each scenario's learner chain: who does which step in the run of the learners' own "
            "experts that makes a scenario feasible (what the expert-plan ceiling and 'each step on its own' use).",
        ),
    ] = False,
    as_json: JsonFlag = False,
) -> None:
    """Sample team-world evaluation scenarios; each one's category is computed by executing the learners' experts."""
    from iail_data.sim import load_world, sample_scenarios, save_scenarios
    from iail_data.sim.scenarios import learner_chain

    w = load_world(world)
    with progress_bar("categorising scenarios", None, enabled=not as_json):
        result = sample_scenarios(w, count, seed)
        chain_of = {s.id: learner_chain(w, s) for s in result} if chains else {}
    path = save_scenarios(result, out, world=w.name)
    counts = Counter(s.category for s in result)
    if as_json:
        doc = {
            "path": str(path),
            "count": len(result),
            "categories": dict(counts),
            "removed": sum(1 for s in result if s.removed),
        }
        if chains:
            doc["chains"] = {
                sid: [{"phase": c.phase, "robot": c.robot, "intent": c.intent.key()} for c in chain]
                for sid, chain in chain_of.items()
            }
        print_json(doc)
        return
    if chains:
        table = Table("scenario", "category", "removed", "user", "item to destination", "learner chain")
        for s in result:
            steps = " > ".join(f"{c.robot} {c.intent.key()}" for c in chain_of[s.id]) or "-"
            table.add_row(
                s.id, s.category, s.removed or "-", s.user_location, f"{s.demo_item} to {s.destination}", steps
            )
        console.print(table)
    console.print(f"{len(result)} scenarios -> {path}")
    console.print(
        ", ".join(f"{c} {n}" for c, n in sorted(counts.items()))
        + f"; a learner removed in {sum(1 for s in result if s.removed)}"
    )
