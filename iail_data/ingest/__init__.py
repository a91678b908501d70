"""Ingest real recordings (MCAP / ROS 2 bags, CSV / Parquet tables, LeRobot v3 datasets) into per-robot datasets.

The entry points are `iail_data.ingest.pipeline.ingest_mcap / ingest_table / ingest_lerobot` with a contract from
`iail_data.ingest.contract.load_contract`. Nothing is imported here, so that the light modules (alignment, field
paths, segmentation) load without lerobot.
"""
