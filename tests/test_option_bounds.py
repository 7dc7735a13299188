"""Options with no sane upper bound ended in MemoryError/RuntimeError tracebacks (``--descriptions
10^8``, ``--command-seeds 10^9``, ``--dim 10^8``); ``evaluate fetch --command-seeds 0`` (or -5)
scored as 1; ``--device cuda`` on a CPU-only torch wrote ``config.json`` before failing. Each is now
a one-line error naming the option or the device, before anything is written."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from mosaic.cli import main
from mosaic.config import ConfigError, ModelConfig, RunConfig, TrainConfig

TINY = ["--behaviors", "tap", "--folds", "0", "--epochs", "1", "--dim", "16", "--descriptions", "2"]


def _error(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    rc = main(list(argv))
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert lines[-1].startswith("mosaic: error:") and "Traceback" not in err
    return lines[-1]


@pytest.mark.parametrize(("cfg", "message"), [
    (RunConfig(out="r", train=TrainConfig(n_descriptions=10**8)), "train.n_descriptions must be in 1..1000"),
    (RunConfig(out="r", command_seeds=10**9), "command_seeds must be in 1..100"),
    (RunConfig(out="r", commands_per_fold=10**9), "commands_per_fold must be in 1..10000"),
    (RunConfig(out="r", train=TrainConfig(model=ModelConfig(dim=10**8))), "train.model.dim must be in 1..4096"),
    (RunConfig(out="r", train=TrainConfig(model=ModelConfig(hidden=10**8))),
     "train.model.hidden must be in 1..16384"),
])
def test_huge_sizes_are_config_errors_naming_the_option(cfg: RunConfig, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        cfg.validate()


@pytest.mark.parametrize(("flags", "message"), [
    (["--descriptions", str(10**8)], "train.n_descriptions must be in 1..1000, got 100000000"),
    (["--command-seeds", str(10**9)], "command_seeds must be in 1..100, got 1000000000"),
    (["--dim", str(10**8)], "train.model.dim must be in 1..4096, got 100000000"),
    (["--commands-per-fold", str(10**9)], "commands_per_fold must be in 1..10000, got 1000000000"),
    (["--command-seeds", "0"], "command_seeds must be in 1..100, got 0"),
    (["--command-seeds", "-5"], "command_seeds must be in 1..100, got -5"),
])
def test_huge_options_on_the_command_line_are_refused_before_anything_is_written(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, real_data: Path, flags: list[str], message: str) -> None:
    out = tmp_path / "run"
    err = _error(capsys, "train", "--data", str(real_data), "--out", str(out), *TINY, *flags)
    assert message in err
    assert not out.exists()


@pytest.mark.skipif(torch.cuda.is_available(), reason="this torch sees a CUDA GPU")
@pytest.mark.parametrize("device", ["cuda", "cuda:1"])
def test_a_cuda_device_on_a_cpu_only_torch_is_refused_before_anything_is_written(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, real_data: Path, device: str) -> None:
    out = tmp_path / "run"
    err = _error(capsys, "train", "--data", str(real_data), "--out", str(out), *TINY, "--device", device)
    assert f"device {device!r} asked for, but torch sees no CUDA GPU" in err
    assert not out.exists()  # config.json was written before the failure


@pytest.mark.skipif(getattr(torch.backends, "mps", None) is not None and torch.backends.mps.is_available(),
                    reason="this machine has MPS")
def test_mps_on_a_machine_without_it_is_refused_before_anything_is_written(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, real_data: Path) -> None:
    out = tmp_path / "run"
    err = _error(capsys, "train", "--data", str(real_data), "--out", str(out), *TINY, "--device", "mps")
    assert "device 'mps' asked for, but torch sees no Apple MPS device" in err
    assert not out.exists()


@pytest.fixture(scope="module")
def trained(tmp_path_factory, real_data: Path) -> Path:
    out = tmp_path_factory.mktemp("bounds") / "run"
    assert main(["train", "--data", str(real_data), "--out", str(out), *TINY, "--fusion", "concat",
                 "--device", "cpu", "--workers", "1"]) == 0
    return out


@pytest.mark.parametrize("seeds", ["0", "-5", "101"])
def test_evaluate_fetch_refuses_command_seeds_out_of_range(capsys: pytest.CaptureFixture[str], trained: Path,
                                                           seeds: str) -> None:
    """``--command-seeds 0/-5`` was scored as 1 command set, and saved as given."""
    capsys.readouterr()
    err = _error(capsys, "evaluate", "fetch", "--run", str(trained), "--command-seeds", seeds)
    assert f"command_seeds must be in 1..100, got {seeds}" in err
    assert not list(trained.glob("results/fetch*"))  # nothing scored, nothing saved
