"""Evaluation: the paper's protocols, statistics, latent-space metrics, and the report beside the paper's numbers."""
