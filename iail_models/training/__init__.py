"""Training loops for the generators and the intention space, with checkpoints, resume and DDP."""
