"""The paper's two baselines on IAIL's own encoder/decoder architectures: density-based and description-based."""
