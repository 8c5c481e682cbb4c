"""Resumable collection: each finished demo is kept at once, an interrupted collection resumes
with the next seed, and the final file is written whole. The demos come from a stand-in for
the simulator's `expert_demo` (synthetic demos of the test_demofile kind); a real interrupted
`foci demos collect` is in test_collect_sim.py."""

from __future__ import annotations

import numpy as np
import pytest

from foci_core.data.demofile import read_demos
from foci_core.errors import FociError
from foci_core.running.collect import PROGRESS, collect_to_file, partial_folder
from tests.test_demofile import _demo
from tests.toy_plugins import TOY_TASK


class Expert:
    """Deterministic per seed, like the simulator's scripted expert; seeds in `fails` fail, and
    the attempt at `interrupt_at` is cut short by Ctrl-C."""

    def __init__(self, fails=(), interrupt_at=None):
        self.fails, self.interrupt_at, self.seeds = set(fails), interrupt_at, []

    def expert_demo(self, task, seed):
        if seed == self.interrupt_at:
            raise KeyboardInterrupt
        self.seeds.append(seed)
        return _demo(seed, success=seed not in self.fails)


def test_an_interrupted_collection_resumes_with_the_next_seed(tmp_path):
    out = tmp_path / "demos.h5"
    first = Expert(fails={1}, interrupt_at=3)
    with pytest.raises(KeyboardInterrupt):
        collect_to_file(first, TOY_TASK, out, count=3, seed=0, max_attempts=10)
    assert first.seeds == [0, 1, 2] and not out.exists()
    kept = sorted(p.name for p in partial_folder(out).glob("seed-*.h5"))
    assert kept == ["seed-0000000000.h5", "seed-0000000002.h5"]  # the failure is recorded, not kept
    assert (partial_folder(out) / PROGRESS).is_file()

    second = Expert(fails={1})
    collection = collect_to_file(second, TOY_TASK, out, count=3, seed=0, max_attempts=10)
    assert second.seeds == [3]  # nothing simulated twice
    assert (collection.kept, collection.tried, collection.resumed, collection.failed_seeds) == (3, 4, 3, [1])
    assert not partial_folder(out).exists()
    demos = read_demos(out)
    assert [d.seed for d in demos] == [0, 2, 3]
    # the same demos as an uninterrupted collection
    straight = tmp_path / "straight.h5"
    collect_to_file(Expert(fails={1}), TOY_TASK, straight, count=3, seed=0, max_attempts=10)
    for a, b in zip(demos, read_demos(straight)):
        assert a.seed == b.seed and np.array_equal(a.tcp_poses.matrix, b.tcp_poses.matrix)


def test_resuming_with_other_settings_is_refused_and_fresh_starts_over(tmp_path):
    out = tmp_path / "demos.h5"
    with pytest.raises(KeyboardInterrupt):
        collect_to_file(Expert(interrupt_at=1), TOY_TASK, out, count=2, seed=0, max_attempts=5)
    with pytest.raises(FociError, match=r"started with seed=0 \(now 100\); .*--fresh"):
        collect_to_file(Expert(), TOY_TASK, out, count=2, seed=100, max_attempts=5)
    expert = Expert()
    collect_to_file(expert, TOY_TASK, out, count=2, seed=100, max_attempts=5, fresh=True)
    assert expert.seeds == [100, 101] and [d.seed for d in read_demos(out)] == [100, 101]


def test_too_few_successes_keep_the_partial_folder_for_more_attempts(tmp_path):
    out = tmp_path / "demos.h5"
    with pytest.raises(FociError, match="succeeded on only 1 of 2 seeds"):
        collect_to_file(Expert(fails={0}), TOY_TASK, out, count=2, seed=0, max_attempts=2, require_all=True)
    assert not out.exists() and partial_folder(out).is_dir()
    expert = Expert(fails={0})
    collect_to_file(expert, TOY_TASK, out, count=2, seed=0, max_attempts=4, require_all=True)
    assert expert.seeds == [2] and [d.seed for d in read_demos(out)] == [1, 2]


def test_a_damaged_kept_demo_is_simulated_again(tmp_path):
    out = tmp_path / "demos.h5"
    with pytest.raises(KeyboardInterrupt):
        collect_to_file(Expert(interrupt_at=2), TOY_TASK, out, count=3, seed=0, max_attempts=5)
    (partial_folder(out) / "seed-0000000001.h5").write_bytes(b"half a file")
    expert = Expert()
    collect_to_file(expert, TOY_TASK, out, count=3, seed=0, max_attempts=5)
    assert expert.seeds == [1, 2] and [d.seed for d in read_demos(out)] == [0, 1, 2]
