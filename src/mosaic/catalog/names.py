"""CY101's names: its behaviors, property types, category phrases and folds (used by CY101's catalog
and layouts only; every other module receives a dataset's
:class:`~mosaic.catalog.objects.Catalog`)."""

from __future__ import annotations

#: The 10 CY101 behaviors, by their file names.
BEHAVIORS: tuple[str, ...] = (
    "look", "crush", "grasp", "hold", "lift_slow", "low_drop", "poke", "push", "shake", "tap",
)
#: Trials per (object, behavior) in CY101.
N_TRIALS = 5
#: CY101's object folds (in fold k the k-th object of each category is the test object).
N_FOLDS = 5
#: The 9 behaviors that touch the object (all but ``look``).
INTERACTIVE_BEHAVIORS: tuple[str, ...] = tuple(b for b in BEHAVIORS if b != "look")
#: CY101's property types.
PROPERTY_TYPES: tuple[str, ...] = (
    "Color", "Deformability", "Hardness", "Material", "Object_state", "Reflection",
    "Shape", "Size", "Transparency", "Usage", "Weight",
)
#: Property types evaluated at fetch level 5 (the paper's list; Reflection is known for too few
#: objects).
L5_TYPES: tuple[str, ...] = tuple(t for t in PROPERTY_TYPES if t != "Reflection")

#: The names CY101's behaviors go by in text and tables.
BEHAVIOR_DISPLAY = {"crush": "press", "lift_slow": "lift", "low_drop": "drop"}
#: The words for CY101's categories in text.
CATEGORY_PHRASES = {
    "bigstuffedanimal": "big stuffed animal",
    "smallstuffedanimal": "small stuffed animal",
    "cannedfood": "canned food",
    "eggcoloringcup": "egg coloring cup",
    "timber": "wooden block",
    "pvc": "pvc pipe",
    "weight": "weight container",
}
#: Other words for CY101's categories in text (after their phrase).
CATEGORY_SYNONYMS: dict[str, tuple[str, ...]] = {
    "cup": ("mug",),
    "bottle": ("flask",),
    "can": ("soda can",),
    "timber": ("wooden block", "block of wood"),
    "noodle": ("pool noodle",),
    "egg": ("toy egg",),
}
#: CY101's modalities per behavior: ``look`` records the camera only.
CY101_MODALITIES: tuple[str, ...] = ("vision", "audio", "haptic")


def cy101_behavior_modalities(behavior: str) -> list[str]:
    """The modalities CY101 records for a behavior: ``["vision"]`` for look, all three otherwise."""
    return ["vision"] if behavior == "look" else list(CY101_MODALITIES)


def cy101_order(names) -> list[str]:
    """CY101 behaviors among ``names``, in CY101's order."""
    s = set(names)
    return [b for b in BEHAVIORS if b in s]


def behavior_display(behavior: str, catalog) -> str:
    """The name a behavior goes by in text and tables (``crush`` -> ``press``; a dataset's own
    phrase)."""
    return catalog.behavior_display(behavior)


def check_behavior(behavior: str, catalog) -> str:
    """``behavior`` if it is a behavior of the catalog's dataset (display names accepted), else
    ValueError."""
    return catalog.check_behavior(behavior)


def resolve_behaviors(spec: str | list[str] | None, catalog) -> list[str]:
    """``"tap,push"``, ``"all"``, ``"interactive"``, a list or None (all) -> the dataset's behavior
    names."""
    if spec is None or spec == "all":
        return catalog.behavior_names
    if spec == "interactive":
        return catalog.interactive_behaviors
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    return [catalog.check_behavior(b.strip()) for b in items if b.strip()]
