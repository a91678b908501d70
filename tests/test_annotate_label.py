"""`iail annotate label` driven through a pseudo-terminal: accept, edit (with a word it cannot place), quit, resume."""

from __future__ import annotations

import os
import pty
import select
import sys
import time

import pytest

from iail_data.annotation import read_episode_labels
from iail_data.annotation.labeller import EDIT_PROMPT, PROMPT, session_path
from iail_data.intent import Intent
from tests.test_annotate_support import YELLOW_TAPE, spark_dataset


def _run_in_pty(args: list[str], script: list[tuple[str, str]], timeout: float = 60.0) -> str:
    """Fork the real CLI onto a pty (the child shares this process's imports, so no start-up cost) and answer each
    expected prompt with its reply; returns everything the terminal showed."""
    pid, fd = pty.fork()
    if pid == 0:  # the child: a terminal session running `iail ...`
        code = 1
        try:
            sys.stdin = os.fdopen(0, "r")
            sys.stdout = os.fdopen(1, "w", buffering=1)
            sys.stderr = os.fdopen(2, "w", buffering=1)
            from cli.app import app

            try:
                app(args, standalone_mode=False)
                code = 0
            except SystemExit as exc:
                code = int(exc.code or 0)
        finally:
            os._exit(code)
    seen = b""
    deadline = time.monotonic() + timeout

    def read_more() -> bool:
        """Append what the terminal shows next; False once the child has closed it."""
        nonlocal seen
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out; terminal so far:\n{seen.decode()}")
        ready, _, _ = select.select([fd], [], [], 0.5)
        if not ready:
            return True
        try:
            chunk = os.read(fd, 4096)
        except OSError:  # EIO: the child closed the terminal
            return False
        seen += chunk
        return bool(chunk)

    consumed = 0
    for expect, reply in script:
        marker = expect.encode()
        while seen.find(marker, consumed) < 0:
            if not read_more():
                raise AssertionError(f"terminal closed before {expect!r}:\n{seen.decode()}")
        consumed = seen.find(marker, consumed) + len(marker)
        os.write(fd, reply.encode() + b"\n")
    while read_more():
        pass
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0, seen.decode()
    return seen.decode().replace("\r\n", "\n")


@pytest.fixture
def dataset(tmp_path):
    intents = [Intent("delivery", "D1", YELLOW_TAPE), None, None, None]
    return spark_dataset(tmp_path / "spark", intents, ends=[(3.0, 0.0), (1.0, 1.0), (2.0, 2.0), (3.0, 0.0)])


def test_accept_edit_quit_then_resume_where_it_stopped(dataset):
    args = ["annotate", "label", str(dataset), "--annotator", "ana"]
    first = _run_in_pty(
        args,
        [
            (PROMPT, "a"),  # episode 0: accept the suggestion from its intent
            (PROMPT, "e"),  # episode 1: edit; the first try has a word the vocabulary lacks
            (EDIT_PROMPT, "grab the frobnicator"),
            (PROMPT, "e"),
            (EDIT_PROMPT, "monitor M2"),
            (PROMPT, "q"),  # episode 2: quit
        ],
    )
    assert "episode 0 (1/4) spark: 0.8 s, 8 frames; start x=0.00, y=0.00; end x=3.00, y=0.00" in first
    assert "suggestion 0: deliver the yellow plastic tape to the first drop-off at D1" in first
    assert "not understood: 'grab the frobnicator': unknown word frobnicator" in first
    assert "1 accepted, 1 edited, 0 skipped; stored as v0001; 2 left" in first
    labels = read_episode_labels(dataset)
    assert labels[0][0].text == "deliver the yellow plastic tape to the first drop-off at D1"
    assert {(lb.source, lb.annotator) for lb in labels[0]} == {("sim", "ana")}
    assert [lb.text for lb in labels[1]] == ["monitor M2", "monitor the pool steps at M2", "monitor the pool steps"]
    assert labels[1][0].source == "human" and labels[1][1].source == "generated"
    assert labels[2][0].source == "dataset"
    assert session_path(dataset).exists()

    second = _run_in_pty(args, [(PROMPT, "s"), (PROMPT, "e"), (EDIT_PROMPT, "deliver to D1")])
    assert "resuming: 2 episodes answered before, 2 to go" in second
    assert "episode 2 (1/2)" in second and "episode 0 (" not in second and "episode 1 (" not in second
    assert "0 accepted, 1 edited, 1 skipped; stored as v0002; 0 left" in second
    labels = read_episode_labels(dataset)
    assert labels[3][0].text == "deliver to D1" and labels[2][0].source == "dataset"
    assert labels[1][0].text == "monitor M2"
    assert not session_path(dataset).exists()
