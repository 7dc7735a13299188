"""Issue 33's end-to-end check: every command, through the CLI, on a dataset the developers wrote
themselves.

The dataset (``second_robot.py``, written from docs/dataset-format.md alone) shares nothing with
CY101 or examples/own_robot.py: behaviors knock / roll / weigh, a 16 kHz microphone, a 4-value
contact vector, a 10 fps 32x40 camera and a 100 Hz 3-axis force sensor; property types Hue, Mass,
Elasticity, Roughness; 5 categories x 3 objects in 3 folds. Each command runs through
``mosaic.cli.main`` (the ``mosaic`` entry point) with its output captured, the ``--help`` texts
through ``python -m mosaic``; a run is trained once per module (both fusions). The frozen frame and
audio encoders are the tests' fakes (no weights), named in the dataset's spec. """

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import second_robot as robot
import yaml
from fakes import FAKES, cli, fake_encoders_registered, ok

CY101_BEHAVIORS = ("crush", "lift_slow", "low_drop", "poke", "push", "grasp", "shake")
CY101_TYPES = ("Deformability", "Material", "Hardness", "Transparency")
HEAVY = "bring an object that is heavy"


# --- running the CLI
# ---------------------------------------------------------------------------------------





def table_rows(text: str) -> list[list[str]]:
    """The body rows of the markdown tables in ``text`` (header and separator lines left out)."""
    rows = [[c.strip() for c in line.strip().strip("|").split("|")] for line in text.splitlines()
            if line.strip().startswith("|")]
    return [r for r in rows if not all(set(c) <= set("-: ") for c in r)][1:]


def names_behavior(text: str, behavior: str) -> bool:
    """``text`` names ``behavior`` by its name or its display phrase (tables capitalise it)."""
    return behavior in text.lower() or robot.DISPLAY[behavior] in text.lower()


def cy101_words(text: str) -> list[str]:
    """The CY101 behaviors (any case) and property types that ``text`` names."""
    return ([w for w in CY101_BEHAVIORS if re.search(rf"\b{w}\b", text, re.IGNORECASE)]
            + [w for w in CY101_TYPES if re.search(rf"\b{w}\b", text)])


# --- the dataset and the run, once per module
# -----------------------------------------------------------------

@pytest.fixture(scope="module")
def fakes_registered():
    with fake_encoders_registered():
        yield


@pytest.fixture(scope="module")
def data(tmp_path_factory, fakes_registered) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("second-robot")
    enc = {"vision_encoder": FAKES["vision_encoder"], "audio_encoder": FAKES["audio_encoder"]}
    return {"tmp": tmp, "dataset": robot.write_second_robot(tmp / "dataset", **enc),
            "new": robot.write_new_objects(tmp / "new_objects", **enc)}


@pytest.fixture(scope="module")
def run(data) -> Path:
    """``mosaic train --dataset native --data D --out RUN --epochs 2``, both fusions from a config
    file."""
    cfg = data["tmp"] / "both-fusions.yaml"
    cfg.write_text(yaml.safe_dump({"fusions": ["attention", "concat"], "command_seeds": 1,
                                   "commands_per_fold": 10}))
    out = data["tmp"] / "run"
    ok("train", "--dataset", "native", "--data", data["dataset"], "--out", out, "--epochs", 2, "--config", cfg)
    return out


@pytest.fixture(scope="module")
def evaluated(run) -> dict[str, str]:
    """``mosaic evaluate category`` and ``mosaic evaluate fetch`` on the run (what the report
    shows)."""
    return {"category": ok("evaluate", "category", "--run", run), "fetch": ok("evaluate", "fetch", "--run", run)}


@pytest.fixture(scope="module")
def report(run, evaluated) -> dict:
    """``mosaic report RUN``, once: its exit code and output (each test asserts on what it
    needs)."""
    rc, out, err = cli("report", run)
    return {"rc": rc, "out": out, "err": err, "html": run / "report.html"}


@pytest.fixture(scope="module")
def model(run, data) -> Path:
    out = data["tmp"] / "model"
    ok("export", run, "--out", out)
    return out


# --- data and train
# -------------------------------------------------------------------------------------------

def test_data_check_reads_every_trial(data) -> None:
    out = ok("data", "check", "--dataset", "native", "--data", data["dataset"])
    for b in robot.BEHAVIORS:
        assert f"{b}: 45 of 45 trials usable" in out, out
    assert "mic" in out and "contact" in out and "cam" in out and "force" in out


def test_train_carries_the_datasets_catalog_folds_and_both_fusions(run) -> None:
    from mosaic.rundir import RunDir

    saved = json.loads((run / "config.json").read_text())["config"]
    assert saved["behaviors"] == robot.BEHAVIORS and saved["folds"] == [0, 1, 2]
    catalog = json.loads((run / "catalog.json").read_text())
    assert list(catalog["behaviors"]) == robot.BEHAVIORS
    assert catalog["property_types"] == robot.PROPERTY_TYPES and len(catalog["splits"]) == robot.FOLDS
    assert set(RunDir(run).methods()) == {"mosaic", "mosaic-w/o-sa"}


def test_train_behaviors_takes_the_datasets_names(data) -> None:
    out = data["tmp"] / "run-roll"
    ok("train", "--dataset", "native", "--data", data["dataset"], "--out", out, "--epochs", 2, "--behaviors", "roll")
    assert json.loads((out / "config.json").read_text())["config"]["behaviors"] == ["roll"]


def test_train_behaviors_interactive_is_the_datasets(data) -> None:
    out = data["tmp"] / "run-interactive"
    ok("train", "--dataset", "native", "--data", data["dataset"], "--out", out, "--epochs", 1, "--folds", "0",
       "--behaviors", "interactive")
    assert json.loads((out / "config.json").read_text())["config"]["behaviors"] == robot.BEHAVIORS


def test_train_refuses_a_behavior_and_a_fold_the_dataset_lacks(data) -> None:
    base = ["train", "--dataset", "native", "--data", data["dataset"], "--epochs", 2]
    rc, _, err = cli(*base, "--out", data["tmp"] / "run-bad-b", "--behaviors", "push")
    assert rc == 2 and "knock" in err and "crush" not in err, err  # the message lists the dataset's behaviors
    rc, _, err = cli(*base, "--out", data["tmp"] / "run-bad-f", "--folds", "3")  # folds 0, 1, 2
    assert rc == 2 and "3" in err, err


# --- evaluate
# -------------------------------------------------------------------------------------------------

def test_evaluate_category_prints_a_row_per_behavior(evaluated) -> None:
    rows = table_rows(evaluated["category"])
    labels = [r[0] for r in rows]
    assert "All behaviors" in labels, evaluated["category"]
    for b in robot.BEHAVIORS:
        assert any(names_behavior(label, b) for label in labels), f"no row for {b}:\n{evaluated['category']}"


def test_evaluate_fetch_scores_the_datasets_property_types(evaluated) -> None:
    levels = {r[4] for r in table_rows(evaluated["fetch"])}
    assert {f"L5/{t}" for t in robot.PROPERTY_TYPES} <= levels, levels
    assert not any(t in levels for t in ("L5/Color", "L5/Weight", "L5/Material"))
    conditions = {r[3] for r in table_rows(evaluated["fetch"])}
    assert "look" not in conditions and "interactive" in conditions  # no behavior of this robot only looks


def test_evaluate_fetch_condition_of_the_dataset(run, tmp_path) -> None:
    run = Path(shutil.copytree(run, tmp_path / "run"))  # each evaluation rewrites RUN/results/fetch.json
    out = ok("evaluate", "fetch", "--run", run, "--condition", "interactive")
    rows = table_rows(out)
    assert rows and {r[3] for r in rows} == {"interactive"}, out
    # this robot has no behavior outside 'interactive': 'look' is no condition of it, and saying so
    # beats an empty table
    rc, out, err = cli("evaluate", "fetch", "--run", run, "--condition", "look")
    assert rc == 2 and "interactive" in err, (rc, out, err)


def test_evaluate_behaviors(run, evaluated) -> None:
    rows = table_rows(ok("evaluate", "behaviors", "--run", run))
    assert rows and {r[0] for r in rows} >= {"category"}


# --- report
# ---------------------------------------------------------------------------------------------------

def _page(report: dict) -> str:
    """report.html without its embedded images (base64 could spell anything); asserts the report was
    written."""
    rc, out, err = report["rc"], report["out"], report["err"]
    assert rc == 0, f"mosaic report exited {rc}:\n{err[-4000:]}\n{out[-2000:]}"
    return re.sub(r"data:image/[a-z+]+;base64,[A-Za-z0-9+/=]+", "", report["html"].read_text())


def _section(page: str, start: str, end: str) -> str:
    return page[page.index(start):page.index(end, page.index(start))]


def test_report_shows_the_datasets_behaviors_and_property_types(report) -> None:
    page = _page(report)
    table_one = _section(page, "<h2>Table I", "<h2>Table II")
    for b in robot.BEHAVIORS:
        assert names_behavior(table_one, b), f"Table I has no row for {b}"
    for t in robot.PROPERTY_TYPES:
        assert t in page, f"the report never names {t}"
    assert any(f"by {t}" in page for t in robot.PROPERTY_TYPES), "no latent map by a property type of the dataset"


def test_report_shows_nothing_of_cy101(report) -> None:
    page = _page(report)
    assert not cy101_words(page), f"report.html names CY101's {cy101_words(page)}"


def test_report_chance_is_of_five_categories(report) -> None:
    page = _page(report)
    assert "chance 20%" in page, "the chance line is not 1 / 5 categories"
    assert "chance 5%" not in page  # CY101's 20 categories


def test_report_has_no_duplicate_condition_columns(report) -> None:
    # every behavior of this robot is interactive: 'interactive' and 'all' are the same condition
    page = _page(report)
    table_two = _section(page, "<h2>Table II", "</table>")
    header = re.findall(r"<th>([^<]*)</th>", table_two)
    assert not ({"interactive mosaic (ours)", "all mosaic (ours)"} <= set(header)), header


def svg_text(path: Path) -> str:
    """The words of a figure (the report writes SVG text as text)."""
    return " ".join(re.findall(r"<text[^>]*>([^<]*)</text>", path.read_text()))


def test_report_figures_show_the_datasets_behaviors_and_levels(report, run) -> None:
    _page(report)
    figures = run / "report"
    category = svg_text(figures / "category.svg")
    assert all(names_behavior(category, b) for b in robot.BEHAVIORS), f"category figure: {category}"
    fetch = svg_text(figures / "fetch.svg")
    assert all(t in fetch for t in robot.PROPERTY_TYPES), f"fetch figure: {fetch}"
    per_behavior = sorted(figures.glob("fetch_behaviors_*.svg"))
    assert per_behavior
    for svg in per_behavior:
        assert all(names_behavior(svg_text(svg), b) for b in robot.BEHAVIORS), f"{svg.name}: {svg_text(svg)}"
    named = {svg.name: cy101_words(svg_text(svg)) for svg in sorted(figures.glob("*.svg"))}
    assert not any(named.values()), {k: v for k, v in named.items() if v}


def test_report_writes_tables_md(report, run) -> None:
    _page(report)
    tables = run / "tables.md"
    assert tables.is_file(), "mosaic report wrote no tables.md"
    text = tables.read_text()
    assert all(names_behavior(text, b) for b in robot.BEHAVIORS) and "L5/Mass" in text
    assert not cy101_words(text), cy101_words(text)


def test_plot_latent_colours_by_a_dataset_property_type(run, data) -> None:
    png = data["tmp"] / "latent.png"
    out = ok("plot", "latent", run, "--behavior", "roll", "--color-by", "Hue", "--out", png)
    assert png.is_file() and "roll" in out


# --- describe and commands
# ------------------------------------------------------------------------------------

def test_describe_an_object_of_the_dataset(data, run) -> None:
    words = ("loofah", *robot.CATEGORIES["loofah"], "rough", "bouncy", "lightweight")  # its category, values
    texts = json.loads(ok("describe", "loofah_a", "--dataset", "native", "--data", data["dataset"], "-n", 5,
                          "--json"))
    assert sorted(texts) == sorted(robot.BEHAVIORS), texts
    assert all(0 < len(ts) <= 5 and all(any(w in t for w in words) for t in ts) for ts in texts.values()), texts
    out = ok("describe", "loofah_a", "--run", run, "--behavior", "roll", "-n", 3)
    assert out.strip() and "knock" not in out, out
    rc, _, err = cli("describe", "loofah_a", "--run", run, "--behavior", "push")
    assert rc == 2 and "roll" in err, err


def test_commands_generate_for_a_property_type_of_the_dataset(data, run) -> None:
    for source in (["--dataset", "native", "--data", data["dataset"]], ["--run", run]):
        f = data["tmp"] / f"mass-{len(source)}.yaml"
        out = ok("commands", "generate", "--level", 5, "--property-type", "Mass", "-n", 4, "--out", f, *source)
        assert "L5/Mass" in out
        doc = yaml.safe_load(f.read_text())
        assert sorted(doc) == [f"fold_{k}" for k in range(robot.FOLDS)], sorted(doc)
        assert re.search(r"heavy|light|weighty", f.read_text())
    rc, _, err = cli("commands", "generate", "--level", 5, "--property-type", "Weight", "--out",
                     data["tmp"] / "w.yaml", "--run", run)
    assert rc == 2 and "Mass" in err and "Deformability" not in err, err


# --- fetch and export
# ----------------------------------------------------------------------------------------

def test_fetch_with_the_run(run) -> None:
    for cond in ("interactive", "all"):
        res = json.loads(ok("fetch", "--run", run, "--objects", "loofah_a,pebble_a", HEAVY, "--json",
                            "--condition", cond))
        assert {r["object"] for r in res["ranking"]} == {"loofah_a", "pebble_a"}
        assert all(set(r["behaviors"]) == set(robot.BEHAVIORS) for r in res["ranking"]), res


def test_export_writes_a_model_per_behavior(model) -> None:
    for b in robot.BEHAVIORS:
        assert (model / b / "model.safetensors").is_file() and (model / b / "README.md").is_file()
    card = (model / "roll" / "README.md").read_text()
    assert "Hue" in card and not cy101_words(card), cy101_words(card)


def _ranks_the_new_objects(out: str) -> None:
    res = json.loads(out)
    assert [r["object"] for r in res["ranking"]] != [] and {r["object"] for r in res["ranking"]} == set(
        robot.NEW_OBJECTS), res
    assert all(set(r["behaviors"]) == set(robot.BEHAVIORS) for r in res["ranking"]), res
    totals = [r["total"] for r in res["ranking"]]
    assert totals == sorted(totals, reverse=True)


def test_fetch_with_the_model_ranks_new_objects_command_last(model, data) -> None:
    """The documented form: ``mosaic fetch --model DIR --trials PATH... "bring ..."``; one new
    object is of a category never trained on, and the folder has no splits."""
    _ranks_the_new_objects(ok("fetch", "--model", model, "--trials", data["new"], HEAVY, "--json"))


def test_fetch_with_the_model_ranks_new_objects_command_first(model, data) -> None:
    _ranks_the_new_objects(ok("fetch", HEAVY, "--model", model, "--trials", data["new"], "--json"))


# --- help
# -----------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("command", [["train"], ["evaluate", "category"], ["evaluate", "fetch"], ["fetch"],
                                     ["report"], ["describe"], ["commands", "generate"], ["export"]])
def test_help_names_nothing_of_cy101(command) -> None:
    import mosaic

    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(mosaic.__file__).parents[1]),
                                                        os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-m", "mosaic", *command, "--help"], capture_output=True, text=True,
                          env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    text = " ".join(done.stdout.split())  # argparse wraps lines
    said = [p for p in ("all 5", "all 10", "9 behaviors", "(10)", "push", "tap,", "Weight)", "Material",
                        "ball_base", "cup_blue") if p in text]
    assert not said, f"mosaic {' '.join(command)} --help says {said}:\n{done.stdout}"
