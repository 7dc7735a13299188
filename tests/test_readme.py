"""The README stays a short page for users: its test command is the one CI runs, its Python snippet
is the API's (every call it makes exists and takes those arguments), and every page it links to
exists."""

from __future__ import annotations

import ast
import inspect
import re
from pathlib import Path

import mosaic

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text()
DOCS = ["README.md", "CHANGELOG.md", *(f"docs/{p.name}" for p in sorted((REPO / "docs").glob("*.md")))]


def _blocks(text: str, lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", text, flags=re.S)


def test_the_readme_is_short_and_documents_the_ci_test_command() -> None:
    assert len(README.splitlines()) < 220
    assert any(line.strip() == ".venv/bin/python -m pytest" for b in _blocks(README, "bash") for line in b.splitlines())
    assert ".venv/bin/python -m pytest" in (REPO / ".ci" / "run").read_text()


def test_the_readme_snippet_is_the_api_docs_and_calls_what_exists() -> None:
    (snippet,) = _blocks(README, "python")
    assert snippet in _blocks((REPO / "docs" / "api.md").read_text(), "python")
    calls = [n for n in ast.walk(ast.parse(snippet)) if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)]
    api = [c for c in calls if isinstance(c.func.value, ast.Name) and c.func.value.id == "mosaic"]
    assert {c.func.attr for c in api} >= {"train", "evaluate_category", "evaluate_fetch", "export_model", "load_model",
                                          "fetch", "RunConfig", "DatasetConfig"}
    for call in api:
        inspect.signature(getattr(mosaic, call.func.attr)).bind(*call.args, **{k.arg: None for k in call.keywords})
    embed = [c for c in calls if c.func.attr == "embed"]
    assert embed and all(inspect.signature(mosaic.Model.embed).bind(None, *c.args) for c in embed)


def test_every_relative_link_of_the_docs_exists() -> None:
    for page in DOCS:
        text = (REPO / page).read_text()
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
            if "://" not in target:
                assert (REPO / page).parent.joinpath(target).exists(), f"{page} links to {target}"


def test_results_experiments_and_changelog_exist() -> None:
    assert (REPO / "docs" / "results.md").read_text().count("```bash") >= 3  # each figure with its command
    assert "## [Unreleased]" in (REPO / "CHANGELOG.md").read_text()
