"""MCAP ingest speed on the real flight file: decode + align messages/s, and whole-ingest frames/s vs the writer."""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

from iail_data.dataset_writer import write_episodes
from iail_data.ingest.alignment import NS, align_streams
from iail_data.ingest.contract import load_contract
from iail_data.ingest.mcap_source import read_mcap
from iail_data.ingest.pipeline import IngestOptions, _wanted_topics, ingest_mcap, mcap_episodes, mcap_streams
from iail_data.paths import PROJECT_ROOT

FLIGHT = "cub_stabilize_2025_11_13.mcap"
REPEATS = 5
DECODE = "decode + align (read, stamps, align, decode chosen messages)"
WRITER = "plain dataset writer, same frames"
INGEST = "whole ingest (decode + align + write)"


def _flight() -> Path:
    shared = Path(os.environ.get("IAIL_SHARED_DIR", PROJECT_ROOT.parent / "shared"))
    path = shared / "data" / "mcap" / FLIGHT
    if not path.is_file():
        raise SystemExit(f"the real flight recording is missing: {path} (set IAIL_SHARED_DIR)")
    return path


def _timed(fn, *args):
    wall, cpu = time.perf_counter(), time.process_time()
    result = fn(*args)
    return result, time.perf_counter() - wall, time.process_time() - cpu


def _stamps_and_align(contract, spec, contents):
    streams = mcap_streams(contract, contents)
    return align_streams(list(streams.values()), spec.fps, int(contract.alignment.max_gap_s * NS))


def main() -> None:
    flight = _flight()
    contract, spec = load_contract(PROJECT_ROOT / "datasets" / "contracts" / "cub1.yaml")
    scratch = Path(tempfile.mkdtemp(prefix="bench_ingest."))
    best: dict[str, tuple[float, float]] = {}

    def keep(name: str, wall: float, cpu: float) -> None:
        if name not in best or wall < best[name][0]:
            best[name] = (wall, cpu)

    try:
        messages = frames = 0
        for r in range(REPEATS):  # interleaved, so that load from other processes hits every measurement alike
            contents, w, c = _timed(read_mcap, flight, _wanted_topics(contract))
            keep("read", w, c)
            messages = sum(tm.count for tm in contents.topics.values())
            _, w, c = _timed(_stamps_and_align, contract, spec, contents)
            keep("stamps + align", w, c)
            (_, episodes), w, c = _timed(mcap_episodes, contract, spec, flight, False, [])
            keep(DECODE, w, c)
            frames = sum(ep.length for ep in episodes)
            _, w, c = _timed(write_episodes, spec, episodes, scratch / f"writer{r}")
            keep(WRITER, w, c)
            _, w, c = _timed(ingest_mcap, contract, spec, [flight], IngestOptions(out=scratch / f"ingest{r}"))
            keep(INGEST, w, c)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)

    print(
        f"real flight file {flight.name}: {messages} messages -> {frames} frames at {spec.fps} fps "
        f"(best of {REPEATS}, wall / CPU seconds)"
    )
    for name, (w, c) in best.items():
        print(f"  {name:62s} {w:7.3f} s wall {c:7.3f} s CPU")
    dec_w, dec_c = best[DECODE]
    print(
        f"decode + align: {messages / dec_w:,.0f} messages/s wall, {messages / dec_c:,.0f} messages/s CPU "
        f"(goal >= 30,000)"
    )
    ing_w, ing_c = best[INGEST]
    wr_w, wr_c = best[WRITER]
    print(
        f"whole ingest {frames / ing_w:,.0f} frames/s vs plain writer {frames / wr_w:,.0f} frames/s: "
        f"ratio {wr_w / ing_w:.2f} wall, {wr_c / ing_c:.2f} CPU (goal >= 0.8)"
    )
    # The ceiling any ingest built on mcap's reader has here: reading the file alone, before any decoding, at
    # ~10.7 messages per 10 fps frame, against writing the frames.
    read_c = best["read"][1]
    print(
        f"ceiling with mcap's reader: writer / (writer + read alone) = {wr_c / (wr_c + read_c):.2f} CPU "
        f"({messages / frames:.1f} messages read per frame written)"
    )


if __name__ == "__main__":
    main()
