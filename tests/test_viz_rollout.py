"""`iail viz rollout`: a real team-world rollout recorded in Rerun and read back with RrdReader.

The models are the real classes at the team robots' sizes with their initial weights, saved as folders and loaded the
way a user's models are: what the view must show (map, both teams' motion, each decision) does not depend on what the
weights have learned, and training seven generators would cost this test minutes.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from rerun.experimental import RrdReader

from iail_data.sim.loader import load_world
from iail_data.sim.scenarios import sample_scenarios, save_scenarios
from iail_models.bundle import IntentionBundle
from iail_models.imitation.thresholds import Thresholds
from tests.cli_runner import run_iail
from tests.untrained_models import untrained_models


def _models(tmp_path: Path) -> tuple[Path, dict[str, str]]:
    gens, encoders, annotation = untrained_models(load_world("team"))
    generators = {robot: str(gen.save(tmp_path / f"gen-{robot}")) for robot, gen in gens.items()}
    # Thresholds that let every candidate pass, so that the rollout has executed steps to draw.
    bundle = IntentionBundle(
        encoders,
        annotation.eval(),
        unknown_text="unknown",
        thresholds=Thresholds(valid=-10.0, aligned=0.0),
    )
    return bundle.save(tmp_path / "bundle"), generators


def test_rollout_recording_holds_map_motion_and_decisions(tmp_path):
    bundle, generators = _models(tmp_path)
    world = load_world("team")
    scenarios = tmp_path / "scenarios.json"
    save_scenarios(sample_scenarios(world, 2, seed=3), scenarios)
    out = tmp_path / "rollout.rrd"
    args = ["viz", "rollout", "--model", bundle, "--scenario", f"{scenarios}:0", "--candidates", "8", "--save", out]
    for robot, ref in generators.items():
        args += ["--generator", f"{robot}={ref}"]
    result = run_iail(*args)
    assert result.exit_code == 0, result.stderr
    assert out.exists()

    chunks: dict[str, list] = {}
    for chunk in RrdReader(out).stream().to_chunks():
        chunks.setdefault(chunk.entity_path, []).append(chunk)
    for entity in ("/world/floor", "/world/obstacles", "/world/areas", "/decisions", "/scenario"):
        assert entity in chunks, (entity, sorted(chunks))
    demo_robots = {p.split("/")[3] for p in chunks if p.startswith("/world/demonstration/")}
    assert demo_robots == {"tello", "dual_arm", "spark"}
    assert any(p.startswith("/world/imitation/") for p in chunks)  # with pass-everything thresholds a learner acts
    areas = [
        v
        for c in chunks["/world/areas"]
        for row in c.to_record_batch().column("Points2D:labels").to_pylist()
        for v in row
    ]
    assert set(areas) == set(world.file.areas)
    decisions = [c for c in chunks["/decisions"] if not c.is_static]
    assert {"step", "time"} <= set(decisions[0].timeline_names)
    texts = [v for c in decisions for row in c.to_record_batch().column("TextLog:text").to_pylist() for v in row]
    assert len(texts) == 10  # five demonstrated steps, then five imitation decisions
    assert texts[0].startswith("demonstration: tello monitoring@M")
    assert all(t.startswith("imitation of ") for t in texts[5:])
    steps = [v for c in decisions for v in c.to_record_batch().column("step").to_pylist()]
    assert steps == list(range(10))
    done = subprocess.run(
        [str(Path(sys.executable).parent / "rerun"), "rrd", "verify", str(out)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
