"""The one error type a user can cause: the CLI prints its message as one line and exits with its code."""

from __future__ import annotations


class IailError(Exception):
    """A problem with the user's input or environment, worded for the user; never a bug in our code."""

    exit_code: int = 2
