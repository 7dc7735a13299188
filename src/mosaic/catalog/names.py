"""Behavior and category names, and their phrases in text."""

from __future__ import annotations

#: The 10 CY101 behaviors, by their file names.
BEHAVIORS: tuple[str, ...] = (
    "look", "crush", "grasp", "hold", "lift_slow", "low_drop", "poke", "push", "shake", "tap",
)
#: Trials per (object, behavior) in CY101.
N_TRIALS = 5
#: The 9 behaviors that touch the object (all but ``look``).
INTERACTIVE_BEHAVIORS: tuple[str, ...] = tuple(b for b in BEHAVIORS if b != "look")

_BEHAVIOR_DISPLAY = {"crush": "press", "lift_slow": "lift", "low_drop": "drop"}
_CATEGORY_PHRASES = {
    "bigstuffedanimal": "big stuffed animal",
    "smallstuffedanimal": "small stuffed animal",
    "cannedfood": "canned food",
    "eggcoloringcup": "egg coloring cup",
    "timber": "wooden block",
    "pvc": "pvc pipe",
    "weight": "weight container",
}


def behavior_display(behavior: str, catalog=None) -> str:
    """The name a behavior goes by in text and tables (``crush`` -> ``press``; a dataset's own phrase)."""
    if catalog is not None and catalog.behaviors:
        check_behavior(behavior, catalog)
        return catalog.behaviors[behavior]
    check_behavior(behavior)
    return _BEHAVIOR_DISPLAY.get(behavior, behavior)


def category_phrase(category: str) -> str:
    """The words for a category in text (``cannedfood`` -> ``canned food``)."""
    return _CATEGORY_PHRASES.get(category, category)


def check_behavior(behavior: str, catalog=None) -> str:
    """Return ``behavior`` if it is a behavior of the catalog's dataset (CY101's by default; display names
    accepted), else raise ValueError."""
    if catalog is not None and catalog.behaviors:
        if behavior in catalog.behaviors:
            return behavior
        for name, shown in catalog.behaviors.items():
            if behavior == shown:
                return name
        raise ValueError(f"unknown behavior {behavior!r}; the {catalog.name} dataset has: "
                         f"{', '.join(catalog.behaviors)}")
    if behavior in BEHAVIORS:
        return behavior
    for name, shown in _BEHAVIOR_DISPLAY.items():
        if behavior == shown:
            return name
    raise ValueError(f"unknown behavior {behavior!r}; known: {', '.join(BEHAVIORS)}")


def resolve_behaviors(spec: str | list[str] | None, catalog) -> list[str]:
    """The behaviors ``spec`` names among the catalog's: ``"tap,push"`` or a list (display names accepted),
    ``"interactive"`` (those that touch the object); ``None`` or ``"all"``: every one (``RunConfig.behaviors``)."""
    if spec is None or spec == "all":
        return catalog.behavior_names
    if spec == "interactive":
        return catalog.interactive_behaviors
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    return [check_behavior(b.strip(), catalog) for b in items if b.strip()]
