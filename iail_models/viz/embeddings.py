"""The embedding view: every trajectory of every robot in the intention space, beside the label texts and "unknown"."""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
import torch

from iail_data.annotation.store import read_episode_labels
from iail_data.errors import IailError
from iail_data.trajectory import load_trajectories
from iail_models.bundle import IntentionBundle

APPLICATION_ID = "iail_embeddings"
METHODS = ("pca", "tsne")
# Class ids of the AnnotationContext: robots from 1 (in the order given), then the two kinds of anchor.
LABEL_CLASS = 100
UNKNOWN_CLASS = 101
_PALETTE = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
]


class EmbeddingViewError(IailError):
    """The embedding view cannot be built: no trajectories, an unknown projection method, a bad output path."""


@dataclass
class EmbeddingSet:
    """Unit vectors of trajectories and of label texts in one space, with what each trajectory is."""

    points: np.ndarray  # (N, D) trajectory embeddings
    robots: list[str]  # (N,) robot of each trajectory
    tasks: list[str]  # (N,) its most detailed label
    robot_names: list[str]  # distinct robots, in class-id order
    anchor_texts: list[str]  # every distinct label text
    anchors: np.ndarray  # (L, D) their embeddings
    unknown_text: str
    unknown: np.ndarray  # (D,)

    @property
    def is_unknown(self) -> np.ndarray:
        return np.array([t == self.unknown_text for t in self.tasks], dtype=bool)


@dataclass(frozen=True)
class EmbeddingViewSummary:
    path: Path | None
    method: str
    trajectories: int
    unknown_samples: int
    robots: list[str]
    anchors: int
    entities: list[str]
    metrics: dict[str, dict[str, float]]


def embed_datasets(bundle: IntentionBundle, roots: list[Path | str]) -> EmbeddingSet:
    """Encode every trajectory of every dataset with its robot's motion encoder, and every label text."""
    points, robots, tasks, texts = [], [], [], []
    names: list[str] = []
    for root in roots:
        robot = bundle.check_dataset(root)
        trajectories = load_trajectories(root, horizon=bundle.encoder(robot).config.horizon)
        with torch.no_grad():
            points.append(np.asarray(bundle.encode_motion(robot, trajectories.states, trajectories.actions)))
        robots += [robot] * len(trajectories)
        tasks += trajectories.tasks
        names += [robot] if robot not in names else []
        for labels in read_episode_labels(root).values():
            texts += [lb.text for lb in labels if lb.variant == 0]
    if not robots:
        raise EmbeddingViewError("no trajectories in the datasets given")
    anchor_texts = sorted({t for t in texts + tasks if t != bundle.unknown_text})
    with torch.no_grad():
        anchors = np.asarray(bundle.encode_text(anchor_texts)) if anchor_texts else np.zeros((0, points[0].shape[1]))
        unknown = np.asarray(bundle.unknown_encoding())
    return EmbeddingSet(
        np.concatenate(points).astype(np.float32),
        robots,
        tasks,
        names,
        anchor_texts,
        anchors.astype(np.float32),
        bundle.unknown_text,
        unknown.astype(np.float32),
    )


def project(vectors: np.ndarray, method: str = "pca", seed: int = 0) -> np.ndarray:
    """3-D coordinates of unit vectors: PCA (SVD of the centred vectors, signs fixed) or sklearn's cosine t-SNE."""
    if method not in METHODS:
        raise EmbeddingViewError(f"projection {method!r} is not one of {', '.join(METHODS)}")
    x = vectors.astype(np.float64)
    if method == "tsne":
        from sklearn.manifold import TSNE

        perplexity = min(30.0, max(1.0, (len(x) - 1) / 3.0))
        return (
            TSNE(
                n_components=3,
                perplexity=perplexity,
                metric="cosine",
                init="pca",
                random_state=seed,
                method="barnes_hut" if len(x) > 1000 else "exact",
            )
            .fit_transform(x)
            .astype(np.float32)
        )
    centred = x - x.mean(axis=0)
    # The top 3 right singular vectors from the D x D covariance: O(N D^2), no N x N matrix for 20,000 points.
    eigvals, eigvecs = np.linalg.eigh(centred.T @ centred)
    basis = eigvecs[:, ::-1][:, :3]
    basis *= np.sign(basis[np.abs(basis).argmax(axis=0), range(basis.shape[1])])  # deterministic signs
    coords = centred @ basis
    if coords.shape[1] < 3:
        coords = np.pad(coords, ((0, 0), (0, 3 - coords.shape[1])))
    return coords.astype(np.float32)


def latent_metrics(es: EmbeddingSet) -> dict[str, dict[str, float]]:
    """Per robot: cosine to its own label, to "unknown", and how often its label is the nearest text (top-1)."""
    index = {t: i for i, t in enumerate(es.anchor_texts)}
    unknown_mask = es.is_unknown
    robots = np.array(es.robots)
    out: dict[str, dict[str, float]] = {}
    sims = es.points @ es.anchors.T if len(es.anchors) else np.zeros((len(es.points), 0))
    to_unknown = es.points @ es.unknown
    for robot in es.robot_names:
        known = (robots == robot) & ~unknown_mask
        row: dict[str, float] = {
            "trajectories": float((robots == robot).sum()),
            "unknown samples": float(((robots == robot) & unknown_mask).sum()),
        }
        if known.any() and sims.shape[1]:
            own = np.array([index[t] for t, k in zip(es.tasks, known, strict=True) if k])
            row["cos to own label"] = float(sims[known, own].mean())
            row["top-1 label"] = float((sims[known].argmax(axis=1) == own).mean())
            row["cos to unknown (labelled)"] = float(to_unknown[known].mean())
        if ((robots == robot) & unknown_mask).any():
            row["cos to unknown (unknown samples)"] = float(to_unknown[(robots == robot) & unknown_mask].mean())
        out[robot] = row
    return out


def embedding_blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/embeddings", name="intention space"),
            rrb.TextDocumentView(origin="/metrics", name="latent metrics"),
            column_shares=[3, 1],
        ),
        collapse_panels=True,
    )


def log_embeddings(
    rec: rr.RecordingStream,
    es: EmbeddingSet,
    method: str = "pca",
    seed: int = 0,
    metrics: dict[str, dict[str, float]] | None = None,
) -> EmbeddingViewSummary:
    """Log the projected space: trajectories per robot, "unknown" samples apart, label and "unknown" anchors."""
    everything = np.concatenate([es.points, es.anchors, es.unknown[None, :]])
    coords = project(everything, method, seed)
    n, n_anchors = len(es.points), len(es.anchors)
    traj, anchor_xyz, unknown_xyz = coords[:n], coords[n : n + n_anchors], coords[n + n_anchors :]
    class_of = {robot: i + 1 for i, robot in enumerate(es.robot_names)}
    descriptions = [
        rr.ClassDescription(info=rr.AnnotationInfo(id=cid, label=robot, color=_PALETTE[(cid - 1) % 10]))
        for robot, cid in class_of.items()
    ]
    descriptions += [
        rr.ClassDescription(info=rr.AnnotationInfo(id=LABEL_CLASS, label="label text", color=(20, 20, 20))),
        rr.ClassDescription(info=rr.AnnotationInfo(id=UNKNOWN_CLASS, label="unknown", color=(160, 160, 160))),
    ]
    rec.log("embeddings", rr.AnnotationContext(descriptions), static=True)
    robots = np.array(es.robots)
    unknown_mask = es.is_unknown
    tasks = np.array(es.tasks, dtype=object)
    entities = []
    for robot in es.robot_names:
        mine = robots == robot
        # Coloured by robot (class id) in both; "unknown" samples apart under their own entity, without a label.
        for name, mask in (
            (f"embeddings/trajectories/{robot}", mine & ~unknown_mask),
            (f"embeddings/unknown_samples/{robot}", mine & unknown_mask),
        ):
            if not mask.any():
                continue
            labelled = "unknown_samples" not in name
            rec.log(
                name,
                rr.Points3D(
                    traj[mask],
                    class_ids=np.full(int(mask.sum()), class_of[robot]),
                    radii=0.01,
                    labels=list(tasks[mask]) if labelled else None,
                    show_labels=False,
                ),
                static=True,
            )
            entities.append(name)
    if n_anchors:
        rec.log(
            "embeddings/anchors/labels",
            rr.Points3D(
                anchor_xyz,
                class_ids=np.full(n_anchors, LABEL_CLASS),
                labels=es.anchor_texts,
                radii=0.03,
                show_labels=True,
            ),
            static=True,
        )
        entities.append("embeddings/anchors/labels")
    rec.log(
        "embeddings/anchors/unknown",
        rr.Points3D(unknown_xyz, class_ids=[UNKNOWN_CLASS], labels=[es.unknown_text], radii=0.05, show_labels=True),
        static=True,
    )
    metrics = metrics if metrics is not None else latent_metrics(es)
    rec.log(
        "metrics",
        rr.TextDocument(_metrics_markdown(es, metrics, method), media_type=rr.MediaType.MARKDOWN),
        static=True,
    )
    entities += ["embeddings/anchors/unknown", "metrics", "embeddings"]
    return EmbeddingViewSummary(
        None, method, n, int(unknown_mask.sum()), list(es.robot_names), n_anchors, entities, metrics
    )


def save_embedding_view(es: EmbeddingSet, out: Path | str, method: str = "pca", seed: int = 0) -> EmbeddingViewSummary:
    """Write the recording with its blueprint to `out` (.rrd), atomically."""
    out = Path(out)
    if out.suffix != ".rrd":
        raise EmbeddingViewError(f"{out}: a recording file must end in .rrd")
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=".rrd", dir=out.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"{out.resolve()}")
        rec.save(tmp, default_blueprint=embedding_blueprint())
        summary = log_embeddings(rec, es, method, seed)
        rec.flush()
        rec.disconnect()
        tmp.rename(out)
    finally:
        tmp.unlink(missing_ok=True)
    return EmbeddingViewSummary(out, *list(summary.__dict__.values())[1:])


def show_embedding_view(es: EmbeddingSet, method: str = "pca", seed: int = 0, serve: bool = False):
    """Spawn a native viewer, or serve over gRPC with a web viewer (the caller keeps the stream alive)."""
    rec = rr.RecordingStream(APPLICATION_ID)
    if serve:
        url = rec.serve_grpc(default_blueprint=embedding_blueprint())
        rr.serve_web_viewer(open_browser=False, connect_to=url)
    else:
        rec.spawn(default_blueprint=embedding_blueprint())
    return rec, log_embeddings(rec, es, method, seed)


def _metrics_markdown(es: EmbeddingSet, metrics: dict[str, dict[str, float]], method: str) -> str:
    columns = sorted({k for row in metrics.values() for k in row})
    lines = [
        f"## Intention space ({method.upper()}, {len(es.points)} trajectories, {len(es.anchor_texts)} label texts)",
        "",
        "| robot | " + " | ".join(columns) + " |",
        "|---" * (len(columns) + 1) + "|",
    ]
    for robot, row in metrics.items():
        cells = [
            f"{row[c]:.0f}" if c in ("trajectories", "unknown samples") else f"{row[c]:.3f}" if c in row else "-"
            for c in columns
        ]
        lines.append(f"| {robot} | " + " | ".join(cells) + " |")
    lines += ["", f'"{es.unknown_text}" is the grey anchor; unknown samples are under `unknown_samples/`.']
    return "\n".join(lines)
