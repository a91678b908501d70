"""Ingest real recordings (MCAP / ROS 2 bags, CSV / Parquet tables, LeRobot v3 datasets) into per-robot datasets."""

from iail_data.ingest.contract import IngestContract, load_contract
from iail_data.ingest.errors import IngestError
from iail_data.ingest.pipeline import IngestOptions, ingest_lerobot, ingest_mcap, ingest_table
from iail_data.ingest.report import IngestReport

__all__ = [
    "IngestContract",
    "IngestError",
    "IngestOptions",
    "IngestReport",
    "ingest_lerobot",
    "ingest_mcap",
    "ingest_table",
    "load_contract",
]
