"""The Ray executor on a cluster of two nodes: a head and a second node started here with Ray's
own `ray start --head` / `ray start --address`, each with its temporary directory, its ports and
one CPU, on the loopback address only. Episodes go to both nodes, checkpoints travel through the
object store, and every outcome equals the one this process computes for the same job.

Sim-free: each actor runs a small deterministic job function instead of a simulator episode
(`RayExecutor(runner=...)`); tests/test_pipeline_sim.py runs real episodes on a local Ray instance.
"""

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

ray = pytest.importorskip("ray")
# Two Ray nodes take half a minute or more to start and to stop: with the simulator tests, out
# of the fast tier, though no simulator runs here.
pytestmark = [pytest.mark.sim, pytest.mark.slow]

from foci_core.running.episode_jobs import EpisodeJob, EpisodeOutcome, PackedFolder  # noqa: E402
from foci_core.running.executors import RayExecutor  # noqa: E402

RAY = str(Path(sys.executable).with_name("ray"))
PORT_NAMES = (
    "node-manager-port",
    "object-manager-port",
    "dashboard-agent-listen-port",
    "dashboard-agent-grpc-port",
    "metrics-export-port",
    "runtime-env-agent-port",
)


def _free_ports(count: int) -> list[int]:
    sockets = [socket.socket() for _ in range(count)]
    for s in sockets:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in sockets]
    for s in sockets:
        s.close()
    return ports


_WORKER_PORTS = 40
_TAKEN: set[int] = set()  # ports given to a node of this module already (its worker range too)


def _is_free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _worker_range(taken: set[int]) -> int:
    """The low end of a worker port range below the kernel's ephemeral ports (where the other
    ports come from, 32768 and up), holding no port already given and none in use: Ray refuses
    a node whose ports collide."""
    low = 10000 + (os.getpid() * 97) % 20000
    while True:
        span = range(low, low + _WORKER_PORTS + 1)
        if not taken.intersection(span) and all(_is_free(p) for p in span):
            return low
        low = 10000 + (low - 10000 + _WORKER_PORTS + 1) % 20000


def _node_args(temp: Path) -> list[str]:
    ports = [p for p in _free_ports(len(PORT_NAMES) + 4) if p not in _TAKEN][: len(PORT_NAMES)]
    _TAKEN.update(ports)
    low = _worker_range(_TAKEN)
    _TAKEN.update(range(low, low + _WORKER_PORTS + 1))
    return [
        *(f"--{name}={port}" for name, port in zip(PORT_NAMES, ports)),
        f"--min-worker-port={low}",
        f"--max-worker-port={low + _WORKER_PORTS}",
        "--node-ip-address=127.0.0.1",
        "--num-cpus=1",
        f"--object-store-memory={100 * 1024 * 1024}",
        f"--temp-dir={temp}",
        "--disable-usage-stats",
        "--block",
    ]


def _start(args: list[str], log: Path) -> subprocess.Popen:
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("RAY_ADDRESS", None)
    return subprocess.Popen(
        [RAY, "start", *args], stdout=log.open("w"), stderr=subprocess.STDOUT, env=env, start_new_session=True
    )  # its own process group: stopped whole, by its id


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGTERM)  # `ray start --block` stops the processes it started
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=10)


def _wait_started(process: subprocess.Popen, log: Path, timeout: float = 300) -> None:
    """Until `ray start --block` says its node runs (it then blocks); its log if it ends first."""
    deadline = time.time() + timeout
    while "will now block forever" not in log.read_text():
        if process.poll() is not None or time.time() > deadline:
            pytest.fail(f"`ray start` did not start a node:\n{log.read_text()[-2000:]}")
        time.sleep(0.5)


@pytest.fixture(scope="module")
def two_nodes():
    # short: Ray's socket paths must stay under 108 bytes, which pytest's tmp folders under
    # xdist workers (/tmp/pytest-of-USER/pytest-N/popen-gwK/...) do not leave room for
    root = Path(tempfile.mkdtemp(prefix="foci-ray-", dir="/tmp"))
    (head_port,) = _free_ports(1)
    _TAKEN.add(head_port)
    address = f"127.0.0.1:{head_port}"
    head = _start(
        ["--head", f"--port={head_port}", "--include-dashboard=false", *_node_args(root / "h")], root / "head.log"
    )
    second = None
    try:
        _wait_started(head, root / "head.log")
        second = _start([f"--address={address}", *_node_args(root / "n")], root / "second.log")
        _wait_started(second, root / "second.log")
        ray.init(address=address, logging_level="ERROR", log_to_driver=False)
        deadline = time.time() + 120
        while len([n for n in ray.nodes() if n["Alive"]]) < 2:
            if time.time() > deadline:
                pytest.fail("the second Ray node did not join:\n" + (root / "second.log").read_text()[-2000:])
            time.sleep(1)
        yield address
    finally:
        if ray.is_initialized():
            ray.shutdown()
        for process in (second, head):
            if process is not None:
                _stop(process)
        shutil.rmtree(root, ignore_errors=True)


def _job_result(job: EpisodeJob) -> EpisodeOutcome:
    """A deterministic stand-in for an episode: its row depends on the seed and the checkpoint's
    contents alone; the node it ran on goes in its warm-up record, as a worker's label does."""
    import numpy as np

    checkpoint = job.checkpoint.unpack() if isinstance(job.checkpoint, PackedFolder) else Path(job.checkpoint)
    weight = float((checkpoint / "weights.txt").read_text())
    value = float(np.random.default_rng(job.seed).normal() * weight)
    outcome = EpisodeOutcome(
        job,
        row={
            "task": job.task,
            "run": job.run,
            "episode": job.episode,
            "seed": job.seed,
            "success": value > 0,
            "value": value,
        },
    )
    if ray.is_initialized():
        outcome.warmup = {"worker": ray.get_runtime_context().get_node_id()}
    return outcome


def test_episodes_run_on_both_nodes_and_equal_serial(two_nodes, tmp_path, monkeypatch):
    checkpoint = tmp_path / "checkpoint"
    checkpoint.mkdir()
    (checkpoint / "weights.txt").write_text("2.5")
    jobs = [EpisodeJob(0, {}, "", "toy", 0, i, 1000 + i, str(checkpoint)) for i in range(12)]

    def slow(job: EpisodeJob) -> EpisodeOutcome:  # long enough that both actors get work
        time.sleep(0.3)
        return _job_result(job)

    monkeypatch.setenv("RAY_ADDRESS", two_nodes)
    executor = RayExecutor(runner=slow)
    assert executor.workers == 2  # one actor per CPU of the cluster: one per node
    outcomes: list[EpisodeOutcome] = []
    try:
        executor.run(jobs, outcomes.append)
    finally:
        executor.close()
    nodes = {o.warmup["worker"] for o in outcomes}
    alive = {n["NodeID"] for n in ray.nodes() if n["Alive"]}
    assert len(nodes) == 2 and nodes <= alive, nodes
    by_episode = {o.job.episode: o.row for o in outcomes}
    assert sorted(by_episode) == list(range(12))  # each job once
    # this process, one after another, on the same jobs: the same rows
    assert by_episode == {j.episode: _job_result(j).row for j in jobs}
