"""Export a registered version as a folder ready for a model hub (weights, config, model card) and import one back."""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path
from typing import Any

from iail_models.bundle import BUNDLE_KIND, IntentionBundle
from iail_models.generator import GENERATOR_KIND, Generator
from iail_models.model_files import CONFIG_FILE, WEIGHTS_FILE, model_kind
from iail_models.registry.lineage import LINEAGE_FILE
from iail_models.registry.models import ModelRegistry, VersionInfo, replace_folder, stage_folder
from iail_models.registry.refs import INTENTION_MODEL, generator_model_name
from iail_models.registry.store import RegistryError
from iail_models.registry.tracking import MlflowTracker

CARD_FILE = "README.md"
IMPORT_EXPERIMENT = "iail-imports"


def model_card(info: VersionInfo, config: dict[str, Any], lineage: dict[str, Any]) -> str:
    """A Hugging Face style model card: YAML front matter, then what it is, what it was trained on, its metrics."""
    kind = config.get("kind")
    robots = config.get("robots") or [config.get("generator", {}).get("robot")]
    datasets = lineage.get("datasets", [])
    front = [
        "---",
        "library_name: iail",
        "tags:",
        "- robotics",
        "- imitation-learning",
        f"- {kind}",
        *[f"- robot:{r}" for r in robots if r],
        "datasets:",
        *[f"- {d['repo_id']}" for d in datasets],
        "---",
    ]
    body = [
        f"# {info.name} version {info.version}",
        "",
        "An IAIL intention-space bundle (motion encoders of every robot, annotation encoder projection, the"
        ' "unknown" text and thresholds).'
        if kind == BUNDLE_KIND
        else f"An IAIL state-conditioned VAE motion generator for robot `{robots[0]}`.",
        "",
        "Weights are in `model.safetensors`; `config.json` describes them; nothing in this folder is code.",
        "",
        "## Training data",
        "",
        *[
            f"- `{d['repo_id']}` ({d.get('role', 'expert')}, robot `{d.get('robot')}`, {d.get('episodes')} episodes,"
            f" sha256 `{d['content_sha256'][:16]}`, annotation set `{d.get('annotation_set_version')}`)"
            for d in datasets
        ],
        "",
        f"Seed {lineage.get('seed')}; code {lineage.get('code', {}).get('git_commit')}.",
        "",
        "## Metrics",
        "",
        *[f"- {k}: {v:.4g}" for k, v in sorted(info.metrics.items()) if k.startswith("final.")],
        "",
    ]
    return "\n".join(front + body)


def export_model(registry: ModelRegistry, ref: str, out: Path) -> Path:
    """Write the version's files plus a model card into `out` (atomically; an existing folder is refused)."""
    out = Path(out)
    if out.exists():
        raise RegistryError(f"{out}: already exists, choose a new folder to export into")
    info = registry.version_info(ref)
    source = registry.local_folder(info.ref)
    staged = stage_folder(out.parent, out.name)
    for name in (WEIGHTS_FILE, CONFIG_FILE, LINEAGE_FILE):
        if (source / name).exists():
            shutil.copy2(source / name, staged / name)
    config = json.loads((staged / CONFIG_FILE).read_text())
    lineage = json.loads((staged / LINEAGE_FILE).read_text()) if (staged / LINEAGE_FILE).exists() else {}
    config["registry"] = {"name": info.name, "version": info.version, "run_id": info.run_id}
    (staged / CONFIG_FILE).write_text(json.dumps(config, indent=2, sort_keys=True))
    (staged / CARD_FILE).write_text(model_card(info, config, lineage))
    return replace_folder(staged, out)


def import_model(
    registry: ModelRegistry, folder: Path, name: str | None = None, aliases: list[str] | None = None
) -> VersionInfo:
    """Register an exported (or hub-downloaded) folder as a new version, after checking that it loads."""
    folder = Path(folder)
    kind = model_kind(folder)
    if kind == GENERATOR_KIND:
        model = Generator.load(folder)
        default_name = generator_model_name(model.config.robot)
    elif kind == BUNDLE_KIND:
        IntentionBundle.load(folder)
        default_name = INTENTION_MODEL
    else:
        raise RegistryError(f"{folder / CONFIG_FILE}: field 'kind' is {kind!r}, not an IAIL generator or bundle")
    name = name or default_name
    tracker = MlflowTracker(registry.registry, IMPORT_EXPERIMENT, run_name=f"import-{name}")
    tracker.log_params({"imported_from": str(folder.resolve()), "kind": kind})
    tracker.finish()
    lineage = json.loads((folder / LINEAGE_FILE).read_text()) if (folder / LINEAGE_FILE).exists() else {}
    datasets = ",".join(f"{d['repo_id']}@{d['content_sha256'][:12]}" for d in lineage.get("datasets", []))
    tags = {"iail.kind": "generator" if kind == GENERATOR_KIND else "intention", "iail.imported_from": str(folder)}
    if datasets:
        tags["iail.datasets"] = datasets[:4900]
    files = Path(tempfile.mkdtemp(prefix="iail-import-"))  # a copy to log from; removed once logged
    try:
        for name_ in (WEIGHTS_FILE, CONFIG_FILE, LINEAGE_FILE):
            if (folder / name_).exists():
                shutil.copy2(folder / name_, files / name_)
        return registry.register(name, files, tracker.run_id, tags=tags, aliases=aliases)
    finally:
        shutil.rmtree(files, ignore_errors=True)
