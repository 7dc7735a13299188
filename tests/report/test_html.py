"""The HTML report of a small real run: every figure embedded, the paper's columns, Chromium renders
it cleanly; latent maps and behavior selection on it."""

from __future__ import annotations

import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from mosaic.catalog import load_catalog
from mosaic.cli import main
from mosaic.report.latent import LatentMap, latent_map, nearest_centroid_accuracy, project
from mosaic.report.render import screenshot
from mosaic.rundir import RunDir
from mosaic.tasks.behaviors import behaviors_needed, category_curve
from mosaic.tasks.category import load_predictions


@pytest.fixture(scope="module")
def run(real_data, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report") / "run"
    assert main(["train", "--data", str(real_data), "--out", str(out), "--behaviors", "look,tap,push,shake",
                 "--folds", "0,1", "--epochs", "3", "--dim", "16", "--descriptions", "3"]) == 0
    assert main(["evaluate", "category", "--run", str(out), "--probe", "mlp"]) == 0
    assert main(["evaluate", "fetch", "--run", str(out)]) == 0
    assert main(["report", str(out)]) == 0
    return out


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.images: list[str] = []
        self.headers: list[str] = []
        self.scripts = 0
        self._th = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.images.append(a.get("src", ""))
        self._th = tag == "th"
        self.scripts += tag == "script" or (tag == "link" and "href" in a)

    def handle_data(self, data):
        if self._th:
            self.headers.append(data)


def test_report_embeds_every_figure_and_the_papers_columns(run: Path) -> None:
    page = _Page()
    page.feed((run / "report.html").read_text())
    pngs = sorted(p for p in (run / "report").glob("*.png") if p.name != "screenshot.png")
    assert len(page.images) == len(pngs) >= 10  # category, fetch, contributions, curves, confusion, 8 maps, selection
    assert all(src.startswith("data:image/png;base64,") and len(src) > 2000 for src in page.images)
    assert all(p.with_suffix(".svg").exists() for p in pngs)
    assert page.scripts == 0  # self-contained: no script, no external stylesheet
    for name in ("category", "fetch"):  # the headline figures beside tables.md are the report's own
        assert (run / f"{name}.png").read_bytes() == (run / "report" / f"{name}.png").read_bytes()
    for col in ("Sinapov 2014 (paper)", "Tatiya 2019 (paper)", "mosaic (paper)", "mosaic (ours)", "chance",
                "interactive mosaic (paper)", "interactive mosaic (ours)"):
        assert col in page.headers, col
    text = (run / "report.html").read_text()
    assert re.search(r"<td>L4</td><td>33</td>", text)  # the chance of a level with two distractors
    assert "each weighted by its reliability" in text and "to the power 4" in text  # how "all" was combined
    assert "Probes read each trial&#x27;s fused vector" in text  # what the probes read (the default)
    assert re.search(r"\d+\.\d ± \d+\.\d", text)  # 95% intervals over the two folds


def test_chromium_renders_it_without_console_errors_and_the_screenshot_is_in_the_run(run: Path, tmp_path) -> None:
    shot = run / "report" / "screenshot.png"
    assert shot.exists() and shot.stat().st_size > 10_000  # written by `mosaic report`
    assert screenshot(run / "report.html", tmp_path / "again.png") == []
    bad = tmp_path / "bad.html"
    bad.write_text("<html><body><script>undefinedFunction();</script></body></html>")
    errors = screenshot(bad, tmp_path / "bad.png")
    assert any("undefinedFunction" in e for e in errors)  # the check does see a broken page


def test_latent_map_of_push_puts_test_objects_near_their_category(run: Path) -> None:
    for kind in ("pca", "autoencoder"):
        m = latent_map(RunDir(run), "mosaic", "push", 0, kind)
        assert m.coords.shape == (len(m.objects), 2) and m.test.sum() == 100
        assert nearest_centroid_accuracy(m, load_catalog()) > 0.05 * 2  # chance: 1 in 20 categories


def test_projection_is_fit_on_training_rows_only() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(40, 6))
    fit = np.arange(30)
    a = project(x, fit)
    y = x.copy()
    y[30:] += 100  # moving the held-out rows changes nothing about the training rows' map
    assert np.allclose(project(y, fit)[:30], a[:30])


def test_nearest_centroid_on_a_clean_map() -> None:
    objects = np.array(["ball_base", "ball_blue", "cup_blue", "cup_isu"])
    coords = np.array([[0.0, 0], [0.1, 0], [5, 5], [5.1, 5]])
    m = LatentMap(coords, objects, np.array([False, True, False, True]), "pca", "push", "mosaic", 0)
    assert nearest_centroid_accuracy(m, load_catalog()) == 1.0


def test_behavior_selection_adds_by_combination_weight(run: Path) -> None:
    rd = RunDir(run)
    curve = category_curve(rd, "mosaic")
    preds = load_predictions(rd, "mosaic", "mlp")
    inter = ["push", "shake", "tap"]
    assert len({preds[b][0].weight for b in inter}) == 3  # reliabilities: distinct, so the order is the weights'
    best = max(inter, key=lambda b: preds[b][0].weight)
    assert [r["behaviors"] for r in curve] == [1, 2, 3] and curve[0]["chosen_first_fold"] == [best]
    assert curve[0]["folds"][0] == pytest.approx(preds[best][0].accuracy * 100, abs=0.01)
    assert behaviors_needed([{"behaviors": 1, "mean": 50}, {"behaviors": 2, "mean": 96}, {"behaviors": 3,
                                                                                          "mean": 100}]) == 2
    rows = rd.read_rows("behaviors")
    assert {r["task"] for r in rows} == {"category", "fetch"}


def test_figures_drawn_in_another_process_before_fetch_give_the_same_page(run: Path, tmp_path: Path) -> None:
    """reproduce has a worker draw the figures that need no fetch result (category, confusion
    matrices, curves, latent maps) while fetch runs; the report then reuses them, and the page is
    the page drawn in one process."""
    import shutil
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    from mosaic.report.figures import draw_figures_before_fetch
    from mosaic.report.html import build_report

    here, there = tmp_path / "a" / "run", tmp_path / "b" / "run"
    for d in (here, there):
        shutil.copytree(run, d)
        shutil.rmtree(d / "report")
    build_report(here)
    with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
        drawn = pool.submit(draw_figures_before_fetch, there).result()
    assert {s for s, _, _ in drawn["figures"]} == {"category", "confusion", "curves", "latent"}
    assert len(drawn["notes"]) == 2 and (there / "category.png").exists()
    saved = {p.name: p.stat().st_mtime_ns for p in (there / "report").glob("*.png")}
    build_report(there)
    assert all((there / "report" / n).stat().st_mtime_ns == t for n, t in saved.items())  # reused, not redrawn
    strip = lambda p: (p / "report.html").read_text().replace(str(p), "RUN")  # noqa: E731 (the page names its run)
    assert strip(here) == strip(there)
    assert sorted(p.name for p in (here / "report").iterdir()) == sorted(p.name for p in (there / "report").iterdir())


def test_tables_say_how_all_behaviors_were_combined() -> None:
    from mosaic.report.tables import combine_note, render_tables

    row = {"method": "mosaic", "behavior": "all", "probe": "mlp", "mean": 95.0, "std": 1.0, "folds": [95.0]}
    tap = {**row, "behavior": "tap"}
    weighed = [tap, {**row, "combine": "reliability", "combine_power": 2.0}]
    assert "to the power 2);" in combine_note(weighed)
    assert "to the power 2);" in render_tables(weighed, [], load_catalog())
    paper = [tap, {**row, "combine": "train-accuracy", "combine_power": None}]
    assert combine_note(paper).endswith("its probe's training accuracy (the paper's rule).")
    assert combine_note([tap]) is None and "All behaviors:" not in render_tables([tap], [], load_catalog())


def test_tables_say_what_the_probes_read() -> None:
    from mosaic.report.tables import category_notes, features_note, render_tables

    row = {"method": "mosaic", "behavior": "tap", "probe": "mlp", "mean": 95.0, "std": 1.0, "folds": [95.0]}
    fused, unified = {**row, "features": "fused"}, {**row, "features": "unified"}
    assert features_note([fused]).startswith("Probes read each trial's fused vector, before the model's head")
    assert features_note([unified]) == "Probes read each trial's unified representation (the paper's)."
    assert features_note([row]) is None and features_note([fused, unified]) is None  # unsaid or mixed: no note
    assert "Probes read each trial's unified representation" in render_tables([unified], [], load_catalog())
    weighed = {**fused, "behavior": "all", "combine": "reliability", "combine_power": 4.0}
    assert [n[:20] for n in category_notes([fused, weighed])] == ["Probes read each tri", "All behaviors: the i"]
