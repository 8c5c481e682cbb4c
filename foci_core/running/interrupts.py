"""Ctrl-C and SIGTERM stop the whole command, whatever it is running.

`install()` (the `foci` executable calls it) turns SIGINT into KeyboardInterrupt and SIGTERM
into `Terminated` (a KeyboardInterrupt too, so every cleanup path that handles one handles
both), and records the signal. The record matters because Python drops an exception raised
while a destructor runs (SAPIEN's `Scene.__del__` runs in whatever code frees a scene): a
command that checks `raise_if_interrupted()` at its safe points, between demos or episodes,
stops anyway, and the CLI refuses to report success for a command that was signalled.

A second signal while the first one's cleanup runs ends the process at once, with one line
and no traceback, after terminating the child processes registered here (evaluation workers)
and killing every other process it started (a local Ray instance's).
"""

from __future__ import annotations

import atexit
import os
import signal
import sys
import threading
from collections.abc import Collection
from typing import Any

EXIT_CODES: dict[int, int] = {int(signal.SIGINT): 130, int(signal.SIGTERM): 143}


class Terminated(KeyboardInterrupt):
    """The process received SIGTERM."""


_received: int | None = None
_children: dict[int, Any] = {}  # pid -> process object with .terminate() (worker processes)


def received() -> int | None:
    """The first signal received since `install()` (None: none)."""
    return _received


def exit_code(default: int = 130) -> int:
    return EXIT_CODES.get(_received, default) if _received is not None else default


def _exception_for(signum: int) -> KeyboardInterrupt:
    return Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def raise_if_interrupted() -> None:
    """At a safe point: raise again a signal whose exception was swallowed (by a destructor)."""
    if _received is not None:
        raise _exception_for(_received)


def signalled(signum: int) -> KeyboardInterrupt:
    """The exception for `signum`, recorded as received: for a signal a library's own handler
    caught in our stead (Ray's, while it starts)."""
    global _received
    if _received is None:
        _received = signum
    return _exception_for(signum)


def register_child(process: Any) -> None:
    """A child process to terminate when a second signal ends this process at once."""
    pid = getattr(process, "pid", None)
    if pid is not None:
        _children[pid] = process


def forget_child(process: Any) -> None:
    pid = getattr(process, "pid", None)
    if pid is not None:
        _children.pop(pid, None)


def _terminate_children() -> None:
    for process in list(_children.values()):
        try:
            process.terminate()
        except Exception:  # noqa: BLE001 (gone already)
            pass


def _descendants(pid: int) -> list[int]:
    """Every process below `pid`, from /proc (Linux; none found elsewhere): what a worker pool or
    a local Ray instance (its raylet, agents and actors) started."""
    below: dict[int, list[int]] = {}
    try:
        entries = [e for e in os.listdir("/proc") if e.isdigit()]
    except OSError:
        return []
    for entry in entries:
        try:
            with open(f"/proc/{entry}/stat", "rb") as f:
                stat = f.read()
            # the command name, in parentheses, may hold spaces: the fields follow its last ')'
            below.setdefault(int(stat[stat.rfind(b")") + 2 :].split()[1]), []).append(int(entry))
        except (OSError, ValueError, IndexError):
            continue
    out, todo = [], [pid]
    while todo:
        for child in below.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out


def started_processes() -> set[int]:
    """The processes this one started that run now (see `kill_started`)."""
    return set(_descendants(os.getpid()))


def kill_started(but: Collection[int] = ()) -> None:
    """Kill every process this one started, but those in `but` (those that ran before)."""
    for pid in _descendants(os.getpid()):
        if pid in but:
            continue
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            continue


def _handler(signum: int, frame: Any) -> None:
    global _received
    if _received is not None:  # a second signal: stop now, quietly, and everything started here with it
        _terminate_children()
        kill_started()
        try:
            sys.stderr.write(
                "error: interrupted again; stopped at once (finished files are whole, temporary ones may remain)\n"
            )
            sys.stderr.flush()
        finally:
            os._exit(EXIT_CODES.get(signum, 130))
    _received = signum
    raise _exception_for(signum)


def _ignore_late_signals() -> None:
    """At exit, once a signal stopped the command: Python's finalisation puts the default
    handlers back (a second Ctrl-C would then kill the process by its signal, not exit with
    130/143); ignored handlers it leaves alone."""
    if _received is not None:
        for signum in EXIT_CODES:
            signal.signal(signum, signal.SIG_IGN)


def _quiet_swallowed_interrupt(unraisable: Any) -> None:
    """Python prints an exception a destructor or weakref callback could not raise, traceback
    and all; ours is recorded and raised again at the next safe point, so it goes unprinted."""
    if isinstance(unraisable.exc_value, KeyboardInterrupt) and _received is not None:
        return
    _python_unraisablehook(unraisable)


_python_unraisablehook = sys.unraisablehook


def install() -> None:
    """Handle SIGINT and SIGTERM as this module says (main thread only; a no-op elsewhere)."""
    if threading.current_thread() is not threading.main_thread():
        return
    for signum in EXIT_CODES:
        signal.signal(signum, _handler)
    sys.unraisablehook = _quiet_swallowed_interrupt
    atexit.register(_ignore_late_signals)  # after the threads are joined; what exits after it only exits


def current_handlers() -> dict[int, Any]:
    """The SIGINT and SIGTERM handlers now (main thread only; empty elsewhere), to put back with
    `restore_handlers` after a library that installs its own (Ray's `init`)."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {signum: signal.getsignal(signum) for signum in EXIT_CODES}


def restore_handlers(handlers: dict[int, Any]) -> None:
    for signum, handler in handlers.items():
        if handler is not None:
            signal.signal(signum, handler)


def reset() -> None:
    """Forget a received signal (tests that run several commands in one process)."""
    global _received
    _received = None
