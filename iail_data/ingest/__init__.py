"""Ingest real recordings (MCAP / ROS 2 bags, CSV / Parquet tables, LeRobot v3 datasets) into per-robot datasets."""
