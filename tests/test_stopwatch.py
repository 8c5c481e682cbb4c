"""foci_core.running.stopwatch: each second counted once, under the innermost part; nothing when off."""

import gc
import time

from foci_core.running import stopwatch


def _busy(seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def test_nested_parts_count_their_own_time_only():
    with stopwatch.recording() as rec:
        with stopwatch.part("planning"):
            _busy(0.02)
            with stopwatch.part("physics"):
                _busy(0.03)
            _busy(0.01)
        _busy(0.01)  # no part: unclaimed
    assert 0.025 <= rec.seconds["physics"] < 0.06
    assert 0.025 <= rec.seconds["planning"] < 0.06  # 0.03 of its own, the physics excluded
    assert rec.calls == {"planning": 1, "physics": 1}
    assert abs(sum(rec.seconds.values()) + rec.unclaimed - rec.total) < 1e-6
    assert rec.unclaimed >= 0.009
    summary = stopwatch.summary(rec)
    assert list(summary)[:2] == ["planning", "physics"]  # in PARTS order
    assert summary["total"] >= 0.07


def test_timed_methods_and_garbage_collection_are_counted_apart():
    @stopwatch.timed("inference")
    def infer(x):
        _busy(0.01)
        gc.collect()
        return x + 1

    assert infer(1) == 2 and not stopwatch.active()  # off: the function runs, nothing is recorded
    with stopwatch.recording() as rec:
        assert infer(2) == 3
    assert rec.calls["inference"] == 1 and rec.calls["garbage collection"] >= 1
    assert rec.seconds["inference"] >= 0.009
    assert gc.callbacks.count(stopwatch._collecting) == 0  # removed with the recording


def test_a_part_that_raises_is_closed():
    with stopwatch.recording() as rec:
        try:
            with stopwatch.part("planning"):
                raise ValueError("no plan")
        except ValueError:
            pass
        assert rec.stack == []
    assert rec.calls == {"planning": 1}


def test_timed_simulator_times_what_a_policy_calls():
    class Sim:
        dt = 0.05

        def observe(self):
            _busy(0.01)
            return "frame"

        def qpos(self):
            return [0.0]

    sim = stopwatch.TimedSimulator(Sim())
    with stopwatch.recording() as rec:
        assert sim.observe() == "frame" and sim.qpos() == [0.0] and sim.dt == 0.05
    assert rec.calls == {"render": 1}
