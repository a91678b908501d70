"""The dataset card pushed with a dataset: lerobot's card, with the robot spec, label levels and provenance added."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from lerobot.datasets.utils import create_lerobot_dataset_card

from iail_data.annotation.store import annotation_set_version, list_annotation_sets, read_episode_labels
from iail_data.episode_metadata import read_episode_metadata
from iail_data.lerobot_io import LeRobotDatasetMetadata
from iail_data.robot_spec import ACTION_KEY, CONTEXT_KEY, STATE_KEY, RobotSpec, RobotSpecError, get_robot_spec


def dataset_card_text(
    root: Path, repo_id: str, meta: LeRobotDatasetMetadata, license: str | None = "apache-2.0"
) -> str:
    """README.md for the hub: lerobot's own card (metadata header, info.json) with our description as its body."""
    robot = meta.robot_type or "unknown"
    card = create_lerobot_dataset_card(
        tags=["iail", "trajectories", robot],
        dataset_info=meta.info,
        license=license,
        repo_id=repo_id,
        dataset_description=describe_dataset(root, meta),
    )
    return str(card)


def describe_dataset(root: Path, meta: LeRobotDatasetMetadata) -> str:
    """Markdown: the robot and its vectors, the episodes, the label levels with their provenance, the label set."""
    parts = [_robot_section(meta), _labels_section(root), _metadata_section(root)]
    return "\n\n".join(p for p in parts if p)


def _robot_section(meta: LeRobotDatasetMetadata) -> str:
    robot = meta.robot_type or "unknown"
    spec = _known_spec(robot)
    lines = [
        f"An IAIL trajectory dataset (one episode = one trajectory) of the robot **{robot}**"
        + (f", a {spec.embodiment.replace('_', ' ')}" if spec else "")
        + "."
    ]
    if spec and spec.description.strip():
        lines += ["", spec.description.strip()]
    lines += [
        "",
        f"- **Episodes:** {meta.total_episodes}, **frames:** {meta.total_frames}, **tasks:** {meta.total_tasks}, "
        f"**fps:** {meta.fps}" + (f", **model horizon:** {spec.horizon} steps" if spec else ""),
    ]
    if spec and spec.world:
        lines.append(f"- **World:** {spec.world}")
    for key, what in ((STATE_KEY, "State"), (CONTEXT_KEY, "Context"), (ACTION_KEY, "Action")):
        ft = meta.features.get(key)
        if ft is None:
            continue
        names = ft.get("names") or []
        shown = ", ".join(f"`{n}`" for n in names[:12]) + (f" ... ({len(names)} in all)" if len(names) > 12 else "")
        lines.append(f"- **{what}** (`{key}`, {tuple(ft['shape'])[0]} values): {shown or 'unnamed'}")
    if spec and spec.context:
        lines.append(
            "- **Context blocks:** "
            + "; ".join(f"`{c.name}` ({c.size}){': ' + c.description if c.description else ''}" for c in spec.context)
        )
    return "### Robot\n\n" + "\n".join(lines)


def _labels_section(root: Path) -> str:
    labels = read_episode_labels(root)
    version = annotation_set_version(root)
    sets = list_annotation_sets(root)
    all_labels = [lb for lbs in labels.values() for lb in lbs]
    levels = Counter(lb.level for lb in all_labels)
    sources = Counter(lb.source for lb in all_labels)
    annotators = sorted({lb.annotator for lb in all_labels if lb.annotator})
    lines = [
        f"- **Annotation set:** {version or 'none (the episode tasks are the only labels)'}",
        f"- **Labelled episodes:** {sum(1 for lbs in labels.values() if lbs)} of {len(labels)}, "
        f"{len(all_labels)} labels",
        "- **Label levels** (0 = most detailed, the LeRobot task; higher = more concise): "
        + (", ".join(f"level {lv}: {n}" for lv, n in sorted(levels.items())) or "none"),
        "- **Provenance (label sources):** " + (", ".join(f"{s}: {n}" for s, n in sorted(sources.items())) or "none"),
    ]
    if annotators:
        lines.append("- **Annotators:** " + ", ".join(annotators))
    if sets:
        lines += ["", "| version | created | episodes | labels | sources | note |", "|---|---|---|---|---|---|"]
        for s in sets:
            src = ", ".join(f"{k} {v}" for k, v in sorted(s.sources.items()))
            mark = " (current)" if s.version == version else ""
            lines.append(f"| {s.version}{mark} | {s.created_at} | {s.episodes} | {s.labels} | {src} | {s.note} |")
    example = next((lbs for _, lbs in sorted(labels.items()) if lbs), None)
    if example:
        lines += ["", "Labels of the first labelled episode:", ""]
        lines += [f"- level {lb.level} ({lb.source}): {lb.text}" for lb in example]
    lines += [
        "",
        "Labels live in LeRobot's `language_persistent` column when an annotation set is present; each "
        "label's level, source, annotator and time are in `meta/iail/annotations/`.",
    ]
    return "### Labels\n\n" + "\n".join(lines)


def _metadata_section(root: Path) -> str:
    records = read_episode_metadata(root)
    if not records:
        return ""
    keys = Counter(k for r in records for k in r if k != "episode_index")
    listed = ", ".join(f"`{k}` ({n})" for k, n in sorted(keys.items())) or "none"
    return (
        f"### Episode metadata\n\n`meta/iail/episodes.jsonl` holds one record per episode ({len(records)}); "
        f"fields and how many episodes have them: {listed}."
    )


def _known_spec(robot: str) -> RobotSpec | None:
    try:
        return get_robot_spec(robot)
    except RobotSpecError:
        return None
