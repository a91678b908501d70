"""Rerun view of a team rollout: the team world's map, every robot's motion for the demonstration and then for the
imitation, on a `step` timeline and a `time` timeline, with each step's decision as text (chosen robot, top
candidates with V_valid and V_aligned, or why the team stayed inactive)."""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from iail_data.errors import IailError
from iail_data.sim.loader import load_world
from iail_data.sim.scenarios import load_scenarios
from iail_data.sim.team_world import TeamWorld
from iail_models.imitation.decision_rules import PAPERS, DecisionRules
from iail_models.imitation.from_registry import build_imitator
from iail_models.imitation.team import TeamRollout, imitate_scenario

APPLICATION_ID = "iail"
STEP_TIMELINE = "step"
TIME_TIMELINE = "time"
AREA_COLOURS = {"monitoring": (80, 160, 255), "items": (255, 170, 40), "delivery": (60, 200, 90)}


class RolloutViewError(IailError):
    """A rollout view was asked for with a bad scenario reference or output path."""


@dataclass(frozen=True)
class RolloutViewSummary:
    path: Path | None
    steps: int
    decisions: list[str]
    entities: list[str]


def rollout_blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="/world", name="team world"),
            rrb.Vertical(
                rrb.TextLogView(origin="/decisions", name="decisions"),
                rrb.TextDocumentView(origin="/scenario", name="scenario"),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=STEP_TIMELINE),
        collapse_panels=False,
    )


def log_world_map(rec: rr.RecordingStream, world: TeamWorld) -> list[str]:
    """The floor, obstacles (pool, tables, drawer) and the named areas, all static."""
    f = world.file
    x0, y0, x1, y1 = f.floor
    rec.log(
        "world/floor",
        rr.Boxes2D(mins=[[x0, y0]], sizes=[[x1 - x0, y1 - y0]], labels=["floor"], colors=[(200, 200, 200)]),
        static=True,
    )
    rects = np.array([o.rect for o in f.obstacles], dtype=np.float64)
    rec.log(
        "world/obstacles",
        rr.Boxes2D(
            mins=rects[:, :2],
            sizes=rects[:, 2:] - rects[:, :2],
            labels=[o.name for o in f.obstacles],
            colors=[(70, 130, 220) if o.water else (150, 110, 80) for o in f.obstacles],
        ),
        static=True,
    )
    names, positions, colours = [], [], []
    for name, area in f.areas.items():
        if area.position is not None:
            xy = area.position[:2]
        elif area.slots:
            xy = np.mean(np.asarray(area.slots)[:, :2], axis=0)
        else:
            continue
        names.append(name)
        positions.append(xy)
        colours.append(AREA_COLOURS[area.kind])
    rec.log("world/areas", rr.Points2D(positions, labels=names, colors=colours, radii=0.15), static=True)
    return ["world/floor", "world/obstacles", "world/areas"]


def _xy(world: TeamWorld, robot: str, states: np.ndarray) -> np.ndarray:
    """Where a robot is on the map: its x, y state when it moves, its fixed base when it is bolted down."""
    names = list(world.spec(robot).state.names)
    if "x" in names and "y" in names:
        return states[:, [names.index("x"), names.index("y")]]
    base = world.entry(robot).base
    return np.repeat(np.asarray([base[:2]], dtype=np.float64), len(states), axis=0)


def log_rollout(rec: rr.RecordingStream, world: TeamWorld, rollout: TeamRollout) -> RolloutViewSummary:
    entities = log_world_map(rec, world)
    scenario = rollout.scenario
    rec.log(
        "scenario",
        rr.TextDocument(
            f"## Scenario {scenario.id} ({scenario.category})\n\n"
            f"- user at **{scenario.user_location}**, demonstrated item **{scenario.demo_item}**, "
            f"deliver to **{scenario.destination}**\n- learners: {', '.join(rollout.learners)}"
            + (f" (removed: {scenario.removed})" if scenario.removed else "")
            + "\n- items: "
            + "; ".join(f"{a}: {', '.join(v)}" for a, v in scenario.items.items()),
            media_type=rr.MediaType.MARKDOWN,
        ),
        static=True,
    )
    entities.append("scenario")
    clock = 0.0
    decisions: list[str] = []
    phases = [
        ("demonstration", s.robot, s.execution, f"demonstration: {s.robot} {s.intent.key()}") for s in rollout.demo
    ]
    for s in rollout.steps:
        d = s.decision
        if d.inactive:
            text = f"imitation of {s.demo_intent.key()}: {d.reason}"
        else:
            tops = "; ".join(
                f"{c.robot}#{c.index} V_valid={c.v_valid:.2f} V_aligned={c.v_aligned:.2f}{' pass' if c.passed else ''}"
                for cs in d.top.values()
                for c in cs[:1]
            )
            achieved = s.achieved.key() if s.achieved else "nothing"
            text = (
                f"imitation of {s.demo_intent.key()}: {d.robot} chosen ({d.reason}); top: {tops}; achieved {achieved}"
            )
        phases.append(("imitation", d.robot, s.execution, text))
    for k, (part, robot, execution, text) in enumerate(phases):
        rec.set_time(STEP_TIMELINE, sequence=k)
        rec.set_time(TIME_TIMELINE, duration=clock)
        rec.log("decisions", rr.TextLog(text, level="INFO" if execution is not None else "WARN"))
        decisions.append(text)
        if execution is None:
            clock += 1.0
            continue
        xy = _xy(world, robot, np.asarray(execution.states))
        dt = world.dt(robot)
        entity = f"world/{part}/{robot}"
        rec.log(f"{entity}/path", rr.LineStrips2D([xy], labels=[robot]))
        for t, point in enumerate(xy):
            rec.set_time(TIME_TIMELINE, duration=clock + t * dt)
            rec.log(entity, rr.Points2D([point], labels=[robot], radii=0.12))
        clock += len(xy) * dt
        if entity not in entities:
            entities += [entity, f"{entity}/path"]
    return RolloutViewSummary(None, len(phases), decisions, entities)


def rollout_for(
    bundle_ref: str | Path,
    scenario_file: Path | str,
    index: int,
    generators: dict[str, str] | None,
    registry_uri: str | None,
    candidates: int,
    seed: int,
    rules: DecisionRules = PAPERS,
) -> tuple[TeamWorld, TeamRollout]:
    world = load_world("team")
    scenarios = load_scenarios(scenario_file)
    if not 0 <= index < len(scenarios):
        raise RolloutViewError(f"{scenario_file}: no scenario {index} (it has {len(scenarios)})")
    scenario = scenarios[index]
    learners = [r for r in world.file.teams["learner"] if r != scenario.removed]
    imitator, _ = build_imitator(bundle_ref, learners, generators, registry_uri, rules=rules)
    return world, imitate_scenario(world, imitator, scenario, seed=seed, candidates=candidates)


def save_rollout_view(
    bundle_ref: str | Path,
    scenario_file: Path | str,
    index: int,
    out: Path | str,
    generators: dict[str, str] | None = None,
    registry_uri: str | None = None,
    candidates: int = 256,
    seed: int = 0,
    rules: DecisionRules = PAPERS,
) -> RolloutViewSummary:
    """Imitate one scenario, deciding by `rules` (as `iail imitate` does), and write its recording to `out` (.rrd)
    atomically."""
    out = Path(out)
    if out.suffix != ".rrd":
        raise RolloutViewError(f"{out}: a recording file must end in .rrd")
    world, rollout = rollout_for(bundle_ref, scenario_file, index, generators, registry_uri, candidates, seed, rules)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=".rrd", dir=out.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"rollout:{rollout.scenario.id}:{seed}")
        rec.save(tmp, default_blueprint=rollout_blueprint())
        summary = log_rollout(rec, world, rollout)
        rec.flush()
        rec.disconnect()
        tmp.rename(out)
    finally:
        tmp.unlink(missing_ok=True)
    return RolloutViewSummary(out, summary.steps, summary.decisions, summary.entities)
