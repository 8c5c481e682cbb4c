"""The run-folder lock where the kernel's flock is missing or not to be trusted
(FOCI_RUN_LOCK=file, or a file system that refuses flock): a lock file created exclusively that
names its holder. A live holder (by its pid, on this host), a holder on another host and one
still writing its record are refused in one line; a dead holder's file, or one left empty, is
taken over; two commands at once never both write. Through the real `foci eval` where a command
is what is tested (toy-play policy, see tests/test_run_folders.py).
"""

from __future__ import annotations

import errno
import json
import os
import socket
import subprocess
import time

import pytest

from foci_core.errors import FociError
from foci_core.running.runfolder import LOCK_FILE, RunFolderBusy, lock_run_folder, release_run_folder
from tests.conftest import foci_here
from tests.test_cli import FOCI
from tests.test_run_folders import one_line, recipe_file, rows, trained


@pytest.fixture
def file_lock(monkeypatch):
    monkeypatch.setenv("FOCI_RUN_LOCK", "file")


@pytest.fixture
def live_pid():
    """A process of this host that is alive and holds no lock of its own."""
    proc = subprocess.Popen(["sleep", "300"])
    yield proc.pid
    proc.kill()
    proc.wait()


def _dead_pid() -> int:
    proc = subprocess.Popen(["true"])
    proc.wait()
    return proc.pid


def _lock_record(folder, pid, host=None) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    record = {"pid": pid, "host": host or socket.gethostname(), "command": "foci eval", "since": "then"}
    (folder / LOCK_FILE).write_text(json.dumps(record) + "\n")


def test_a_live_holder_without_a_kernel_lock_is_refused_and_a_dead_ones_file_taken_over(
    play,
    file_lock,
    live_pid,
    tmp_path,
):
    """The holder's lock file is all there is (no flock: as on a file system without it): the
    pid in it decides. Under flock the same file would be taken at once (no process holds it),
    so the refusal is the file lock's own."""
    recipe, run, out = recipe_file(tmp_path), trained(tmp_path / "run", play), tmp_path / "e"
    _lock_record(out, live_pid)
    busy = foci_here("eval", recipe, "-c", run, "--out", out)
    assert busy.returncode == 2
    assert f"is in use by pid {live_pid} on {socket.gethostname()} (foci eval, since then)" in one_line(busy)
    assert not (out / "results.jsonl").exists()

    _lock_record(out, _dead_pid())
    taken = foci_here("eval", recipe, "-c", run, "--out", out)
    assert taken.returncode == 0, taken.stderr
    assert len(rows(out / "results.jsonl")) == 3
    assert not (out / LOCK_FILE).exists() and not (out / (LOCK_FILE + ".break")).exists()


def test_a_holder_on_another_host_is_never_judged_from_here(play, file_lock, tmp_path):
    recipe, run, out = recipe_file(tmp_path), trained(tmp_path / "run", play), tmp_path / "e"
    _lock_record(out, _dead_pid(), host="another-node")  # its pid means nothing on this host
    busy = foci_here("eval", recipe, "-c", run, "--out", out)
    assert busy.returncode == 2
    assert "is in use by pid" in one_line(busy) and "on another-node" in one_line(busy)


def test_an_empty_lock_file_is_waited_for_then_taken_over(file_lock, tmp_path):
    out = tmp_path / "e"
    out.mkdir()
    (out / LOCK_FILE).write_bytes(b"")  # a holder between creating its file and writing in it
    with pytest.raises(RunFolderBusy, match=r"is in use by pid \? on \?"):
        lock_run_folder(out)
    old = time.time() - 60  # ... or one that died there, long ago
    os.utime(out / LOCK_FILE, (old, old))
    lock_run_folder(out)
    try:
        assert json.loads((out / LOCK_FILE).read_text())["pid"] == os.getpid()
    finally:
        release_run_folder(out)
    assert not (out / LOCK_FILE).exists()


def test_a_breaker_left_by_a_dead_taker_does_not_block_for_ever(file_lock, tmp_path):
    out = tmp_path / "e"
    _lock_record(out, _dead_pid())
    breaker = out / (LOCK_FILE + ".break")
    breaker.mkdir()  # a taker that died while removing a stale lock
    with pytest.raises(RunFolderBusy):  # just now: another may be breaking it this moment
        lock_run_folder(out)
    old = time.time() - 60
    os.utime(breaker, (old, old))
    lock_run_folder(out)
    release_run_folder(out)
    assert not breaker.exists() and not (out / LOCK_FILE).exists()


def test_a_file_system_refusing_flock_falls_back_to_the_lock_file(monkeypatch, live_pid, tmp_path):
    """No file system here refuses flock, so this one test makes `fcntl.flock` raise what NFS
    without its lock daemon raises (ENOLCK); the lock logic that follows is the real one. Under
    flock the live pid's file would be taken (nothing holds it); the fallback refuses it."""
    import fcntl

    def no_flock(fd, operation):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.delenv("FOCI_RUN_LOCK", raising=False)
    monkeypatch.setattr(fcntl, "flock", no_flock)
    out = tmp_path / "e"
    _lock_record(out, live_pid)
    with pytest.raises(RunFolderBusy, match=f"in use by pid {live_pid}"):
        lock_run_folder(out)
    _lock_record(out, _dead_pid())
    lock_run_folder(out)
    try:
        assert json.loads((out / LOCK_FILE).read_text())["pid"] == os.getpid()
        assert not [p for p in out.iterdir() if p.name.startswith(".foci-probe-")]
    finally:
        release_run_folder(out)


def test_an_unknown_lock_setting_is_one_line(play, monkeypatch, tmp_path):
    monkeypatch.setenv("FOCI_RUN_LOCK", "nfs")
    result = foci_here("eval", recipe_file(tmp_path), "-c", trained(tmp_path / "run", play), "--out", tmp_path / "e")
    assert result.returncode == 2
    assert "FOCI_RUN_LOCK='nfs': expected one of flock, file" in one_line(result)
    with pytest.raises(FociError):
        lock_run_folder(tmp_path / "other")


def test_two_evaluations_at_once_under_the_file_lock_play_each_episode_once(play, play_env, tmp_path):
    """Both started together: exactly one plays (the other is refused naming it), and the
    episodes are played once, each seed once."""
    recipe = recipe_file(tmp_path, policy={"type": "toy-play", "pause": 3.0})
    run, out = trained(tmp_path / "run", play), tmp_path / "e"
    env = {**play_env, "FOCI_RUN_LOCK": "file"}
    command = [FOCI, "eval", str(recipe), "-c", str(run), "--out", str(out)]
    procs = [subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)]
    procs.append(subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    try:
        errors = [p.communicate(timeout=400)[1] for p in procs]
    finally:
        for p in procs:
            p.kill()
    ended = [(p.pid, p.returncode, err) for p, err in zip(procs, errors, strict=True)]
    codes = sorted(code for _, code, _ in ended)
    assert codes == [0, 2], ended
    (winner,) = [pid for pid, code, _ in ended if code == 0]
    (refused,) = [err for _, code, err in ended if code == 2]
    assert f"is in use by pid {winner}" in refused, refused
    played = rows(out / "results.jsonl")
    assert len(played) == 3 and len({r["seed"] for r in played}) == 3
