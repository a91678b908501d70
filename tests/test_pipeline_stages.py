"""The stage ledger the quickstart and `iail protocol` resume from: what a finished stage records, when it counts as
reusable (its outputs there, its settings the same, every stage before it reused), and that its file is whole after
every stage."""

from __future__ import annotations

import json
from dataclasses import dataclass, fields, replace

from iail_models.pipeline_stages import PipelineResult, StageLedger, stage_inputs
from iail_models.protocol_job import STAGE_INPUTS, ProtocolSettings


@dataclass(frozen=True)
class Sizes:
    shape: tuple[int, int]
    scale: float


def test_a_finished_stage_is_recorded_at_once_and_reusable_while_its_outputs_exist(tmp_path):
    path, data = tmp_path / "job.json", tmp_path / "data"
    ledger = StageLedger(path)
    assert ledger.state == {} and not ledger.have("generate")
    data.mkdir()
    ledger.done("generate", datasets=str(data))
    # Written after the stage, whole: a run stopped now resumes from it.
    stored = json.loads(path.read_text())
    assert stored["generate"]["datasets"] == str(data) and stored["generate"]["seconds"] >= 0
    assert not list(tmp_path.glob(".*.tmp"))

    again = StageLedger(path)
    assert again.have("generate", data) and again.ran == []
    data.rmdir()
    assert not again.have("generate", data)  # its output is gone: the stage must run again
    assert not StageLedger(path, fresh=True).have("generate")  # --force


def test_the_result_gives_the_time_of_the_stages_this_call_ran(tmp_path):
    ledger = StageLedger(tmp_path / "job.json")
    ledger.done("generate")
    ledger.done("annotate", versions={})
    result = PipelineResult(tmp_path, ledger.state, ledger.ran)
    assert list(result.stage_times()) == ["generate", "annotate"]
    assert result.to_dict()["ran"] == ["generate", "annotate"]


def test_a_stage_is_reused_only_with_the_same_settings_and_every_stage_before_it_reused(tmp_path):
    messages: list[str] = []
    ledger = StageLedger(tmp_path / "job.json", log=messages.append)
    ledger.done("generate", inputs={"episodes": 60, "seed": 0})
    ledger.done("unknown", inputs={"count": 40})
    assert ledger.reusable("generate", {"episodes": 60, "seed": 0}, True) and messages == []
    # A changed setting: redone, said in one line naming the setting, its old and its new value.
    assert not ledger.reusable("generate", {"episodes": 80, "seed": 0}, True)
    assert messages == ["generate: settings changed (episodes 60 -> 80): redone, and every stage after it"]
    # A stage made from a redone one is redone too, without a line of its own.
    assert not ledger.reusable("unknown", {"count": 40}, False) and len(messages) == 1
    # A setting the record does not have (a stage recorded before it existed) counts as changed.
    assert not ledger.reusable("unknown", {"count": 40, "mode": "executed"}, True)
    assert messages[-1] == "unknown: settings changed (mode None -> executed): redone, and every stage after it"
    # Settings compare as the record keeps them (JSON): a tuple's list, a float's int.
    assert stage_inputs(Sizes((1, 2), 3.0), ("shape", "scale")) == {"shape": [1, 2], "scale": 3.0}


def test_every_protocol_setting_is_read_by_some_stage():
    assert set().union(*STAGE_INPUTS.values()) == {f.name for f in fields(ProtocolSettings)}
    monitoring = ProtocolSettings.for_world("monitoring")
    changed = replace(monitoring, runs=6, seeds=3, candidates=1024, baseline_steps=40)
    assert [s for s in STAGE_INPUTS if changed.inputs(s) != monitoring.inputs(s)] == ["evaluate"]
