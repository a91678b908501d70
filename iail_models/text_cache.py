"""The frozen backbone's sentence embeddings kept on disk, so that a text is embedded once per machine, not once per
process: every training, calibration and evaluation of the same labels, and every `iail imitate --instruction`, asks
the backbone only for texts it has never seen.

Why: loading the backbone costs several seconds, and embedding a large vocabulary far more (the default quickstart's
2,865 label texts took 17 s on one thread, in each of its two intention trainings). A bundle ships the embeddings of
its own vocabulary; this cache covers the rest (instructions, new labels, the next training).

Stored in a sqlite file under the data home (`IAIL_HOME/cache`), one per backbone (named by its weights' hash), as
(text, float32 bytes) rows: sqlite takes concurrent readers and writers from the quickstart's worker processes.
`IAIL_TEXT_CACHE=off` turns it off; a path there puts the file elsewhere. A text embedded alone and in a batch may
differ in the last bits (the batch's padding changes the sums' order: up to 1.3e-7 measured), so a result computed
with a warm cache can differ from one with a cold cache by that much; the tests turn the cache off except where they
test it, so that their numbers do not depend on the order they run in.
"""

from __future__ import annotations

import logging
import os
import sqlite3
import time
from collections.abc import Sequence
from contextlib import closing
from pathlib import Path

import numpy as np
import torch

from iail_data.paths import home_subdir

log = logging.getLogger(__name__)

OFF = "off"
_BATCH = 500  # texts per query: under sqlite's limit on bound parameters
_WAL_ATTEMPTS = 50  # tries to switch a new file to WAL mode (`_use_wal`), about 25 s in all


def cache_path(backbone_sha256: str) -> Path | None:
    """This backbone's cache file, or None when the cache is turned off."""
    asked = os.environ.get("IAIL_TEXT_CACHE", "").strip()
    if asked.lower() == OFF:
        return None
    folder = Path(asked).expanduser() if asked else home_subdir("cache")
    return folder / f"text-embeddings-{backbone_sha256[:16]}.sqlite"


def _connect(path: Path) -> sqlite3.Connection:
    # A connection per call, never kept: worker processes are forked, and a sqlite connection must not cross a fork.
    path.parent.mkdir(parents=True, exist_ok=True)
    conn = sqlite3.connect(path, timeout=60)
    try:
        _use_wal(conn)
        conn.execute("CREATE TABLE IF NOT EXISTS embedding (text TEXT PRIMARY KEY, vector BLOB NOT NULL)")
    except sqlite3.Error:
        conn.close()
        raise
    return conn


def _use_wal(conn: sqlite3.Connection) -> None:
    """Put the file in WAL mode, so that readers do not wait for a writer; the mode stays with the file.

    Why retried here: switching a new file's mode takes an exclusive lock, and sqlite answers another process that
    connects at that moment "database is locked" at once, without waiting its busy timeout. With four worker
    processes storing into one new cache, a worker's rows were lost that way in 4 of 10 tries (a scratch script of
    stop 43); once one process has switched, the others find WAL already set."""
    for attempt in range(_WAL_ATTEMPTS):
        try:
            conn.execute("PRAGMA journal_mode=WAL")
            return
        except sqlite3.OperationalError:
            if attempt == _WAL_ATTEMPTS - 1:
                raise
            time.sleep(0.02 * (attempt + 1))


def cached(path: Path, texts: Sequence[str], dim: int) -> dict[str, torch.Tensor]:
    """The cached embeddings of those of `texts` that have one. A cache that cannot be read is treated as empty."""
    found: dict[str, torch.Tensor] = {}
    if not path.exists():
        return found
    unique = list(dict.fromkeys(texts))
    try:
        with closing(_connect(path)) as conn:
            for i in range(0, len(unique), _BATCH):
                part = unique[i : i + _BATCH]
                rows = conn.execute(
                    f"SELECT text, vector FROM embedding WHERE text IN ({','.join('?' * len(part))})", part
                ).fetchall()
                for text, blob in rows:
                    vector = np.frombuffer(blob, dtype=np.float32)
                    if vector.shape == (dim,):  # a row of another width is not this backbone's: ignored
                        found[text] = torch.from_numpy(vector.copy())
    except sqlite3.Error as err:
        log.warning("text embedding cache %s unreadable (%s): embedding again; delete it to start a new one", path, err)
        return {}
    return found


def store(path: Path, texts: Sequence[str], embeddings: torch.Tensor) -> None:
    """Add these embeddings; a text already there keeps its first vector. A cache that cannot be written is skipped
    with a warning: it only saves time."""
    rows = [(t, e.numpy().astype(np.float32).tobytes()) for t, e in zip(texts, embeddings.float(), strict=True)]
    try:
        with closing(_connect(path)) as conn, conn:
            conn.executemany("INSERT OR IGNORE INTO embedding (text, vector) VALUES (?, ?)", rows)
    except sqlite3.Error as err:
        log.warning("text embedding cache %s not written (%s)", path, err)
