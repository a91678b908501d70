"""Rerun views: one recording per question (an episode with its labels, ...), each with its own blueprint."""
