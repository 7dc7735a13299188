"""The report of a run on a robot that is not CY101 (behaviors squeeze and slide, property types
Color, Weight and Friction, 4 categories, 3 folds): its own names, levels and chance everywhere,
nothing of CY101's; and the report is a function of the finished run, reusing the figures a pipeline
saved in it."""

from __future__ import annotations

import inspect
import os
import re
import shutil
from pathlib import Path

import pytest
from fakes import FAKE_ENCODERS

from mosaic.cli import main
from mosaic.config import DatasetConfig, ModelConfig, RunConfig, TrainConfig
from mosaic.data.synthetic.robot import write_robot_dataset
from mosaic.pipeline import train_run
from mosaic.registry import FROZEN_ENCODERS
from mosaic.tasks.category import evaluate_category
from mosaic.tasks.fetch import evaluate_fetch

CY101_BEHAVIORS = ("look", "crush", "press", "grasp", "hold", "lift_slow", "lift", "low_drop", "drop", "poke", "push",
                   "shake", "tap")
CY101_ONLY_TYPES = ("Deformability", "Hardness", "Material", "Object_state", "Reflection", "Shape", "Size",
                    "Transparency", "Usage")


@pytest.fixture(scope="module")
def robot_run(tmp_path_factory) -> Path:
    for name, cls in FAKE_ENCODERS.items():
        FROZEN_ENCODERS.register(name, cls)
    try:
        tmp = tmp_path_factory.mktemp("robot-report")
        data = write_robot_dataset(tmp / "data", vision_encoder="raw-fake-vision")
        train = TrainConfig(epochs=2, batch_size=32, n_descriptions=3, seed=0,
                            model=ModelConfig(dim=16, hidden=32, fusion_options={"heads": 2},
                                              encoder_options={"wrench": {"width": 4}}))
        cfg = RunConfig(out=str(tmp / "run"), dataset=DatasetConfig(layout="native", root=str(data),
                                                                    cache_dir=str(tmp / "frozen")),
                        train=train, text_cache=str(tmp / "text"), command_seeds=1, commands_per_fold=5)
        train_run(cfg, progress=False)
        evaluate_category(cfg.out)
        evaluate_fetch(cfg.out, ceiling=True)
    finally:
        for name in FAKE_ENCODERS:
            FROZEN_ENCODERS.unregister(name)
    assert main(["report", cfg.out]) == 0
    return Path(cfg.out)


def _words(text: str) -> set[str]:
    """The page's words, its embedded images left out (their base64 spells anything)."""
    return set(re.findall(r"[A-Za-z_]+", re.sub(r"data:image/png;base64,[^\"]+", "", text)))


def test_the_report_shows_the_datasets_behaviors_property_types_and_chance(robot_run: Path) -> None:
    page = (robot_run / "report.html").read_text()
    words = _words(page)
    assert {"squeezing", "sliding"} <= words  # Table I's rows and the figures' panels: the dataset's display names
    assert re.search(r"<td>squeezing</td>.*<td>sliding</td>.*<td>All behaviors</td>", page, re.S)
    for ptype in ("Color", "Weight", "Friction"):  # the latent maps' colours, the L5 levels
        assert f"by {ptype}" in page, ptype
    assert "L5/Friction" in page
    assert "(chance 25%)" in page  # 4 categories, not CY101's 20
    assert not words & set(CY101_BEHAVIORS), words & set(CY101_BEHAVIORS)
    assert not words & set(CY101_ONLY_TYPES), words & set(CY101_ONLY_TYPES)
    headers = re.findall(r"<th>([^<]*)</th>", page)
    assert "interactive mosaic (ours)" in headers
    assert not [h for h in headers if h.startswith(("all ", "look "))]  # "all" is "interactive" here; no look
    figures = {p.stem for p in (robot_run / "report").glob("*.png")}
    assert {"latent_squeeze_pca_Friction", "fetch_behaviors_mosaic", "confusion_mosaic", "category"} <= figures


def test_mosaic_report_writes_the_tables_of_the_dataset(robot_run: Path) -> None:
    tables = (robot_run / "tables.md").read_text()
    assert tables.startswith("## Table I") and "over 3 object folds" in tables
    assert "| Squeezing |" in tables and "| Sliding |" in tables and "| All behaviors |" in tables
    assert "| L5/Friction |" in tables and "(paper)" not in tables
    header = next(line for line in tables.splitlines() if line.startswith("| Level"))
    assert "Interactive MOSAIC (ours)" in header and "All MOSAIC" not in header and "Look" not in header
    assert not _words(tables) & set(CY101_BEHAVIORS + CY101_ONLY_TYPES)


def test_build_report_takes_no_callbacks() -> None:
    from mosaic.report.html import build_report

    assert list(inspect.signature(build_report).parameters) == ["run_path", "out", "latent_behavior"]


def test_the_report_reuses_the_figures_the_pipeline_saved(robot_run: Path, tmp_path: Path, monkeypatch) -> None:
    from types import SimpleNamespace

    from mosaic import pipeline
    from mosaic.report import figures
    from mosaic.report.html import build_report

    run = tmp_path / "run"
    shutil.copytree(robot_run, run)
    shutil.rmtree(run / "report")
    (run / "report.html").unlink()
    assert pipeline._figures_before_fetch(str(run))["figures"]  # what reproduce has a worker draw during fetch

    def refuse(*args, **kwargs):
        raise AssertionError("drawn again")

    seen = []

    def wait() -> None:  # the baseline and the worker's figures, finishing while the fetch figures are drawn
        seen.append(((run / "report" / "figures_fetch.json").exists(), (run / "report.html").exists()))

    monkeypatch.setattr(figures, "draw_figures_before_fetch", refuse)
    pipeline._write_report(SimpleNamespace(out=str(run)), [wait])
    assert seen == [(True, False)]  # the fetch figures drawn before waiting, the page after
    saved = {p.name: p.stat().st_mtime_ns for p in (run / "report").glob("*.png")}
    monkeypatch.setattr(figures, "draw_fetch_figures", refuse)
    page = build_report(run)  # every figure reused
    assert all((run / "report" / n).stat().st_mtime_ns == t for n, t in saved.items())
    strip = lambda p: p.read_text().replace(str(run), "RUN").replace(str(robot_run), "RUN")  # noqa: E731
    assert page == run / "report.html" and strip(page) == strip(robot_run / "report.html")  # the same page
    category = run / "results" / "category.json"  # results changed since: the saved figures are out of date
    os.utime(category, ns=(category.stat().st_atime_ns, category.stat().st_mtime_ns + 10**9))
    with pytest.raises(AssertionError, match="drawn again"):
        build_report(run)
