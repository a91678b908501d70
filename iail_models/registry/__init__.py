"""The model registry: MLflow's tracking store and model registry (SQLite by default), with IAIL's lineage."""
