"""Where an episode's wall time goes: a light timer that the parts report into.

    with stopwatch.part("planning"):
        ...

Each second is counted once, under the innermost part running (a part's own time excludes
the parts nested in it), so the parts of an episode add up to its wall time less what no part
claimed. Off (the default) a `part` costs one global read; `recording()` turns it on for a
block and gives the seconds per part, and `timed(kind)` wraps a method the same way.

The parts are named in `PARTS`, in the order a table lists them.
"""

from __future__ import annotations

import contextlib
import functools
import gc
import os
import time
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

# What an episode spends its time on, in the order of a profile table.
PARTS = (
    "reset",
    "camera set-up",
    "render",
    "perception",
    "inference",
    "planning",
    "tracking",
    "physics",
    "scoring",
    "garbage collection",
)
# Set (to anything but "" or "0") in a process's environment, its evaluation episodes are timed
# part by part and each results row gets a `profile` (benchmarks/episode_profile.py).
ENV_VAR = "FOCI_PROFILE"

_clock = time.perf_counter
_active: Recording | None = None


class Recording:
    """Seconds and calls per part; `stack` holds the parts running now, innermost last."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self.stack: list[str] = []
        self.started = _clock()
        self._since = self.started  # when the innermost running part (or none) last resumed
        self.total = 0.0

    def _charge(self, now: float) -> None:
        if self.stack:
            name = self.stack[-1]
            self.seconds[name] = self.seconds.get(name, 0.0) + (now - self._since)
        self._since = now

    def enter(self, name: str) -> None:
        self._charge(_clock())
        self.stack.append(name)
        self.calls[name] = self.calls.get(name, 0) + 1

    def leave(self) -> None:
        self._charge(_clock())
        self.stack.pop()

    def close(self) -> None:
        now = _clock()
        self._charge(now)
        self.total = now - self.started

    @property
    def unclaimed(self) -> float:
        """Seconds no part claimed (the policy's own glue, bookkeeping)."""
        return max(self.total - sum(self.seconds.values()), 0.0)


@contextlib.contextmanager
def part(name: str) -> Iterator[None]:
    """Count the block's time under `name` while a recording is on."""
    recording = _active
    if recording is None:
        yield
        return
    recording.enter(name)
    try:
        yield
    finally:
        recording.leave()


@contextlib.contextmanager
def recording() -> Iterator[Recording]:
    """Record the parts' time inside the block (one at a time: a nested call records into the
    outer one)."""
    global _active
    if _active is not None:
        yield _active
        return
    rec = Recording()
    _active = rec
    gc.callbacks.append(_collecting)
    try:
        yield rec
    finally:
        gc.callbacks.remove(_collecting)
        _active = None
        rec.close()


def _collecting(phase: str, info: dict) -> None:
    """Garbage collections (forced ones and Python's own) count apart, whichever part ran them."""
    if _active is not None:
        _active.enter("garbage collection") if phase == "start" else _active.leave()


def wanted() -> bool:
    """Whether this process was asked (FOCI_PROFILE) to time its episodes."""
    return os.environ.get(ENV_VAR, "") not in ("", "0")


def summary(rec: Recording) -> dict[str, float]:
    """Seconds per part, in PARTS order (then any other part), with `unclaimed` and `total`."""
    names = [n for n in PARTS if n in rec.seconds] + sorted(set(rec.seconds) - set(PARTS))
    out = {n: round(rec.seconds[n], 4) for n in names}
    out["unclaimed"] = round(rec.unclaimed, 4)
    out["total"] = round(rec.total, 4)
    return out


def active() -> bool:
    return _active is not None


F = TypeVar("F", bound=Callable[..., Any])


def timed(name: str) -> Callable[[F], F]:
    """Decorator: the function's calls count under `name` while a recording is on."""

    def wrap(fn: F) -> F:
        @functools.wraps(fn)
        def inner(*args: Any, **kwargs: Any) -> Any:
            if _active is None:
                return fn(*args, **kwargs)
            with part(name):
                return fn(*args, **kwargs)

        return inner  # type: ignore[return-value]

    return wrap


class TimedSimulator:
    """A simulator (or its policy guard) whose camera, reset and motion calls are timed: what a
    policy calls it for, seen from outside, whatever simulator plugin it is."""

    _PARTS = {
        "reset": "reset",
        "observe": "render",
        "execute": "tracking",
        "set_gripper": "tracking",
        "success": "scoring",
    }

    def __init__(self, simulator: Any):
        self._inner = simulator

    def __getattr__(self, name: str) -> Any:
        value = getattr(self._inner, name)
        kind = self._PARTS.get(name)
        return timed(kind)(value) if kind is not None and callable(value) else value
