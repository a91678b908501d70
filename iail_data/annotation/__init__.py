"""Language labels for trajectory datasets: vocabulary, label generation, parsing, rules, storage, review, unknowns."""

from iail_data.annotation.store import (
    AnnotationError,
    AnnotationSetInfo,
    Label,
    annotation_set_version,
    list_annotation_sets,
    read_episode_labels,
    write_annotation_set,
)

__all__ = [
    "AnnotationError",
    "AnnotationSetInfo",
    "Label",
    "annotation_set_version",
    "list_annotation_sets",
    "read_episode_labels",
    "write_annotation_set",
]
