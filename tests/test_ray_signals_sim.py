"""SIGTERM, or Ctrl-C twice, to `foci eval --executor ray` (a local Ray instance, two actors
playing; or SIGTERM while Ray is still starting, with its own handler in place): the whole
command stops with exit code 143 or 130, one line and no traceback (not Ray's abort with a
stack dump, nor its bare exit 15), every process it started is gone (actors, raylet, agents),
and nothing is half-written.

The policy is tests.toy_play (no simulator); a Ray instance takes about 20 s to start, so this
is out of the fast tier.
"""

from __future__ import annotations

import signal
import subprocess
import time

import pytest

from tests.test_cli import FOCI
from tests.test_run_folders import _alive, _wait_for, recipe_file, trained

pytestmark = pytest.mark.sim
psutil = pytest.importorskip("psutil")
pytest.importorskip("ray")


def _below(pid: int) -> list:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def _playing_actors(pid: int) -> list[int]:
    """The actors running an episode (Ray names an actor's process by the method it runs)."""
    out = []
    for child in _below(pid):
        try:
            if "RayEpisodeWorker.run" in " ".join(child.cmdline()):
                out.append(child.pid)
        except psutil.Error:
            continue
    return out


@pytest.mark.parametrize("signals, code", [((signal.SIGTERM,), 143), ((signal.SIGINT, signal.SIGINT), 130)])
def test_a_signal_stops_eval_and_its_ray_actors(play, play_env, tmp_path, signals, code):
    recipe = recipe_file(tmp_path, policy={"type": "toy-play", "pause": 60.0}, executor={"type": "ray", "workers": 2})
    run = trained(tmp_path / "run", play)
    out = tmp_path / "e"
    env = {**play_env, "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("RAY_ADDRESS", None)  # a local instance, started (and ended) by the command itself
    proc = subprocess.Popen(
        [FOCI, "eval", str(recipe), "-c", str(run), "--out", str(out)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert _wait_for(lambda: len(_playing_actors(proc.pid)) == 2, 240), "the two actors never played"
        started = [p.pid for p in _below(proc.pid)]  # actors, raylet, gcs, agents
        for signum in signals:
            proc.send_signal(signum)
            time.sleep(0.3)
        _, err = proc.communicate(timeout=90)
    finally:
        proc.kill()
    assert proc.returncode == code, err
    assert "Traceback" not in err and "SIGTERM received" not in err, err
    assert len([line for line in err.splitlines() if line.startswith("error:")]) == 1, err
    assert _wait_for(lambda: not _alive(started), 15), f"left running: {_alive(started)}"
    assert not (out / "results.jsonl").exists()  # the episodes take 60 s: none finished, none half-written
    if len(signals) == 1:  # the first signal's cleanup ran: the folder is free again
        assert not (out / ".foci-lock").exists()


def _starting_ray(pid: int) -> bool:
    """Ray's first processes are up (ray.init is running), its actors not yet."""
    names = set()
    for child in _below(pid):
        try:
            names.add(child.name())
        except psutil.Error:
            continue
    return "gcs_server" in names and not _playing_actors(pid)


def test_sigterm_while_ray_starts_stops_eval_and_what_ray_started(play, play_env, tmp_path):
    recipe = recipe_file(tmp_path, policy={"type": "toy-play", "pause": 60.0}, executor={"type": "ray", "workers": 2})
    run = trained(tmp_path / "run", play)
    env = {**play_env, "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("RAY_ADDRESS", None)
    proc = subprocess.Popen(
        [FOCI, "eval", str(recipe), "-c", str(run), "--out", str(tmp_path / "e")],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    started: set[int] = set()
    try:
        assert _wait_for(lambda: _starting_ray(proc.pid), 240), "Ray never started"
        proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + 90
        while proc.poll() is None and time.monotonic() < deadline:  # what starts meanwhile counts too
            started |= {p.pid for p in _below(proc.pid)}
            time.sleep(0.05)
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 143, err  # not Ray's exit(15), nor its abort
    assert "Traceback" not in err and "SIGTERM received" not in err, err
    assert len([line for line in err.splitlines() if line.startswith("error:")]) == 1, err
    assert _wait_for(lambda: not _alive(list(started)), 15), f"left running: {_alive(list(started))}"
