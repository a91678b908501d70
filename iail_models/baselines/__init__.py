"""The paper's two baselines, built from the same encoder/decoder architectures as IAIL: density- and description-based."""
