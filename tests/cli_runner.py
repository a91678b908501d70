"""Run the real `iail` app in-process, the way a user's shell would, and capture what it prints."""

from __future__ import annotations

from typer.testing import CliRunner

from cli.app import app


def run_iail(*args: str, input: str | None = None):
    """Invoke `iail ARGS...`; returns click's Result (exit_code, stdout, stderr)."""
    return CliRunner().invoke(app, [str(a) for a in args], input=input, catch_exceptions=False)
