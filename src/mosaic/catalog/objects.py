"""Object catalogs: a dataset's objects, categories, property values, synonyms, behaviors and
splits.

A :class:`Catalog` is the one description of a dataset's names that every stage receives: a native
dataset's comes from its spec (``mosaic_dataset.json`` version 2), CY101's ships in the package
(:func:`load_catalog`, used only by the CY101 layouts). It is saved in each run
(``RUN/catalog.json``) and in each exported model. """

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from mosaic.catalog.names import PROPERTY_TYPES
from mosaic.names import check_name

#: fetch's conditions: the behaviors that do not touch the object, those that do, every behavior
CONDITION_NAMES: tuple[str, ...] = ("look", "interactive", "all")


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
    property_types: tuple[str, ...]  # the property types of the dataset
    behaviors: dict[str, str] = field(default_factory=dict)  # behavior -> display phrase, in the dataset's order
    descriptions: dict[str, tuple[str, ...]] = field(default_factory=dict)  # per object (text.txt), optional
    splits: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...] = ()  # (train, test) per fold (): none
    interactive: tuple[str, ...] | None = None  # behaviors that touch the object (None: every behavior)
    name: str = "dataset"
    category_phrases: dict[str, str] = field(default_factory=dict)  # category -> its words in text (default: name)
    category_synonyms: dict[str, tuple[str, ...]] = field(default_factory=dict)  # other words for a category
    fetch_types: tuple[str, ...] | None = None  # property types fetch commands ask for at L5 (None: all)

    def to_json(self) -> dict:
        """Everything a run needs to know about its objects, as plain JSON (``from_json`` reads it
        back)."""
        return {"name": self.name, "property_types": list(self.property_types),
                "behaviors": dict(self.behaviors),
                "interactive": None if self.interactive is None else list(self.interactive),
                "objects": {n: {"category": o.category, "properties": {t: list(v) for t, v in o.properties.items()}}
                            for n, o in self.objects.items()},
                "synonyms": {t: {v: list(s) for v, s in d.items()} for t, d in self.synonyms.items()},
                "descriptions": {o: list(d) for o, d in self.descriptions.items()},
                "splits": [{"train": list(tr), "test": list(te)} for tr, te in self.splits],
                "category_phrases": dict(self.category_phrases),
                "category_synonyms": {c: list(s) for c, s in self.category_synonyms.items()},
                "fetch_types": None if self.fetch_types is None else list(self.fetch_types)}

    @classmethod
    def from_json(cls, d: dict, where: str = "catalog") -> Catalog:
        """The catalog ``to_json`` wrote; its property types default to those its objects name. Its
        object, category and behavior names are checked to be safe file names
        (:func:`mosaic.names.check_name`; ``where`` names the file in the error)."""
        objects = d["objects"]
        types = tuple(d.get("property_types") or sorted({t for e in objects.values() for t in e["properties"]}))
        base = _parse(objects, d.get("synonyms", {}), types)
        _check_names(base, d.get("behaviors", {}), where)
        inter, fetch_types = d.get("interactive"), d.get("fetch_types")
        return cls(objects=base.objects, synonyms=base.synonyms, property_types=types,
                   behaviors=dict(d.get("behaviors", {})),
                   descriptions={o: tuple(v) for o, v in d.get("descriptions", {}).items()},
                   splits=tuple((tuple(s["train"]), tuple(s["test"])) for s in d.get("splits", [])),
                   interactive=None if inter is None else tuple(inter), name=d.get("name", "dataset"),
                   category_phrases=dict(d.get("category_phrases", {})),
                   category_synonyms={c: tuple(s) for c, s in d.get("category_synonyms", {}).items()},
                   fetch_types=None if fetch_types is None else tuple(fetch_types))

    @property
    def behavior_names(self) -> list[str]:
        """The dataset's behaviors, in its order."""
        return list(self.behaviors)

    @property
    def interactive_behaviors(self) -> list[str]:
        """Behaviors that touch the object (combined in category recognition, the fetch
        ``interactive`` condition)."""
        if self.interactive is not None:
            return [b for b in self.behavior_names if b in self.interactive]
        return self.behavior_names

    def behavior_display(self, behavior: str) -> str:
        """The phrase a behavior goes by in text and tables (CY101: ``crush`` -> ``press``)."""
        return self.behaviors[self.check_behavior(behavior)]

    def check_behavior(self, behavior: str) -> str:
        """``behavior`` (or the behavior a display phrase names) if the dataset has it, else
        ValueError."""
        if behavior in self.behaviors:
            return behavior
        for name, shown in self.behaviors.items():
            if behavior == shown:
                return name
        raise ValueError(f"unknown behavior {behavior!r}; the {self.name} dataset has: {', '.join(self.behaviors)}")

    def category_phrase(self, category: str) -> str:
        """The words for a category in text (CY101: ``cannedfood`` -> ``canned food``)."""
        return self.category_phrases.get(category, category)

    def category_words(self, category: str) -> tuple[str, ...]:
        """The ways a category is named in text: its phrase, then its synonyms."""
        return (self.category_phrase(category),) + self.category_synonyms.get(category, ())

    @property
    def l5_types(self) -> tuple[str, ...]:
        """The property types fetch asks for at level 5."""
        return self.property_types if self.fetch_types is None else self.fetch_types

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
