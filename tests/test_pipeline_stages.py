"""The stage ledger the quickstart and `iail protocol` resume from: what a finished stage records, when it counts as
reusable, and that its file is whole after every stage."""

from __future__ import annotations

import json

from iail_models.pipeline_stages import PipelineResult, StageLedger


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
    ledger.reset()
    assert ledger.state == {}
