"""The message decoders an ingest uses: mcap's ROS 2 (CDR) and protobuf factories plus a JSON one mcap lacks."""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

from mcap.decoder import DecoderFactory
from mcap.records import Schema
from mcap.well_known import MessageEncoding
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory


class JsonDecoderFactory(DecoderFactory):
    """`json` channels decode to plain dicts (the mcap package ships writers' schemas for JSON, but no decoder)."""

    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Callable[[bytes], Any] | None:
        if message_encoding != MessageEncoding.JSON:
            return None
        return json.loads


def default_decoder_factories() -> list[DecoderFactory]:
    return [Ros2DecoderFactory(), ProtobufDecoderFactory(), JsonDecoderFactory()]


def find_decoder(
    factories: list[DecoderFactory], message_encoding: str, schema: Schema | None
) -> tuple[Callable[[bytes], Any] | None, str]:
    """The first factory's decoder for a channel, or None and why not (a schema that fails to parse counts)."""
    for factory in factories:
        try:
            decoder = factory.decoder_for(message_encoding, schema)
        except Exception as exc:  # noqa: BLE001 - a third-party parser failing on a user's schema is a bad schema
            return (
                None,
                f"its schema does not parse ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})",
            )
        if decoder is not None:
            return decoder, ""
    schema_enc = schema.encoding if schema is not None else "no schema"
    return None, f"no decoder for message encoding {message_encoding!r} with {schema_enc!r}"
