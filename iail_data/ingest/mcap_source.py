"""Reading an MCAP file for an ingest: the named topics' raw messages, their sample times, and decoding on demand."""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.decoder import DecoderFactory
from mcap.reader import make_reader
from mcap.records import Channel, Schema

from iail_data.ingest.decoders import default_decoder_factories, find_decoder
from iail_data.ingest.errors import IngestError
from iail_data.ingest.field_path import FieldPath, FieldPathError, parse_field_path


@dataclass
class TopicMessages:
    """One topic's messages in log-time order, kept as bytes until a tick needs them."""

    path: Path
    topic: str
    type_name: str
    message_encoding: str
    schema: Schema | None
    decoder: Callable[[bytes], Any]
    log_times: np.ndarray
    data: list[bytes]
    _decoded: dict[int, Any] = field(default_factory=dict, repr=False)

    @property
    def count(self) -> int:
        return len(self.data)

    def decoded(self, i: int) -> Any:
        msg = self._decoded.get(i)
        if msg is None:
            try:
                msg = self.decoder(self.data[i])
            except Exception as exc:  # noqa: BLE001 - any decoder failure on user bytes is a corrupt message
                raise IngestError(
                    f"{self.path}: topic {self.topic}: message at log time {self.log_times[i]} ns does not decode "
                    f"({type(exc).__name__})"
                ) from None
            self._decoded[i] = msg
        return msg

    def rate_hz(self) -> float:
        if self.count < 2:
            return 0.0
        return (self.count - 1) / ((int(self.log_times[-1]) - int(self.log_times[0])) / 1e9)


@dataclass
class McapContents:
    path: Path
    topics: dict[str, TopicMessages]
    channels: dict[str, tuple[str, int]]  # every topic in the file: (type name, message count)
    warnings: list[str]


def normalise_type(name: str) -> str:
    """`geometry_msgs/msg/PoseStamped` and `geometry_msgs/PoseStamped` name the same ROS 2 type."""
    return name.replace("/msg/", "/")


def read_mcap(
    path: Path | str,
    wanted: dict[str, str | None],
    factories: list[DecoderFactory] | None = None,
) -> McapContents:
    """Raw messages of the wanted topics (topic -> expected type, or None for any type).

    Every wanted topic must exist and be decodable; other channels are not decoded, only checked so that an
    undecodable one can be reported as skipped.
    """
    path = Path(path)
    factories = factories if factories is not None else default_decoder_factories()
    if not path.is_file():
        raise IngestError(f"{path}: no such MCAP file")
    warnings: list[str] = []
    times: dict[int, list[int]] = {}
    datas: dict[int, list[bytes]] = {}
    try:
        with path.open("rb") as fh:
            reader = make_reader(fh, validate_crcs=True)  # a flipped bit in a chunk is an error, not a value
            summary = reader.get_summary()
            if summary is None:
                raise IngestError(f"{path}: no summary section (truncated or not finished by its writer)")
            channels: dict[int, Channel] = dict(summary.channels)
            schemas: dict[int, Schema] = dict(summary.schemas)
            by_topic = {ch.topic: ch for ch in channels.values()}
            counts = summary.statistics.channel_message_counts if summary.statistics else {}
            missing = [t for t in wanted if t not in by_topic]
            if missing:
                have = ", ".join(sorted(by_topic)) or "none"
                raise IngestError(
                    f"{path}: topic {missing[0]} named by the contract is not in the file (topics: {have})"
                )
            decoders: dict[str, Callable[[bytes], Any]] = {}
            for topic, ch in sorted(by_topic.items()):
                schema = schemas.get(ch.schema_id)
                decoder, why = find_decoder(factories, ch.message_encoding, schema)
                if topic in wanted:
                    if decoder is None:
                        raise IngestError(
                            f"{path}: topic {topic} is needed by the contract but cannot be decoded: {why}"
                        )
                    expected = wanted[topic]
                    have_type = schema.name if schema is not None else ""
                    if expected is not None and normalise_type(have_type) != normalise_type(expected):
                        raise IngestError(
                            f"{path}: topic {topic} has type {have_type!r}, the contract says {expected!r}"
                        )
                    decoders[topic] = decoder
                elif decoder is None:
                    warnings.append(f"{path.name}: skipping topic {topic}, not needed and {why}")
            ids = [by_topic[t].id for t in wanted]
            for cid in ids:
                times[cid] = []
                datas[cid] = []
            # File order is cheaper than mcap's log-time merge; each topic is sorted by log time below.
            for _, channel, message in reader.iter_messages(topics=list(wanted), log_time_order=False):
                times[channel.id].append(message.log_time)
                datas[channel.id].append(message.data)
    except IngestError:
        raise
    except Exception as exc:  # noqa: BLE001 - mcap raises many types (McapError, struct.error, OverflowError...)
        detail = str(exc).splitlines()[0] if str(exc) else ""
        raise IngestError(f"{path}: not a readable MCAP file ({type(exc).__name__}: {detail[:120]})") from None

    topics: dict[str, TopicMessages] = {}
    for topic in wanted:
        ch = by_topic[topic]
        lt = np.asarray(times[ch.id], dtype=np.int64)
        data = datas[ch.id]
        if counts and ch.id in counts and counts[ch.id] != len(data):
            raise IngestError(
                f"{path}: topic {topic}: read {len(data)} messages, the summary lists {counts[ch.id]} (corrupt file)"
            )
        if lt.size > 1 and np.any(lt[1:] < lt[:-1]):
            order = np.argsort(lt, kind="stable")
            lt = lt[order]
            data = [data[i] for i in order]
        if lt.size == 0:
            raise IngestError(f"{path}: topic {topic} named by the contract has no messages")
        schema = schemas.get(ch.schema_id)
        topics[topic] = TopicMessages(
            path=path,
            topic=topic,
            type_name=schema.name if schema is not None else "",
            message_encoding=ch.message_encoding,
            schema=schema,
            decoder=decoders[topic],
            log_times=lt,
            data=data,
        )
    channel_table = {
        ch.topic: (schemas[ch.schema_id].name if ch.schema_id in schemas else "", int(counts.get(ch.id, 0)))
        for ch in channels.values()
    }
    return McapContents(path=path, topics=topics, channels=channel_table, warnings=warnings)


# -- header stamps -----------------------------------------------------------------------------------------------------

_FIRST_FIELD = re.compile(r"^\s*([A-Za-z0-9_/]+)\s+([A-Za-z0-9_]+)")


def _cdr_header_first(tm: TopicMessages, stamp_field: str) -> bool:
    """True when a ROS 2 message starts with `std_msgs/Header header`, so its stamp sits at bytes 4..12."""
    if (
        tm.message_encoding != "cdr"
        or tm.schema is None
        or tm.schema.encoding != "ros2msg"
        or stamp_field != "header.stamp"
    ):
        return False
    for line in tm.schema.data.decode(errors="replace").splitlines():
        stripped = line.split("#", 1)[0].strip()
        if not stripped:
            continue
        m = _FIRST_FIELD.match(stripped)
        return bool(m) and m.group(1) in ("Header", "std_msgs/Header", "std_msgs/msg/Header") and m.group(2) == "header"
    return False


def header_stamps(tm: TopicMessages, stamp_field: str = "header.stamp") -> np.ndarray:
    """Each message's header stamp in ns.

    ROS 2 CDR messages that begin with a Header are read straight from bytes 4..12 (int32 sec, uint32 nanosec after
    the 4-byte encapsulation header) for all messages at once: decoding every message with mcap_ros2 only for its
    stamp costs ~30 us each, which alone would keep a 100 Hz mocap stream below the 30,000 messages/s goal. The
    values are the same as the decoder's (a test checks them against it). Other encodings decode each message.
    """
    if _cdr_header_first(tm, stamp_field) and tm.count and all(len(d) >= 12 for d in tm.data):
        heads = np.frombuffer(b"".join([d[:12] for d in tm.data]), dtype=np.uint8).reshape(-1, 12)
        kinds = set(map(bytes, np.unique(heads[:, :2], axis=0)))
        if kinds in ({b"\x00\x01"}, {b"\x00\x00"}):  # plain CDR, little / big endian; anything else decodes
            order = "<" if kinds == {b"\x00\x01"} else ">"
            sec = heads[:, 4:8].copy().view(f"{order}i4").reshape(-1).astype(np.int64)
            nsec = heads[:, 8:12].copy().view(f"{order}u4").reshape(-1).astype(np.int64)
            return sec * 1_000_000_000 + nsec
    path = parse_field_path(stamp_field)
    out = np.empty(tm.count, dtype=np.int64)
    for i in range(tm.count):
        out[i] = _stamp_ns(tm, path, i)
    return out


def _stamp_ns(tm: TopicMessages, path: FieldPath, i: int) -> int:
    try:
        stamp = path.resolve(tm.decoded(i))
    except FieldPathError as exc:
        raise IngestError(f"{tm.path}: topic {tm.topic}: time_base header: {exc}") from None
    get = stamp.get if isinstance(stamp, dict) else lambda k: getattr(stamp, k, None)
    sec, nsec = get("sec"), get("nanosec")
    if sec is None:  # protobuf Timestamp / JSON written like one
        sec, nsec = get("seconds"), get("nanos")
    if sec is None or nsec is None:
        raise IngestError(f"{tm.path}: topic {tm.topic}: field '{path.text}' has no sec/nanosec (or seconds/nanos)")
    return int(sec) * 1_000_000_000 + int(nsec)


# -- values ------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ScaledField:
    name: str
    path: FieldPath
    scale: float
    offset: float


def field_values(tm: TopicMessages, indices: np.ndarray, fields: Iterable[ScaledField]) -> np.ndarray:
    """(len(indices), n_fields) float64: each field resolved in the message at each index, scaled and checked."""
    fields = list(fields)
    unique, inverse = np.unique(indices, return_inverse=True)
    getters = [f.path.number_getter() for f in fields]
    rows: list[list[float]] = []
    for i in unique.tolist():
        msg = tm.decoded(i)
        try:
            rows.append([get(msg) for get in getters])
        except FieldPathError as exc:
            raise IngestError(
                f"{tm.path}: topic {tm.topic} ({tm.type_name}): {exc} at log time {tm.log_times[i]} ns"
            ) from None
    out = np.array(rows, dtype=np.float64).reshape(unique.size, len(fields))
    out = out * np.array([f.scale for f in fields]) + np.array([f.offset for f in fields])
    bad = ~np.isfinite(out)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise IngestError(
            f"{tm.path}: topic {tm.topic}: field '{fields[col].path.text}' is {out[row, col]} "
            f"at log time {tm.log_times[unique[row]]} ns"
        )
    return out[inverse.reshape(-1)]
