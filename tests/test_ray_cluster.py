"""A real two-node Ray cluster on this machine: ``ray start --head`` and a second ``ray start
--address``, each node with its own resources, only loopback addresses given. A small training runs
through ``--engine ray``; the second node's raylet is killed (SIGKILL) while it trains a unit; the
run, resumed, holds the same unit files byte for byte as an undisturbed run of the local engine.

The kill is deterministic, not timed: both nodes see a test fusion (``gated-a``, ``gated-b``: the
concat fusion, registered by a ``sitecustomize`` on the nodes' and the commands' ``PYTHONPATH``)
that, on the second node, reports its raylet's pid and waits to be killed, and on the head waits
until the second node holds a unit (so one runs there). Every process of the cluster carries a
marker in its environment and is killed at the end; ``ray stop`` is not used: it stops every Ray of
this user on the machine, other runs' included."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

RAY = Path(sys.executable).with_name("ray")
SRC = Path(__file__).resolve().parents[1] / "src"
pytestmark = pytest.mark.skipif(not RAY.exists(), reason="needs Ray's command line (pip install '.[ray]')")

#: the whole test, cluster start and stop included, stays under this (seconds)
BUDGET = 170

_SITECUSTOMIZE = """
try:
    from mosaic.registry import FUSIONS

    for _name in ("gated-a", "gated-b"):
        if _name not in FUSIONS:
            FUSIONS.register(_name, lazy="ray_gate:gated")
except Exception:  # not a mosaic process
    pass
"""

_GATE = """
import os, time
from pathlib import Path

from mosaic.models.fusion import ConcatFusion


def gated(n_tokens, dim, **options):
    gate = os.environ.get("MOSAIC_TEST_GATE")
    if gate:  # on a node of the test's cluster (never in the driver)
        role, where = gate.split(":", 1)
        flag = Path(where) / "node2.started"
        if role == "block":  # the second node: say which raylet runs this worker, then wait to be killed with it
            tmp = flag.with_suffix(".tmp")
            tmp.write_text(str(os.getppid()))
            tmp.rename(flag)
            while True:
                time.sleep(1)
        deadline = time.time() + 60  # the head: train once the second node holds a unit
        while not flag.exists() and time.time() < deadline:
            time.sleep(0.05)
    return ConcatFusion(n_tokens, dim, **options)
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _marked(marker: str) -> list[int]:
    """Pids of the processes whose environment holds ``marker`` (every process of the test's
    cluster)."""
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and int(d.name) != os.getpid():
            try:
                if marker.encode() in (d / "environ").read_bytes():
                    pids.append(int(d.name))
            except OSError:
                pass
    return pids


@pytest.fixture()
def cluster(tmp_path):
    """``(address, env of the commands, gate folder)`` of a head (1 CPU, ``{"head": 1}``) and a
    second node (1 CPU, ``{"worker2": 1}``); every process of it killed at the end."""
    temp = Path(tempfile.mkdtemp(prefix="mr", dir="/tmp"))  # short: Ray's unix socket paths live under it
    gate = tmp_path / "gate"
    gate.mkdir()
    (gate / "sitecustomize.py").write_text(_SITECUSTOMIZE)
    (gate / "ray_gate.py").write_text(_GATE)
    marker = f"MOSAIC_RAY_CLUSTER_TEST={temp}"
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env.update(PYTHONPATH=os.pathsep.join([str(gate), str(SRC)]), RAY_USAGE_STATS_ENABLED="0",
               MOSAIC_RAY_CLUSTER_TEST=str(temp))
    # a lost node is noticed in about 2 s, not 15
    node_env = {**env, "RAY_health_check_period_ms": "500", "RAY_health_check_failure_threshold": "4"}
    port = _free_port()
    address = f"127.0.0.1:{port}"

    def common() -> list[str]:  # each node its own ports
        return ["--node-ip-address=127.0.0.1", "--num-cpus=1", "--disable-usage-stats", f"--temp-dir={temp}",
                f"--metrics-export-port={_free_port()}", f"--dashboard-agent-listen-port={_free_port()}",
                f"--runtime-env-agent-port={_free_port()}"]

    try:
        _ray_start(["--head", f"--port={port}", '--resources={"head": 1}', "--include-dashboard=false",
                    f"--dashboard-port={_free_port()}", f"--ray-client-server-port={_free_port()}", *common()],
                   {**node_env, "MOSAIC_TEST_GATE": f"wait:{gate}"})
        _ray_start([f"--address={address}", '--resources={"worker2": 1}', *common()],
                   {**node_env, "MOSAIC_TEST_GATE": f"block:{gate}"})
        yield address, env, gate
    finally:
        for _ in range(3):
            for pid in _marked(marker):
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass
            time.sleep(0.2)
        assert not _marked(marker), "processes of the test's Ray cluster are left"
        shutil.rmtree(temp, ignore_errors=True)


def _ray_start(args: list[str], env: dict) -> None:
    done = subprocess.run([str(RAY), "start", *args], env=env, capture_output=True, text=True, timeout=90)
    assert done.returncode == 0, f"ray start {' '.join(args)}:\n{done.stdout[-2000:]}\n{done.stderr[-3000:]}"


def _train(out: Path, data: Path, text: Path, *engine: str) -> list[str]:
    return [sys.executable, "-m", "mosaic", "train", "--data", str(data), "--out", str(out), "--behaviors",
            "tap,push", "--folds", "0", "--epochs", "2", "--dim", "16", "--descriptions", "2", "--threads", "1",
            "--fusion", "gated-a,gated-b", "--device", "cpu", "--set", f"text_cache={text}", *engine]


def _unit_files(run: Path) -> dict[str, bytes]:
    return {str(p.relative_to(run)): p.read_bytes() for p in sorted((run / "methods").rglob("fold*/*"))}


def test_killing_the_second_nodes_raylet_mid_run_resumes_to_the_undisturbed_files(cluster, tmp_path,
                                                                                   real_data) -> None:
    start = time.time()
    address, env, gate = cluster
    text = tmp_path / "text"
    local = subprocess.run(_train(tmp_path / "local", real_data, text, "--workers", "1"), env=env,
                           capture_output=True, text=True, timeout=120)
    assert local.returncode == 0, local.stderr[-3000:]
    expected = _unit_files(tmp_path / "local")
    assert len(expected) == 2 * 2 * 3  # 2 fusions x tap, push x npz, safetensors, json

    ray_run = [*_train(tmp_path / "ray", real_data, text), "--engine", "ray", "--ray-address", address]
    log = open(tmp_path / "ray.log", "w")
    run = subprocess.Popen(ray_run, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        flag = gate / "node2.started"
        while not flag.exists():
            assert run.poll() is None, (tmp_path / "ray.log").read_text()[-3000:]
            assert time.time() < start + BUDGET - 60, "no unit reached the second node"
            time.sleep(0.05)
        raylet = int(flag.read_text())
        assert Path(f"/proc/{raylet}/cmdline").read_bytes().split(b"\0")[0].endswith(b"raylet")
        os.kill(raylet, signal.SIGKILL)  # the second node is lost while it trains a unit
        first = run.wait(timeout=max(10, start + BUDGET - 40 - time.time()))
    finally:
        if run.poll() is None:
            run.kill()
        log.close()
    # the lost node's unit is retried on the head (mosaic.engines.MAX_RETRIES): the run completes
    assert first == 0, (tmp_path / "ray.log").read_text()[-3000:]
    resumed = subprocess.run(ray_run, env=env, capture_output=True, text=True,
                             timeout=max(10, start + BUDGET - 10 - time.time()))
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert _unit_files(tmp_path / "ray") == expected  # byte for byte the undisturbed local run's
    assert time.time() - start < BUDGET
