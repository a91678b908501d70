"""As-of-backward alignment, segmentation and field paths, checked against brute force on random streams."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from iail_data.ingest.alignment import Stream, align_streams, grid_ticks
from iail_data.ingest.field_path import FieldPathError, FieldPathSyntaxError, parse_field_path
from iail_data.ingest.segmentation import fixed_windows, labels_for, marker_intervals, most_detailed, within_markers

MS = 1_000_000

sorted_times = st.lists(st.integers(0, 3000), min_size=1, max_size=60).map(lambda v: np.array(sorted(v)) * MS)


@settings(max_examples=60, deadline=None)
@given(
    a=sorted_times, b=sorted_times, tol_a=st.integers(1, 400), tol_b=st.integers(1, 400), fps=st.sampled_from([5, 30])
)
def test_as_of_backward_never_uses_a_future_or_stale_sample(a, b, tol_a, tol_b, fps):
    max_gap = 10**12  # no gap splitting here: only tolerance and warm-up
    grid = align_streams([Stream("a", a, tol_a * MS), Stream("b", b, tol_b * MS)], fps, max_gap)
    start, end = min(a[0], b[0]), max(a[-1], b[-1])
    assert grid.ticks[0] == start and grid.ticks[-1] <= end < grid.ticks[-1] + 10**9 // fps + 1
    for k, tick in enumerate(grid.ticks.tolist()):
        ok = True
        for name, times, tol in (("a", a, tol_a), ("b", b, tol_b)):
            before = [i for i, t in enumerate(times.tolist()) if t <= tick]
            if not before:
                ok = False
                continue
            i = before[-1]  # brute force: the last sample at or before the tick
            if grid.valid[k]:
                assert grid.held[name][k] == i
                assert times[i] <= tick  # never a future sample
            if tick - times[i] > tol * MS:
                ok = False
        assert bool(grid.valid[k]) == ok
    warm = sum(1 for t in grid.ticks.tolist() if t < max(a[0], b[0]))
    assert grid.dropped["warm_up"] == warm


def test_gap_longer_than_the_limit_splits_runs():
    times = np.array([0, 100, 200, 300, 1000, 1100, 1200]) * MS
    grid = align_streams([Stream("s", times, 500 * MS)], 10, 400 * MS)
    # The sample at 300 ms is followed by a 700 ms gap: ticks 400..800 ms are dropped although within tolerance
    # (a gap), 900 ms is 600 ms past the sample, beyond tolerance too (stale).
    assert grid.runs() == [(0, 4), (10, 13)]
    assert grid.dropped == {"warm_up": 0, "stale": 1, "gap": 5}


def test_grid_ticks_are_exact_integers():
    ticks = grid_ticks(7, 7 + 10**9, 3)
    assert ticks.tolist() == [7, 7 + 333_333_333, 7 + 666_666_666, 7 + 10**9]


def test_windows_markers_and_labels():
    assert [(s.start, s.stop) for s in fixed_windows([(0, 7), (9, 12)], 3)] == [(0, 3), (3, 6), (6, 7), (9, 12)]
    times = np.array([10, 20, 30, 40, 50])
    starts = np.array([True, False, False, True, True])  # an end with nothing open is ignored; a start restarts
    assert marker_intervals(times, starts) == [(10, 20), (40, 49), (50, np.iinfo(np.int64).max)]
    ticks = np.arange(0, 100, 5)
    segs = within_markers([(0, 20)], ticks, [(10, 20), (40, 49)])
    assert [(s.start, s.stop) for s in segs] == [(2, 5), (8, 10)]
    label_t = np.array([0, 15, 30])
    assert labels_for(10, 20, label_t, ["a", "b c", "d"]) == ["a", "b c"]
    assert labels_for(31, 40, label_t, ["a", "b c", "d"]) == ["d"]
    assert most_detailed(["pick", "pick up the red cup", "pick the cup"]) == "pick up the red cup"


def test_field_paths():
    msg = SimpleNamespace(
        name=["wrist", "elbow"],
        position=[0.5, -1.25],
        pose=SimpleNamespace(position=SimpleNamespace(x=3.0)),
        data=[7, 8, 9],
    )
    for text, want in [("position[name=elbow]", -1.25), ("pose.position.x", 3.0), ("data[2]", 9.0), ("data[-1]", 9.0)]:
        path = parse_field_path(text)
        assert path.resolve_number(msg) == want
        assert path.number_getter()(msg) == want
    assert parse_field_path("observation.state[1]").resolve_number({"observation.state": [4.0, 5.0]}) == 5.0
    with pytest.raises(FieldPathError, match="'shoulder' not in the message's name list"):
        parse_field_path("position[name=shoulder]").number_getter()(msg)
    with pytest.raises(FieldPathError, match="no 'orientation' \\(has: position\\)"):
        parse_field_path("pose.orientation.w").number_getter()(msg)
    with pytest.raises(FieldPathError, match="index 5 out of range"):
        parse_field_path("data[5]").resolve(msg)
    with pytest.raises(FieldPathError, match="is a list, not a number"):
        parse_field_path("data").resolve_number(msg)
    for bad in ["", "pose..x", "data[a b]", "data[=x]", "1abc"]:
        with pytest.raises(FieldPathSyntaxError):
            parse_field_path(bad)
