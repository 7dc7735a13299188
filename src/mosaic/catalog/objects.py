"""Object catalogs: objects, categories, property values and synonyms; CY101's is shipped in the package.

A catalog built from a dataset's own spec (``mosaic_dataset.json`` version 2) also carries its property types,
its behaviors (name -> display phrase), per-object descriptions and its splits; it is saved in each run
(``RUN/catalog.json``) so training, evaluation and fetch use the dataset's, never CY101's unless the data is CY101.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path

from mosaic.names import check_name

PROPERTY_TYPES: tuple[str, ...] = (
    "Color", "Deformability", "Hardness", "Material", "Object_state", "Reflection",
    "Shape", "Size", "Transparency", "Usage", "Weight",
)


@dataclass(frozen=True)
class ObjectInfo:
    """One object: its name, category and known property values by type."""

    name: str
    category: str
    properties: dict[str, tuple[str, ...]]

    @property
    def values(self) -> frozenset[str]:
        """All property values of the object, across types."""
        return frozenset(v for vals in self.properties.values() for v in vals)

    def has(self, value: str) -> bool:
        return value in self.values


@dataclass(frozen=True)
class Catalog:
    """Objects (sorted by name), their categories, and synonyms of each property value."""

    objects: dict[str, ObjectInfo]
    synonyms: dict[str, dict[str, tuple[str, ...]]]
    property_types: tuple[str, ...] = PROPERTY_TYPES  # the property types of the dataset
    behaviors: dict[str, str] = field(default_factory=dict)  # behavior -> display phrase ({}: CY101's behaviors)
    descriptions: dict[str, tuple[str, ...]] = field(default_factory=dict)  # per object (text.txt), optional
    splits: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...] = ()  # (train, test) per fold (): CY101's 5 folds
    interactive: tuple[str, ...] | None = None  # behaviors that touch the object (None: all but ``look``)
    name: str = "cy101"

    def to_json(self) -> dict:
        """Everything a run needs to know about its objects, as plain JSON (``from_json`` reads it back)."""
        return {"name": self.name, "property_types": list(self.property_types),
                "behaviors": dict(self.behaviors),
                "interactive": None if self.interactive is None else list(self.interactive),
                "objects": {n: {"category": o.category, "properties": {t: list(v) for t, v in o.properties.items()}}
                            for n, o in self.objects.items()},
                "synonyms": {t: {v: list(s) for v, s in d.items()} for t, d in self.synonyms.items()},
                "descriptions": {o: list(d) for o, d in self.descriptions.items()},
                "splits": [{"train": list(tr), "test": list(te)} for tr, te in self.splits]}

    @classmethod
    def from_json(cls, d: dict, where: str = "catalog") -> Catalog:
        """The catalog ``to_json`` wrote; its object, category and behavior names are checked to be safe file
        names (:func:`mosaic.names.check_name`; ``where`` names the file in the error)."""
        types = tuple(d.get("property_types", PROPERTY_TYPES))
        base = _parse(d["objects"], d.get("synonyms", {}), types)
        _check_names(base, d.get("behaviors", {}), where)
        inter = d.get("interactive")
        return cls(objects=base.objects, synonyms=base.synonyms, property_types=types,
                   behaviors=dict(d.get("behaviors", {})),
                   descriptions={o: tuple(v) for o, v in d.get("descriptions", {}).items()},
                   splits=tuple((tuple(s["train"]), tuple(s["test"])) for s in d.get("splits", [])),
                   interactive=None if inter is None else tuple(inter), name=d.get("name", "dataset"))

    @property
    def behavior_names(self) -> list[str]:
        """The dataset's behaviors (CY101's 10 when the catalog names none)."""
        from mosaic.catalog.names import BEHAVIORS

        return list(self.behaviors) if self.behaviors else list(BEHAVIORS)

    @property
    def interactive_behaviors(self) -> list[str]:
        """Behaviors that touch the object (combined in category recognition, the fetch ``interactive`` condition)."""
        if self.interactive is not None:
            return [b for b in self.behavior_names if b in self.interactive]
        return [b for b in self.behavior_names if b != "look"]

    def subset(self, names: list[str]) -> Catalog:
        """The same catalog restricted to ``names`` (each split keeps its objects among them)."""
        keep = set(names)
        splits = tuple((tuple(o for o in tr if o in keep), tuple(o for o in te if o in keep)) for tr, te in self.splits)
        return dataclasses.replace(self, objects={o: self.get(o) for o in sorted(names)}, splits=splits)

    @property
    def names(self) -> list[str]:
        return sorted(self.objects)

    @property
    def categories(self) -> list[str]:
        return sorted({o.category for o in self.objects.values()})

    def category_of(self, name: str) -> str:
        return self.get(name).category

    def category_index(self, name: str) -> int:
        return self.categories.index(self.category_of(name))

    def get(self, name: str) -> ObjectInfo:
        try:
            return self.objects[name]
        except KeyError:
            raise KeyError(f"unknown object {name!r} (not in the {self.name} catalog of {len(self.objects)})") from None

    def objects_of(self, category: str) -> list[str]:
        """The objects of a category, alphabetical."""
        return sorted(n for n, o in self.objects.items() if o.category == category)

    def synonyms_of(self, prop_type: str, value: str) -> tuple[str, ...]:
        """Synonyms of a value (the value itself first); just the value when none are curated."""
        syns = self.synonyms.get(prop_type, {}).get(value, ())
        return (value,) + tuple(s for s in syns if s != value)

    def type_of(self, value: str) -> str:
        """The property type a value belongs to."""
        for obj in self.objects.values():
            for t, vals in obj.properties.items():
                if value in vals:
                    return t
        raise KeyError(f"unknown property value {value!r}")

    def all_values(self, prop_type: str | None = None) -> list[str]:
        types = [prop_type] if prop_type else list(self.property_types)
        return sorted({v for o in self.objects.values() for t in types for v in o.properties.get(t, ())})


def _check_names(catalog: Catalog, behaviors: dict, where: str) -> None:
    for o, info in catalog.objects.items():
        check_name("object", o, f"{where}: objects")
        check_name("category", info.category, f"{where}: objects.{o}.category")
    for b in behaviors:
        check_name("behavior", b, f"{where}: behaviors")


def _parse(properties: dict, synonyms: dict, types: tuple[str, ...] = PROPERTY_TYPES) -> Catalog:
    objects = {}
    for name, entry in properties.items():
        props = {t: tuple(v) for t, v in entry["properties"].items() if v}
        unknown = set(props) - set(types)
        if unknown:
            raise ValueError(f"object {name}: unknown property types {sorted(unknown)}")
        objects[name] = ObjectInfo(name=name, category=entry["category"], properties=props)
    syns = {t: {v: tuple(s) for v, s in d.items()} for t, d in synonyms.items()}
    return Catalog(objects=dict(sorted(objects.items())), synonyms=syns, property_types=tuple(types))


def load_catalog_from(properties_json: Path, synonyms_json: Path) -> Catalog:
    """Load a catalog from other files of the same format (e.g. a user's own objects)."""
    return _parse(json.loads(Path(properties_json).read_text()), json.loads(Path(synonyms_json).read_text()))


@lru_cache(maxsize=1)
def load_catalog() -> Catalog:
    """The CY101 catalog shipped inside the package."""
    root = resources.files("mosaic.catalog") / "resources"
    return _parse(
        json.loads((root / "properties.json").read_text()), json.loads((root / "synonyms.json").read_text())
    )
