"""The ingest's user-facing error: one line naming the file, topic, field or time that is wrong."""

from __future__ import annotations

from iail_data.errors import IailError


class IngestError(IailError):
    """A recording, table, dataset or contract cannot be ingested as given."""
