"""Running a world or loading a model does not import lerobot: its package imports torchvision, transformers and
datasets, about 20 s on these 2-core machines, and only reading or writing a dataset needs it."""

from __future__ import annotations

import subprocess
import sys

from iail_data import lerobot_io
from iail_data.annotation import store


def _modules_after(imports: str) -> set[str]:
    # A fresh interpreter: this test process has imported lerobot long before.
    code = f"{imports}\nimport sys\nprint('\\n'.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    return set(out.split())


def test_running_a_world_and_imitating_import_no_lerobot():
    imports = (
        "import cli.imitate\n"
        "from iail_data.sim import load_world\n"
        "from iail_models.imitation.from_registry import build_imitator\n"
        "from iail_models.imitation.team import imitate_scenario\n"
        "from iail_data.annotation import read_episode_labels\n"
        "load_world('team')"
    )
    modules = _modules_after(imports)
    assert "iail_models.imitation.team" in modules  # the imports did run
    assert not {m for m in modules if m == "lerobot" or m.startswith("lerobot.")}


def test_the_label_column_name_is_lerobots():
    assert store.LANGUAGE_PERSISTENT == lerobot_io.LANGUAGE_PERSISTENT
