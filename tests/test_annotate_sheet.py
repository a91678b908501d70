"""Review sheets through the real CLI: export, edit, import all or nothing, and every bad-input case as one line."""

from __future__ import annotations

import csv
import json

import pytest

from iail_data.annotation import annotation_set_version, read_episode_labels
from iail_data.annotation import store as store_module
from iail_data.annotation.sheet import SHEET_COLUMNS, SheetError, import_sheets
from iail_data.intent import Intent
from tests.cli_runner import run_iail
from tests.test_annotate_support import YELLOW_TAPE, spark_dataset


@pytest.fixture
def annotated(tmp_path):
    root = spark_dataset(tmp_path / "spark", [Intent("delivery", "D1", YELLOW_TAPE), None, None])
    assert run_iail("annotate", "auto", root).exit_code == 0
    return root


def _export(root, sheet):
    result = run_iail("annotate", "export", root, sheet)
    assert result.exit_code == 0, result.stderr
    return sheet


def _rows(sheet):
    with sheet.open(newline="") as fh:
        return list(csv.DictReader(fh))


def _write_rows(sheet, rows, columns=SHEET_COLUMNS):
    with sheet.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(columns))
        writer.writeheader()
        writer.writerows(rows)


def _snapshot(root):
    return {p.relative_to(root): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def test_export_lists_summary_labels_and_suggestions(annotated, tmp_path):
    rows = _rows(_export(annotated, tmp_path / "sheet.csv"))
    assert [r["episode_index"] for r in rows] == ["0", "1", "2"]
    first = rows[0]
    assert first["robot"] == "spark" and first["base_version"] == "v0001" and first["duration_s"] == "0.8"
    assert first["summary"].startswith("0.8 s, 8 frames; start x=0.00, y=0.00; end x=0.00")
    assert first["labels"].split(" | ")[0] == "deliver the yellow plastic tape to the first drop-off at D1"
    assert first["suggestions"] == first["current_labels"] == first["labels"]
    assert rows[1]["suggestions"] == "" and rows[1]["labels"] == "recorded episode 1"
    jsonl = _export(annotated, tmp_path / "sheet.jsonl")
    records = [json.loads(line) for line in jsonl.read_text().splitlines()]
    assert list(records[0]) == list(SHEET_COLUMNS) and records[2]["episode_index"] == 2


def test_import_applies_edited_rows_and_expands_one_label_into_levels(annotated, tmp_path):
    sheet = _export(annotated, tmp_path / "sheet.csv")
    rows = _rows(sheet)
    rows[1]["labels"] = "grab the yellow tape from the drawer"
    rows[2]["labels"] = "deliver a tape to D2 | deliver an item to D2 | deliver to D2"
    _write_rows(sheet, rows)
    result = run_iail("annotate", "import", sheet, "--annotator", "ana", "--json")
    assert result.exit_code == 0, result.stderr
    out = json.loads(result.stdout)
    assert out[0]["version"] == "v0002" and out[0]["changed"] == [1, 2] and out[0]["unchanged"] == 1
    labels = read_episode_labels(annotated)
    assert [(lb.text, lb.level, lb.source) for lb in labels[1]] == [
        ("grab the yellow tape from the drawer", 0, "human"),
        ("pick up a yellow plastic tape", 1, "generated"),
        ("pick up a plastic tape", 2, "generated"),
        ("pick up a yellow tape", 3, "generated"),
        ("pick up a tape", 4, "generated"),
    ]
    assert {lb.annotator for lb in labels[1]} == {"ana"}
    assert [lb.level for lb in labels[2]] == [0, 1, 2] and labels[2][0].source == "human"
    assert labels[0] == read_episode_labels(annotated, "v0001")[0]


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda rows: rows[2].update(labels="grab the frobnicator"),
            "line 4 (episode 2): 'grab the frobnicator': unknown word frobnicator; nothing was imported",
        ),
        (lambda rows: rows[1].update(labels=" "), "line 3 (episode 1): empty label"),
        (lambda rows: rows[1].update(labels="deliver to D1 |  | deliver"), "line 3 (episode 1): empty label"),
        (lambda rows: rows[2].update(episode_index="17"), "line 4 (episode 17): no episode 17 in"),
        (lambda rows: rows[2].update(episode_index="0"), "line 4 (episode 0): episode 0 appears twice"),
    ],
)
def test_a_bad_row_anywhere_imports_nothing(annotated, tmp_path, edit, message):
    sheet = _export(annotated, tmp_path / "sheet.csv")
    rows = _rows(sheet)
    rows[0]["labels"] = "deliver the yellow tape to D1"  # a good edit before the bad one
    edit(rows)
    _write_rows(sheet, rows)
    before = _snapshot(annotated)
    result = run_iail("annotate", "import", sheet)
    assert result.exit_code == 2
    assert result.stderr.startswith("error: ") and result.stderr.count("\n") == 1
    assert message in result.stderr
    assert _snapshot(annotated) == before


def test_a_changed_column_set_is_refused(annotated, tmp_path):
    sheet = _export(annotated, tmp_path / "sheet.csv")
    rows = _rows(sheet)
    for row in rows:
        row["notes"] = "checked"
        del row["suggestions"]
    _write_rows(sheet, rows, [c for c in SHEET_COLUMNS if c != "suggestions"] + ["notes"])
    result = run_iail("annotate", "import", sheet)
    assert result.exit_code == 2
    assert "column set differs from the exported sheet (added notes; removed suggestions)" in result.stderr


def test_two_sheets_for_one_dataset_and_a_stale_sheet_are_refused(annotated, tmp_path):
    a = _export(annotated, tmp_path / "a.csv")
    b = _export(annotated, tmp_path / "b.jsonl")
    result = run_iail("annotate", "import", a, b)
    assert result.exit_code == 2 and "import one sheet per dataset at a time" in result.stderr
    rows = _rows(a)
    rows[1]["labels"] = "monitor M2"
    _write_rows(a, rows)
    assert run_iail("annotate", "import", a).exit_code == 0
    result = run_iail("annotate", "import", a)  # exported from v0001, the dataset is at v0002 now
    assert result.exit_code == 2 and "exported from annotation set v0001, the dataset is now at v0002" in result.stderr


def test_a_crash_half_way_through_the_write_leaves_the_labels_as_they_were(annotated, tmp_path, monkeypatch):
    sheet = _export(annotated, tmp_path / "sheet.csv")
    rows = _rows(sheet)
    rows[1]["labels"] = "monitor M2"
    _write_rows(sheet, rows)
    before = _snapshot(annotated)
    real = store_module._replace_bytes
    calls = []

    def crash_on_the_index(path, payload):  # the data files and tasks are already rewritten by now
        calls.append(path.name)
        if path.name == "index.json":
            raise OSError("disk full")
        real(path, payload)

    monkeypatch.setattr(store_module, "_replace_bytes", crash_on_the_index)
    with pytest.raises(OSError, match="disk full"):
        import_sheets([sheet])
    assert "info.json" in calls and "v0002.jsonl" in calls
    assert _snapshot(annotated) == before
    assert annotation_set_version(annotated) == "v0001"
    assert not list(annotated.parent.glob(".spark.*"))


def test_sheet_suffix_and_missing_sheet_are_clear_errors(annotated, tmp_path):
    with pytest.raises(SheetError, match=r"sheet.txt: sheet must end in .csv or .jsonl"):
        import_sheets([tmp_path / "sheet.txt"])
    result = run_iail("annotate", "import", tmp_path / "missing.csv")
    assert result.exit_code == 2 and "missing.csv: no such sheet" in result.stderr
