"""CY101 is one dataset among others: outside the places that are CY101's own, no module names a
CY101 behavior, category or condition list, or reaches for CY101's catalog (``load_catalog()``)
instead of the one it is given."""

from __future__ import annotations

import ast
from pathlib import Path

import mosaic
from mosaic.catalog import load_catalog
from mosaic.catalog.names import BEHAVIOR_DISPLAY, BEHAVIORS

ROOT = Path(mosaic.__file__).parent

#: where CY101's names live: its catalog, its layouts (features, binary, raw), its baselines, its
#: synthetic generator
CY101_PLACES = ("catalog/", "data/layouts/features.py", "data/layouts/binary.py", "data/layouts/cy101_raw.py",
                "baselines/", "data/synthetic/")
#: load_catalog() and CY101's behavior order where a layout is CY101's by definition: the native
#: layout's version 1 holds CY101's behaviors and modalities
CY101_CATALOG_USERS = ("data/layouts/native.py",)
#: CY101 constants that only CY101's places may import
CY101_CONSTANTS = {"BEHAVIORS", "INTERACTIVE_BEHAVIORS", "N_FOLDS", "N_TRIALS", "PROPERTY_TYPES", "L5_TYPES",
                   "CATEGORY_PHRASES", "CATEGORY_SYNONYMS", "BEHAVIOR_DISPLAY", "cy101_order"}
#: string literals that are CY101 names. "look" is left out: it is also the name of fetch's
#: condition of the behaviors that do not touch the object, and the native spec's documented
#: non-interactive default; "weight" is left out: it is the key of a behavior's combination weight
#: in result rows.
CY101_WORDS = (({*BEHAVIORS, *BEHAVIOR_DISPLAY.values()} | set(load_catalog().categories)) - {"look", "weight"})
#: string literals that are a CY101 name and a name of mosaic's own: "push" is also the ``mosaic push``
#: command (a bundle to the Hub) and ``mosaic.push`` (within a longer text it is still flagged)
OWN_NAMES = {"push"}
#: within a longer text, words that are ordinary English too ("the files hold", "it can") are not
#: taken for names
ENGLISH = {"hold", "can", "drop", "lift", "press", "cup", "ball", "egg", "metal", "tin", "cone", "basket", "bottle"}


def _modules() -> list[tuple[str, ast.Module]]:
    out = []
    for p in sorted(ROOT.rglob("*.py")):
        rel = p.relative_to(ROOT).as_posix()
        if not rel.startswith(CY101_PLACES):
            out.append((rel, ast.parse(p.read_text())))
    return out


def _docstrings(tree: ast.Module) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                ids.add(id(first.value))
    return ids


def cy101_names_in(rel: str, tree: ast.Module) -> list[str]:
    """``file:line: what`` for every CY101 name a module outside CY101's places uses."""
    found, docs = [], _docstrings(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            words = {w for w in node.value.replace(",", " ").split() if w in CY101_WORDS - ENGLISH}
            if node.value in OWN_NAMES:
                continue
            if node.value in CY101_WORDS or words:
                found.append(f"{rel}:{node.lineno}: the CY101 name(s) {sorted(words or {node.value})}")
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("mosaic.catalog"):
            for a in node.names:
                if a.name in CY101_CONSTANTS and not (a.name == "cy101_order" and rel in CY101_CATALOG_USERS):
                    found.append(f"{rel}:{node.lineno}: imports CY101's {a.name}")
                if a.name == "load_catalog" and rel not in CY101_CATALOG_USERS:
                    found.append(f"{rel}:{node.lineno}: imports load_catalog (CY101's catalog)")
        elif isinstance(node, ast.Attribute) and node.attr in CY101_CONSTANTS | {"load_catalog"}:
            if node.attr != "load_catalog" or rel not in CY101_CATALOG_USERS:
                found.append(f"{rel}:{node.lineno}: uses CY101's {node.attr}")
    return found


def test_no_module_outside_cy101s_places_names_cy101() -> None:
    modules = _modules()
    assert len(modules) > 60  # the check reads the package, not an empty folder
    found = [f for rel, tree in modules for f in cy101_names_in(rel, tree)]
    assert not found, "\n".join(found)


def test_the_check_finds_cy101_names() -> None:
    code = '''
"""Docstrings may name lift_slow."""
from mosaic.catalog import BEHAVIORS, load_catalog
from mosaic.catalog.names import INTERACTIVE_BEHAVIORS

def f(catalog=None):
    """So may this one: push."""
    catalog = catalog or load_catalog()
    return ["crush", "look"], "default push", mosaic.catalog.N_FOLDS, "cannedfood"
'''
    found = cy101_names_in("x.py", ast.parse(code))
    text = "\n".join(found)
    assert "imports CY101's BEHAVIORS" in text and "imports CY101's INTERACTIVE_BEHAVIORS" in text
    assert "imports load_catalog" in text and "uses CY101's N_FOLDS" in text
    assert "['crush']" in text and "['push']" in text and "['cannedfood']" in text
    assert "lift_slow" not in text and "'look'" not in text  # docstrings and the condition name are not flagged
    assert len(found) == 7
