"""IAIL models: per-robot generators and motion encoders, the shared annotation encoder, training and the registry."""
