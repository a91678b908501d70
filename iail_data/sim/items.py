"""The item catalogue as the simulated world sees it: instances, classes, attributes and a 6-d appearance each."""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import yaml

from iail_data.errors import IailError
from iail_data.intent import ItemRef
from iail_data.paths import descriptions_dir

APPEARANCE_DIM = 6
ATTRIBUTE_KEYS = ("colour", "material", "shape")

# What a camera sees of a colour name (RGB in [0, 1]); materials and shapes map to a gloss and an elongation cue.
_COLOUR_RGB = {
    "natural": (0.76, 0.6, 0.42),
    "red": (0.85, 0.1, 0.1),
    "blue": (0.1, 0.2, 0.85),
    "white": (0.95, 0.95, 0.95),
    "clear": (0.8, 0.85, 0.9),
    "yellow": (0.95, 0.85, 0.1),
    "black": (0.08, 0.08, 0.08),
    "silver": (0.7, 0.7, 0.72),
    "green": (0.1, 0.7, 0.2),
}
_MATERIAL_GLOSS = {
    "wood": 0.1,
    "paper": 0.05,
    "plastic": 0.5,
    "ceramic": 0.7,
    "glass": 0.95,
    "metal": 0.85,
    "cloth": 0.15,
}
_SHAPE_ELONGATION = {
    "cube": 0.0,
    "cylinder": 0.4,
    "cuboid": 0.6,
    "tapered": 0.35,
    "mug": 0.25,
    "pistol": 0.9,
    "roll": 0.1,
    "can": 0.45,
    "spray can": 0.75,
    "bottle": 0.8,
}
# Class identity dominates appearance (same-class items look alike); attributes move an item within its class.
_CLASS_WEIGHT = 1.0
_ATTRIBUTE_WEIGHT = 0.25


class ItemCatalogueError(IailError):
    """The item catalogue is malformed or a world names an item it does not have."""


@dataclass(frozen=True)
class ItemInfo:
    instance: str
    item_class: str
    class_name: str
    attributes: dict[str, str]
    appearance: np.ndarray  # (APPEARANCE_DIM,) the canonical look before any camera transform

    def ref(self) -> ItemRef:
        return ItemRef(instance=self.instance, item_class=self.item_class, attributes=dict(self.attributes))

    @property
    def phrase(self) -> str:
        """'yellow plastic tape'."""
        colour = self.attributes.get("colour", "")
        material = self.attributes.get("material", "")
        return " ".join(w for w in (colour, material, self.class_name) if w)


def _class_vector(item_class: str) -> np.ndarray:
    """A fixed unit vector per class, seeded by the class id so that it never depends on catalogue order."""
    v = np.random.default_rng(zlib.crc32(item_class.encode())).normal(size=APPEARANCE_DIM)
    return v / np.linalg.norm(v)


def _attribute_vector(attrs: dict[str, str], where: str) -> np.ndarray:
    colour = attrs.get("colour")
    if colour not in _COLOUR_RGB:
        raise ItemCatalogueError(f"{where}: colour {colour!r} has no appearance (known: {', '.join(_COLOUR_RGB)})")
    material = attrs.get("material")
    if material not in _MATERIAL_GLOSS:
        raise ItemCatalogueError(f"{where}: material {material!r} has no appearance")
    shape = attrs.get("shape")
    if shape not in _SHAPE_ELONGATION:
        raise ItemCatalogueError(f"{where}: shape {shape!r} has no appearance")
    rgb = np.asarray(_COLOUR_RGB[colour]) * 2 - 1
    return np.array([*rgb, _MATERIAL_GLOSS[material] * 2 - 1, _SHAPE_ELONGATION[shape] * 2 - 1, 0.0])


@dataclass(frozen=True)
class ItemCatalogue:
    items: dict[str, ItemInfo]
    classes: dict[str, str]  # class id -> display name

    def get(self, instance: str, where: str = "item") -> ItemInfo:
        try:
            return self.items[instance]
        except KeyError:
            raise ItemCatalogueError(
                f"{where}: unknown item {instance!r} (not in datasets/worlds/items.yaml)"
            ) from None

    def same_class(self, a: str, b: str) -> bool:
        return self.items[a].item_class == self.items[b].item_class


def load_item_catalogue(path: Path | None = None) -> ItemCatalogue:
    path = path or descriptions_dir() / "worlds" / "items.yaml"
    return _load_cached(str(path))


@lru_cache(maxsize=4)
def _load_cached(path_str: str) -> ItemCatalogue:
    path = Path(path_str)
    try:
        raw = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ItemCatalogueError(f"{path}: no such item catalogue") from None
    classes = {cid: str((c or {}).get("name", cid)) for cid, c in (raw.get("classes") or {}).items()}
    items: dict[str, ItemInfo] = {}
    for i, entry in enumerate(raw.get("items") or []):
        where = f"{path}: items[{i}]"
        instance, item_class = entry.get("instance"), entry.get("class")
        if item_class not in classes:
            raise ItemCatalogueError(f"{where}: class {item_class!r} is not one of the catalogue's classes")
        attrs = {k: str(entry[k]) for k in ATTRIBUTE_KEYS if k in entry}
        look = _CLASS_WEIGHT * _class_vector(item_class) + _ATTRIBUTE_WEIGHT * _attribute_vector(attrs, where)
        items[instance] = ItemInfo(instance, item_class, classes[item_class], attrs, look.astype(np.float64))
    return ItemCatalogue(items=items, classes=classes)
