"""A bundle's model card, ``README.md`` at its top: the Hub's YAML metadata block (``library_name``,
``tags``, ``datasets``, ``metrics``, ``model-index`` with the run's numbers), built and checked with
``huggingface_hub.ModelCard``/``ModelCardData``/``EvalResult``, then the text a model page shows.

The ``model-index`` holds one result per number the run measured for the exported method:
category-recognition accuracy per behavior and for ``all`` behaviors combined (each probe, mean over
the evaluated folds, percent) and zero-shot fetch accuracy (target selection rate, percent) per
command level and condition, the commands as generated (``wording: original``). """

from __future__ import annotations

import re

#: the tags every mosaic model card carries; the dataset's modalities are added
TAGS = ("mosaic", "robotics", "multimodal", "interactive-perception")


def tag_of(name: str) -> str:
    """``name`` as a Hub tag: lower case, runs of anything but letters, digits, ``.``, ``_`` and
    ``-`` as one ``-``."""
    return re.sub(r"[^a-z0-9._-]+", "-", str(name).lower()).strip("-") or "unnamed"


def _cell(text) -> str:
    """Text for a Markdown table cell or heading (names from the data): ``|``, backticks, ``*``,
    ``_`` and ``<`` escaped."""
    return re.sub(r"([|`*_<\\\[\]])", r"\\\1", str(text))


def eval_results(metrics: list[dict], dataset: str, method: str) -> list:
    """``huggingface_hub.EvalResult``s of ``method``'s result rows (``CategoryRow``/``FetchRow`` JSON,
    each with ``task``: ``category`` or ``fetch``); ``dataset`` is the catalog's name."""
    from huggingface_hub import EvalResult

    out = []
    for r in metrics:
        if r.get("method") != method:
            continue
        if r.get("task") == "category":
            read = f", {r['features']} features" if r.get("features") else ""
            out.append(EvalResult(task_type="robotics", task_name="Object category recognition",
                                  dataset_type=tag_of(dataset), dataset_name=dataset, metric_type="accuracy",
                                  metric_value=round(float(r["mean"]), 4),
                                  metric_name=f"category accuracy, {r['behavior']} ({r['probe']} probe{read})"))
        elif r.get("task") == "fetch" and r.get("wording", "original") == "original":
            out.append(EvalResult(task_type="robotics", task_name="Zero-shot fetch", dataset_type=tag_of(dataset),
                                  dataset_name=dataset, metric_type="accuracy",
                                  metric_value=round(float(r["target"]), 4),
                                  metric_name=f"fetch accuracy, {r['level']} ({r['condition']})"))
    return out


def bundle_card(doc: dict, units: dict[str, dict], metrics: list[dict]) -> str:
    """The ``README.md`` of a bundle.

    Args:
        doc: the bundle's ``bundle.json`` (method, fold, behaviors, catalog, text encoder; ``centring``
            where fetch is scored centred).
        units: each behavior's unit ``config.json`` (modalities, input shapes, frozen encoders,
            training settings).
        metrics: the run's result rows of any method (only ``doc["method"]``'s are shown), each with
            ``task``; empty: a card without results.

    Returns:
        The card's text: the YAML block between ``---`` lines, then Markdown. It parses with
        ``huggingface_hub.ModelCard`` (checked here: a malformed block raises ValueError).
    """
    from huggingface_hub import ModelCard, ModelCardData

    catalog, method = doc["catalog"], doc["method"]
    dataset = str(catalog.get("name") or "dataset")
    modalities = list(dict.fromkeys(m for u in units.values() for m in u.get("modalities", [])))
    results = eval_results(metrics, dataset, method)
    data = ModelCardData(library_name="mosaic", pipeline_tag="robotics", datasets=[dataset], metrics=["accuracy"],
                         tags=list(dict.fromkeys([*TAGS, *(tag_of(m) for m in modalities)])),
                         model_name=f"{method} ({dataset})", eval_results=results or None)
    card = ModelCard(f"---\n{data.to_yaml()}\n---\n\n{_body(doc, units, results, dataset)}")
    return str(card)


def _body(doc: dict, units: dict[str, dict], results: list, dataset: str) -> str:
    text = doc["text_encoder"]
    lines = [f"# {_cell(doc['method'])}: unified multi-sensory object representations ({_cell(dataset)})", "",
             f"MOSAIC models (one per behavior) trained with [mosaic](https://pypi.org/project/mosaic-multisensory/) "
             f"on **{_cell(dataset)}**, fold {doc['fold']}: each maps what a robot senses while it interacts with "
             f"an object into the space of the text encoder `{_cell(text['id'])}` ({text['dim']}-d), where "
             "objects are recognised and fetched by what is said about them.", "",
             "```python", "import mosaic", "", 'model = mosaic.load_model("USER/REPO")  # or a local folder',
             "embedded = model.embed(\"TRIALS_FOLDER\")  # new objects' trials, recorded as the dataset was",
             'ranking = mosaic.fetch("bring an object that is heavy", embedded, model)', "```", "",
             "## Behaviors", "", "| behavior | inputs (modality: model input, frozen encoder) | training objects |",
             "|---|---|---|"]
    for b, u in units.items():
        inputs = []
        for m in u.get("modalities", []):
            enc = u.get("frozen_encoders", {}).get(m)
            shape = "x".join(map(str, u.get("input_shapes", {}).get(m, [])))
            inputs.append(f"{_cell(m)}: {shape}" + (f", {_cell(enc['id'])}" if enc else ""))
        lines.append(f"| {_cell(b)} | {'; '.join(inputs)} | {len(u.get('training_objects', []))} |")
    first = next(iter(units.values()), {})
    tr, model = first.get("train", {}), first.get("model", {})
    if tr:
        lines += ["", "## Training", "",
                  f"Fusion {_cell(model.get('fusion'))}, dim {model.get('dim')}; {tr.get('epochs')} epochs, batch "
                  f"{tr.get('batch_size')}, lr {tr.get('lr')}, loss {_cell(tr.get('loss'))}, descriptions "
                  f"{_cell(tr.get('descriptions_recipe'))}, seed {tr.get('seed')}."]
    if doc.get("centring"):
        lines += ["", "Fetch is scored centred, as the run scored it: `bundle.json` carries the fold's mean training "
                  "target per behavior and the mean generic-command embedding."]
    lines += ["", "## Results of the run", ""]
    if results:
        lines += ["| task | metric | value (%) |", "|---|---|---|"]
        lines += [f"| {r.task_name} | {_cell(r.metric_name)} | {r.metric_value} |" for r in results]
    else:
        lines.append("(not evaluated)")
    return "\n".join(lines) + "\n"
