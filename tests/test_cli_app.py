"""The `iail` entry point: groups for the flow's stages, the data home and the versions in use."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib.metadata import version

from tests.cli_runner import run_iail


def test_help_lists_the_groups_that_have_commands():
    result = run_iail("--help")
    assert result.exit_code == 0
    for group in ("robots", "dataset", "info"):
        assert group in result.stdout


def test_info_prints_data_home_and_versions(isolated_home):
    result = run_iail("info", "--json")
    assert result.exit_code == 0
    info = json.loads(result.stdout)
    assert info["iail_home"] == str(isolated_home)
    assert info["versions"]["lerobot"] == version("lerobot") == "0.6.1"
    assert info["versions"]["torch"] == version("torch")
    assert info["versions"]["rerun-sdk"].startswith("0.33")
    assert info["versions"]["mlflow-skinny"] == version("mlflow-skinny")


def test_version_flag_and_console_script(isolated_home):
    # The installed console script, the way a user runs it.
    iail = subprocess.run([sys.executable, "-m", "cli.app", "--version"], capture_output=True, text=True, check=True)
    assert str(isolated_home) in iail.stdout and "lerobot" in iail.stdout


def test_default_home_is_under_the_user_cache(monkeypatch, tmp_path):
    from iail_data.paths import iail_home

    monkeypatch.delenv("IAIL_HOME")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert iail_home() == tmp_path / "cache" / "iail"
