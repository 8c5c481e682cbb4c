"""A real `foci demos collect` interrupted with Ctrl-C keeps the demos it finished and resumes
with the next seed; the final file holds every demo once, the kept one unchanged, and ManiSkill's
own replay tool replays it, by its states and by its actions, as docs/simulation.md says."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from foci_core.data.demofile import read_demos
from foci_core.running.collect import partial_folder
from foci_core.vulkan import gpu_icd_files, swiftshader_icd
from tests.test_cli import FOCI

pytestmark = [pytest.mark.sim, pytest.mark.slow]


def test_interrupted_collect_resumes_from_the_next_seed(tmp_path):
    out = tmp_path / "demos.h5"
    # three demos: the Ctrl-C comes during the second, and even where a destructor swallows it
    # (the command then stops after that demo) one is left to do
    args = [FOCI, "demos", "collect", "--task", "stack-cube", "-n", "3", "--out", str(out)]
    first_kept = partial_folder(out) / "seed-0000000000.h5"
    # Ctrl-C as a terminal sends it, even where this test runs as a background job (which starts
    # with SIGINT ignored, and a child inherits that)
    proc = subprocess.Popen(
        args,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.time() + 600
    while time.time() < deadline and proc.poll() is None and not first_kept.exists():
        time.sleep(0.2)
    assert proc.poll() is None, "collect finished before it could be interrupted"
    os.killpg(proc.pid, signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr[-2000:]
    assert "the demos finished so far are kept" in stderr and "Traceback" not in stderr
    assert f"kept in {out}.partial/" in stderr, stderr[-2000:]  # the folder itself, not a placeholder
    assert not out.exists()
    kept = read_demos(first_kept)[0]
    # the second demo is dropped, or, where the Ctrl-C landed in a destructor (Python drops it
    # there; the command stops at its next safe point, after that demo), kept whole
    before = len(list(partial_folder(out).glob("seed-*.h5")))
    assert before in (1, 2), before

    done = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    assert f"{before} of them before an interruption" in done.stdout
    demos = read_demos(out)
    assert [d.seed for d in demos] == [0, 1, 2]
    assert np.array_equal(demos[0].tcp_poses.matrix, kept.tcp_poses.matrix)
    assert not partial_folder(out).exists()

    # ManiSkill's replay tool, run as docs/simulation.md says (the SwiftShader driver named where
    # the machine has no GPU driver): every demo succeeds again, set by its states or re-run
    env = dict(os.environ)
    if not gpu_icd_files() and swiftshader_icd() is not None:
        env["VK_ICD_FILENAMES"] = str(swiftshader_icd())
    for how in (["--use-env-states"], []):
        replay = subprocess.run(
            [sys.executable, "-m", "mani_skill.trajectory.replay_trajectory", "--traj-path", str(out), *how],
            capture_output=True,
            text=True,
            env=env,
            timeout=600,
        )
        said = replay.stdout + replay.stderr
        assert replay.returncode == 0, said[-2000:]
        assert "Replayed 3 episodes, 3/3=100.00% demos saved" in said, said[-2000:]
