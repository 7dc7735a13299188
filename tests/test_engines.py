"""Engines: a Ray run equals the local run bit for bit, done units are not resubmitted, a killed
worker's task is retried, and a missing Ray says which extra to install. Ray runs locally, started
here with 2 CPUs."""

from __future__ import annotations

import dataclasses
import os
import sys

import numpy as np
import pytest
import ray
import ray.cloudpickle
from fakes import exit_unless_in

from mosaic import engines
from mosaic.config import ComputeConfig, DatasetConfig, ModelConfig, RunConfig, TrainConfig
from mosaic.engines import (
    LocalEngine,
    RayEngine,
    auto_workers,
    make_engine,
    require_ray,
    usable_cores,
    worker_cap,
)
from mosaic.pipeline import train_run
from mosaic.rundir import RunDir
from mosaic.tasks.category import evaluate_category

ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import this test module


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def _tiny(out, data, engine: str, text_cache) -> RunConfig:
    """``--behaviors tap,push --folds 0 --epochs 1 --dim 16 --descriptions 2`` on the real
    features."""
    return RunConfig(out=str(out), dataset=DatasetConfig(root=str(data)), fusions=["attention"], folds=[0],
                     behaviors=["tap", "push"], text_cache=str(text_cache), probes=["linear"],
                     train=TrainConfig(model=ModelConfig(dim=16), epochs=1, n_descriptions=2),
                     compute=ComputeConfig(device="cpu", engine=engine))


def _unit_files(run: RunDir) -> dict[str, bytes]:
    return {str(p.relative_to(run.root)): p.read_bytes() for p in sorted((run.root / "methods").rglob("fold*/*"))}


def test_ray_run_is_bit_identical_to_local_and_resumes(local_ray, real_data, tmp_path) -> None:
    local = train_run(_tiny(tmp_path / "local", real_data, "local", tmp_path / "text"), progress=False)
    remote = train_run(_tiny(tmp_path / "ray", real_data, "ray", tmp_path / "text"), progress=False)
    files = _unit_files(local)
    assert len(files) == 6 and files == _unit_files(remote)  # npz, safetensors, json of tap and push

    push = remote.unit("mosaic", 0, "push").with_suffix(".npz")
    tap = remote.unit("mosaic", 0, "tap").with_suffix(".npz")
    push.unlink()
    tap_mtime = tap.stat().st_mtime_ns
    train_run(_tiny(tmp_path / "ray", real_data, "ray", tmp_path / "text"), progress=False)
    assert tap.stat().st_mtime_ns == tap_mtime  # done: not resubmitted
    assert _unit_files(remote) == files  # the missing unit trained again, identically

    compute = ComputeConfig(device="cpu", engine="ray")
    assert evaluate_category(remote.root, compute=compute) == evaluate_category(local.root)


def test_ray_tasks_send_their_epochs_to_the_trackers_here(local_ray, real_data, tmp_path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tiny = _tiny(tmp_path / "ray", real_data, "ray", tmp_path / "text")
    cfg = dataclasses.replace(tiny, train=dataclasses.replace(tiny.train, epochs=2),
                              log=[f"tensorboard:{tmp_path / 'tb'}"])
    run = train_run(cfg, progress=False)
    for b in ("tap", "push"):  # the trackers are in this process: what they hold came through Ray's queue
        acc = EventAccumulator(str(tmp_path / "tb" / "mosaic" / b / "fold0"))
        acc.Reload()
        history = run.unit_info("mosaic", 0, b).history
        assert [(e.step, e.value) for e in acc.Scalars("temperature")] == [
            (r["epoch"], pytest.approx(r["temperature"], rel=1e-6)) for r in history] and len(history) == 2


def _dies_once(marker: str, x: int) -> tuple[int, int]:
    """Kills its worker process the first time it runs (a lost node, an OOM kill), then works."""
    if not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(1)
    return x * x, os.getpid()


def test_a_killed_worker_is_retried(local_ray, tmp_path) -> None:
    marker = str(tmp_path / "died")
    out = dict(RayEngine().map(_dies_once, [(marker, 3), (marker, 4)]))
    assert os.path.exists(marker)
    assert {i: v[0] for i, v in out.items()} == {0: 9, 1: 16}
    assert all(v[1] != os.getpid() for v in out.values())  # ran in workers, not here


def test_local_engine_maps_in_order() -> None:
    assert list(LocalEngine().map(pow, [(2, 3), (3, 2)])) == [(0, 8), (1, 9)]
    assert isinstance(make_engine(ComputeConfig()), LocalEngine)
    # not parallel: in this process, whatever the workers
    assert dict(LocalEngine(workers=2).map(os.getpid, [(), ()])) == {0: os.getpid(), 1: os.getpid()}


def test_local_workers_run_calls_in_other_processes() -> None:
    out = dict(LocalEngine(workers=2).map(os.getpid, [(), (), ()], parallel=True))
    assert sorted(out) == [0, 1, 2] and os.getpid() not in out.values()
    assert dict(LocalEngine(workers=2).map(pow, [(2, 5), (3, 3)], parallel=True)) == {0: 32, 1: 27}
    assert make_engine(ComputeConfig(device="cpu", workers=2)).workers == min(2, worker_cap()[0])
    assert make_engine(ComputeConfig(device="cpu")).workers == 1  # auto, outside the command line: one process
    with auto_workers():  # the command line: one per core
        assert make_engine(ComputeConfig(device="cpu")).workers == worker_cap()[0] <= usable_cores()


@pytest.mark.parametrize("asked", [3, 60, 1000])
def test_workers_are_capped_by_cores_and_memory_and_the_cap_is_said_once(monkeypatch, capsys, asked) -> None:
    """``--workers 60`` on 2 cores started 61 processes (12.7 GB, nothing trained) and 1000 was
    accepted: at most one per usable core and per ``WORKER_MEMORY`` of available memory, the capped
    number said on stderr once."""
    monkeypatch.setattr(engines, "usable_cores", lambda: 2)
    monkeypatch.setattr(engines, "available_memory", lambda: 64 << 30)
    monkeypatch.setattr(engines, "_REPORTED", set())
    assert [make_engine(ComputeConfig(device="cpu", workers=asked)).workers for _ in range(3)] == [2, 2, 2]
    err = capsys.readouterr().err.splitlines()
    assert err == [f"mosaic: --workers {asked}: 2 local workers (2 usable cores)"]
    assert make_engine(ComputeConfig(device="cpu", workers=2)).workers == 2 and not capsys.readouterr().err
    monkeypatch.setattr(engines, "available_memory", lambda: 3 << 29)  # 1.5 GiB: one worker of 1 GiB
    assert make_engine(ComputeConfig(device="cpu", workers=asked)).workers == 1
    assert "1.5 GiB of memory available, 1 GiB a worker" in capsys.readouterr().err
    with auto_workers():  # one per core is capped by memory too
        assert make_engine(ComputeConfig(device="cpu")).workers == 1
    monkeypatch.setattr(engines, "available_memory", lambda: None)  # unknown: cores only
    assert make_engine(ComputeConfig(device="cpu", workers=asked)).workers == 2


def test_workers_started_ahead_serve_every_map_of_the_block() -> None:
    """``started``: the workers exist before the first map (their start overlaps the caller's work)
    and the same processes serve every parallel map inside the block; after it, a map starts its
    own."""
    import multiprocessing

    engine = LocalEngine(workers=2)
    with engine.started(imports=("mosaic.pipeline",)):
        ahead = {p.pid for p in multiprocessing.active_children()}
        assert len(ahead) >= 2  # started before any map
        first = set(dict(engine.map(os.getpid, [()] * 6, parallel=True)).values())
        second = set(dict(engine.map(os.getpid, [()] * 6, parallel=True)).values())
        assert first <= ahead and second <= ahead and os.getpid() not in first | second
        assert dict(engine.map(pow, [(2, 5), (3, 3)], parallel=True)) == {0: 32, 1: 27}
    after = set(dict(engine.map(os.getpid, [()] * 4, parallel=True)).values())
    assert not after & ahead
    with LocalEngine(workers=1).started():  # one worker: nothing to start, calls run here
        assert not multiprocessing.active_children()


_PARENT = """
import os, signal, sys, time
from pathlib import Path
from mosaic.engines import LocalEngine

def report_and_sleep(path):
    Path(path).write_text(str(os.getpid()))
    time.sleep(600)  # a long call, as a training unit is

if __name__ == "__main__":
    pidfile = Path(sys.argv[1])
    with LocalEngine(workers=2).started() as engine:
        engine.submit(report_and_sleep, str(pidfile))
        while not pidfile.exists():
            time.sleep(0.1)
        os.kill(os.getpid(), signal.SIGKILL)  # killed as `kill -9` would: no cleanup runs here
"""


def test_workers_end_when_the_run_that_started_them_is_killed(tmp_path) -> None:
    """A killed run leaves no worker computing on: each watches its parent (before, they kept the
    cores)."""
    import subprocess
    import time

    script, pidfile = tmp_path / "parent.py", tmp_path / "worker.pid"
    script.write_text(_PARENT)
    proc = subprocess.run([sys.executable, str(script), str(pidfile)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == -9, proc.stderr[-2000:]
    worker = int(pidfile.read_text())
    deadline = time.time() + 15
    while time.time() < deadline and _alive(worker):
        time.sleep(0.2)
    assert not _alive(worker)


_KILLED_WHILE_STARTING = """
import multiprocessing, os, signal, sys, time
from pathlib import Path
from mosaic.engines import LocalEngine
from mosaic.registry import LOSSES

if __name__ == "__main__":  # a worker re-imports this module, as light as the mosaic command
    import slow_plugin

    LOSSES.register("slow", slow_plugin.loss)  # a plugin: unpickled in each worker, importing its slow module
    os.environ["SLOW_PLUGIN_IMPORT"] = "30"  # in the workers, as heavy as torch on a loaded machine
    with LocalEngine(workers=2).started() as engine:
        pids = [p.pid for p in multiprocessing.active_children()]
        Path(sys.argv[1]).write_text(" ".join(map(str, pids)))
        while len(list(Path(sys.argv[1]).parent.glob("importing.*"))) < len(pids):
            time.sleep(0.01)  # every worker in its heavy imports: still starting
        os.kill(os.getpid(), signal.SIGKILL)  # killed as `kill -9` would: no cleanup runs here
"""

_SLOW_PLUGIN = """
import os, time
from pathlib import Path

if os.environ.get("SLOW_PLUGIN_IMPORT"):
    Path(__file__).with_name(f"importing.{os.getpid()}").touch()
    time.sleep(float(os.environ["SLOW_PLUGIN_IMPORT"]))


def loss(*args):
    return 0.0
"""


def test_workers_still_starting_end_within_two_seconds_of_a_killed_parent(tmp_path) -> None:
    """The parent watch starts before the heavy imports (torch, the plugins' modules): workers
    killed while still starting outlived their parent by 4-110 s, the watch then starting only after
    them."""
    import subprocess
    import time

    script, pidfile = tmp_path / "parent.py", tmp_path / "workers.pid"
    script.write_text(_KILLED_WHILE_STARTING)
    (tmp_path / "slow_plugin.py").write_text(_SLOW_PLUGIN)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), *sys.path])}
    with open(tmp_path / "stderr", "w") as err:  # not a pipe: the workers would hold it open, run would wait
        proc = subprocess.run([sys.executable, str(script), str(pidfile)], stdout=subprocess.DEVNULL, stderr=err,
                              timeout=120, env=env, cwd=tmp_path)
    killed = time.time()
    assert proc.returncode == -9, (tmp_path / "stderr").read_text()[-2000:]
    pids = [int(p) for p in pidfile.read_text().split()]
    assert len(pids) == 2
    while time.time() < killed + 2 and any(map(_alive, pids)):
        time.sleep(0.05)
    assert not any(map(_alive, pids)), f"workers {[p for p in pids if _alive(p)]} outlived their parent by 2 s"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (exited, not yet reaped by its new parent) counts as ended
        return open(f"/proc/{pid}/stat").read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def test_submit_runs_in_a_started_worker_else_here(local_ray) -> None:
    import time

    with LocalEngine(workers=2).started() as engine:
        pids = [engine.submit(os.getpid) for _ in range(3)]
        assert os.getpid() not in {p() for p in pids}
        slow = engine.submit(time.sleep, 1.0)
        assert not slow.done() and slow() is None and slow.done()
        failing = engine.submit(int, "x")
        with pytest.raises(ValueError, match="invalid literal"):  # a worker's error reaches the caller
            failing()
        killed = engine.submit(exit_unless_in, os.getpid())  # its worker dies: the call is redone here
        assert killed() == os.getpid() and killed.done()
        assert engine.submit(os.getpid)() == os.getpid()  # the workers are gone: later calls run here
    for engine in (LocalEngine(workers=2), LocalEngine(workers=1), RayEngine()):  # not started; Ray: this machine
        calls: list[int] = []
        pid = engine.submit(lambda seen: seen.append(1) or os.getpid(), calls)
        assert calls == [] and not pid.done()
        assert pid() == os.getpid() and pid() == os.getpid() and calls == [1] and pid.done()


def test_training_in_local_workers_equals_one_process(real_data, tmp_path) -> None:
    def run(name: str, workers: int) -> RunDir:
        cfg = _tiny(tmp_path / name, real_data, "local", tmp_path / "text")
        cfg = dataclasses.replace(cfg, fusions=["attention", "concat"],  # two units, side by side with 2 workers
                                  compute=ComputeConfig(device="cpu", workers=workers))
        return train_run(cfg, progress=False)

    one, two = run("one", 1), run("two", 2)
    files = _unit_files(one)
    assert len(files) == 12 and files == _unit_files(two)
    # the probes too: one process on every core, or the tasks side by side in single-threaded
    # workers
    rows = {w: evaluate_category(r.root, probes=["mlp", "linear"], compute=ComputeConfig(device="cpu", workers=w))
            for w, r in ((1, one), (2, two))}
    assert len(rows[1]) == 12 and rows[1] == rows[2]
    saved = [{f"{p.name}/{k}": z[k] for p in sorted((r.results_dir / "predictions").iterdir())
              for z in [np.load(p)] for k in z.files} for r in (one, two)]
    # 4 files x 2 behaviors x 6 arrays (objects, trials, proba, labels, train_accuracy, weight)
    assert len(saved[0]) == 4 * 2 * 6 and saved[0].keys() == saved[1].keys()
    assert all(np.array_equal(saved[0][k], saved[1][k]) for k in saved[0])  # the probabilities, bit for bit


def test_missing_ray_names_the_extra(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now fails as if it were not installed
    with pytest.raises(ModuleNotFoundError, match=r"mosaic-multisensory\[ray\]"):
        require_ray()


def test_engine_and_device_are_checked() -> None:
    with pytest.raises(ValueError, match="unknown engine 'spark'"):
        ComputeConfig(engine="spark")
    with pytest.raises(ValueError, match="unknown device 'gpu'"):
        ComputeConfig(device="gpu")
    assert np.all([ComputeConfig(device=d).device == d for d in ("auto", "cpu", "cuda", "cuda:1", "mps")])
