"""Models on the Hub, without a network: a bundle saved with ``save_pretrained`` loads from its folder
and from a Hub cache laid out as ``huggingface_hub`` lays it out (offline, by branch and by commit)
with the same representations; ``push`` uploads exactly the bundle's files (a fake ``HfApi`` that
selects files as ``upload_folder`` does); the model card's YAML block holds the run's numbers."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from fakes import fake_encoders_registered
from huggingface_hub import ModelCard
from huggingface_hub.utils import filter_repo_objects

import mosaic
from mosaic.artifacts import export_model, load_model, push
from mosaic.cli import main
from mosaic.config import DatasetConfig, ModelConfig, ProbeConfig, RunConfig, TrainConfig
from mosaic.data.synthetic.robot import write_robot_dataset
from mosaic.pipeline import train_run
from mosaic.rundir import RunDir
from mosaic.tasks.category import evaluate_category
from mosaic.tasks.fetch import evaluate_fetch

COMMIT = "0123456789abcdef0123456789abcdef01234567"


@pytest.fixture(scope="module", autouse=True)
def _fake_encoders():
    with fake_encoders_registered():
        yield


@pytest.fixture(scope="module")
def robot_run(tmp_path_factory) -> Path:
    """A run on the synthetic robot (not CY101): squeeze and slide, fold 0, evaluated."""
    tmp = tmp_path_factory.mktemp("hub")
    data = write_robot_dataset(tmp / "data", objects_per_category=3, trials=3, vision_encoder="raw-fake-vision")
    cfg = RunConfig(out=str(tmp / "run"), dataset=DatasetConfig(layout="native", root=str(data)), folds=[0],
                    fusions=["attention"], probes=["linear"], probe=ProbeConfig(epochs=3), command_seeds=1,
                    commands_per_fold=3,
                    train=TrainConfig(epochs=2, n_descriptions=2, model=ModelConfig(
                        dim=8, hidden=16, encoder_options={"wrench": {"width": 4}})))
    train_run(cfg, progress=False)
    evaluate_category(cfg.out)
    evaluate_fetch(cfg.out)
    return Path(cfg.out)


@pytest.fixture(scope="module")
def bundle(robot_run, tmp_path_factory) -> Path:
    return export_model(robot_run, tmp_path_factory.mktemp("export") / "model", fold=0)


def _reps(model) -> dict[str, np.ndarray]:
    """Each behavior's unified representations of the same random inputs."""
    rng = np.random.default_rng(0)
    out = {}
    for b, unit in model.units.items():
        inputs = {m: rng.normal(size=(4, *unit.input_shapes[m])).astype(np.float32) for m in unit.modalities}
        out[b] = unit.embed_inputs(inputs)
    return out


def _files(root: Path) -> set[str]:
    return {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()}


EXPECTED = {"bundle.json", "README.md", *(f"{b}/{f}" for b in ("squeeze", "slide")
                                         for f in ("config.json", "model.safetensors", "README.md"))}


def test_save_pretrained_writes_the_bundle_alone_and_it_loads_the_same(bundle, tmp_path) -> None:
    (bundle / ".cache").mkdir(exist_ok=True)
    (bundle / ".cache" / "features.npy").write_bytes(b"x")
    original = load_model(bundle)
    out = original.save_pretrained(tmp_path / "saved")
    assert _files(out) == EXPECTED  # no caches, no locks, no staging folders
    assert not any(p.is_dir() and p.name.startswith(".saved") for p in tmp_path.iterdir())  # staged, renamed
    again = mosaic.load_model(out)
    for b, reps in _reps(original).items():
        np.testing.assert_allclose(_reps(again)[b], reps, atol=1e-6)
    with pytest.raises(ValueError, match="the bundle's own folder"):
        again.save_pretrained(out)


def _hub_cache(bundle: Path, cache: Path, repo: str = "lab/robot-mosaic") -> Path:
    """``cache`` laid out as the Hub cache holds ``repo`` at ``COMMIT`` on ``main``."""
    top = cache / f"models--{repo.replace('/', '--')}"
    shutil.copytree(bundle, top / "snapshots" / COMMIT)
    (top / "refs").mkdir()
    (top / "refs" / "main").write_text(COMMIT)
    return top / "snapshots" / COMMIT


def test_load_model_from_a_hub_cache_offline_by_branch_and_commit(bundle, tmp_path) -> None:
    snapshot = _hub_cache(bundle, tmp_path / "hub")
    want = _reps(load_model(bundle))
    for revision in (None, "main", COMMIT):
        model = load_model("lab/robot-mosaic", revision=revision, cache_dir=tmp_path / "hub", local_files_only=True)
        assert model.path == snapshot
        for b, reps in _reps(model).items():
            np.testing.assert_allclose(reps, want[b], atol=1e-6)
    with pytest.raises(FileNotFoundError, match=r"revision v2 of the Hub repository lab/robot-mosaic is not in the "
                                                r"Hub cache .*hub; allow downloads \(local_files_only=False\)"):
        load_model("lab/robot-mosaic", revision="v2", cache_dir=tmp_path / "hub", local_files_only=True)
    with pytest.raises(FileNotFoundError, match="lab/elsewhere: no folder of that name here"):
        load_model("lab/elsewhere", cache_dir=tmp_path / "hub", local_files_only=True)
    with pytest.raises(ValueError, match="is a local folder; revision applies to a Hub repository"):
        load_model(bundle, revision="main")


class FakeHub:
    """``HfApi``'s calls ``push`` makes, recorded; ``upload_folder`` copies the files it would upload
    (``huggingface_hub``'s own selection by ``allow_patterns``/``ignore_patterns``) into ``root/repo``."""

    def __init__(self, root: Path) -> None:
        self.root, self.calls = root, []

    def create_repo(self, repo_id, **kw):
        self.calls.append(("create_repo", repo_id, kw))

    def create_branch(self, repo_id, **kw):
        self.calls.append(("create_branch", repo_id, kw))

    def upload_folder(self, *, repo_id, folder_path, allow_patterns=None, ignore_patterns=None, **kw):
        folder = Path(folder_path)
        chosen = list(filter_repo_objects(sorted(_files(folder)), allow_patterns=allow_patterns,
                                          ignore_patterns=ignore_patterns))
        for rel in chosen:
            (self.root / repo_id / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(folder / rel, self.root / repo_id / rel)
        self.calls.append(("upload_folder", repo_id, {**kw, "files": set(chosen)}))
        return "commit"


def test_push_uploads_exactly_the_bundle(bundle, tmp_path) -> None:
    (bundle / ".model.export-lock").write_text("")  # what a folder may hold beside the bundle
    (bundle / "squeeze" / "__pycache__").mkdir(exist_ok=True)
    (bundle / "squeeze" / "__pycache__" / "x.pyc").write_bytes(b"x")
    hub = FakeHub(tmp_path / "hub")
    assert push(bundle, "lab/robot-mosaic", api=hub, revision="v1", private=True, commit_message="first") == "commit"
    assert [c[0] for c in hub.calls] == ["create_repo", "create_branch", "upload_folder"]
    assert hub.calls[0][2] == {"private": True, "exist_ok": True, "repo_type": "model"}
    assert hub.calls[1][2] == {"branch": "v1", "exist_ok": True, "repo_type": "model"}
    upload = hub.calls[2][2]
    assert upload["files"] == EXPECTED and (upload["revision"], upload["commit_message"]) == ("v1", "first")
    uploaded = load_model(tmp_path / "hub" / "lab" / "robot-mosaic")
    for b, reps in _reps(load_model(bundle)).items():
        np.testing.assert_allclose(_reps(uploaded)[b], reps, atol=1e-6)


def test_push_of_a_run_exports_it_first_and_the_cli_names_the_repo(robot_run, tmp_path, monkeypatch, capsys) -> None:
    hub = FakeHub(tmp_path / "hub")
    push(robot_run, "lab/from-run", api=hub)
    assert [c[0] for c in hub.calls] == ["create_repo", "upload_folder"]  # no branch: main
    assert hub.calls[1][2]["files"] == EXPECTED and hub.calls[1][2]["revision"] is None
    assert hub.calls[1][2]["commit_message"] == "Upload mosaic model mosaic (squeeze, slide)"
    import huggingface_hub

    monkeypatch.setattr(huggingface_hub, "HfApi", lambda token=None: hub)
    assert main(["push", str(robot_run / "nothing"), "lab/x"]) == 2
    assert "is neither a model folder (bundle.json) nor a run directory (config.json)" in capsys.readouterr().err
    assert main(["push", str(robot_run), "lab/cli", "--commit-message", "from the CLI"]) == 0
    assert "lab/cli" in capsys.readouterr().err and _files(tmp_path / "hub" / "lab" / "cli") == EXPECTED
    assert 'mosaic.load_model("lab/cli")' in ModelCard.load(tmp_path / "hub" / "lab" / "cli" / "README.md").text


def test_the_model_card_has_the_hub_metadata_with_the_runs_numbers(bundle, robot_run) -> None:
    card = ModelCard.load(bundle / "README.md")
    data = card.data.to_dict()
    run = RunDir(robot_run)
    name = run.catalog().name
    assert data["library_name"] == "mosaic" and data["datasets"] == [name] and data["metrics"] == ["accuracy"]
    assert {"robotics", "multimodal", "interactive-perception", "camera", "wrench"} <= set(data["tags"])
    category, fetch = run.read_rows("category"), [r for r in run.read_rows("fetch") if r["wording"] == "original"]
    assert {r["behavior"] for r in category} == {"squeeze", "slide", "all"} and fetch
    want = {f"category accuracy, {r['behavior']} (linear probe, {r['features']} features)": round(r["mean"], 4)
            for r in category}
    want |= {f"fetch accuracy, {r['level']} ({r['condition']})": round(r["target"], 4) for r in fetch}
    got = {r.metric_name: r.metric_value for r in card.data.eval_results}
    assert got == want and len(got) == len(category) + len(fetch)
    assert all(r.metric_type == "accuracy" and r.dataset_name == name for r in card.data.eval_results)
    assert data["model-index"][0]["name"] == f"mosaic ({name})"
    assert 'mosaic.load_model("USER/REPO")' in card.text and "| squeeze |" in card.text
