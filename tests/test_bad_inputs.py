"""The bad-input corpus: mistakes a new user makes, grouped by class, each run through the real
`foci` command (typer's runner on the real app and the installed plugins; a sample of them also
as a subprocess of the `foci` executable). Every case must exit with code 2, print exactly one
line (`error: ...`, on stderr) and nothing else, raise no exception (no traceback), and write
nothing: the folder it runs in and the shared inputs are byte-for-byte as before.

None of the cases needs the simulator: every check runs before any demo is simulated.
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from foci_cli.app import app
from foci_core.data.demofile import write_demos
from tests.test_cli import FOCI
from tests.test_demofile import ENV, _demo

ROOT = Path(__file__).resolve().parents[1]
OK = "name: x\ntasks: [stack-cube]\n"  # valid: every part at its default


@dataclass
class Case:
    id: str
    args: list[str]  # "{in}" is the shared inputs folder
    expect: str  # a piece of the one line
    files: dict[str, str | bytes] = field(default_factory=dict)  # inputs of this case, in its own folder


def recipe(id: str, text: str | bytes, expect: str, *extra: str) -> Case:
    return Case(id, ["recipe", "validate", "r.yaml", *extra], expect, {"r.yaml": text})


# ---------------------------------------------------------------------------- 1. text is text
MARKUP = [
    recipe("seed-closing-tag", 'name: x\nseed: "[/red]"\n', "seed: Input should be a valid integer"),
    recipe("plugin-name-with-tag", 'name: x\nsegmenter: "[red]pelt"\n', "unknown segmenter '[red]pelt'"),
    recipe("task-with-tag", 'name: x\ntasks: ["[bold]x"]\n', "unknown task '[bold]x'"),
    recipe("section-key-tag", 'name: x\n"[/x]": 1\n', "[/x]: unknown section"),
    recipe("param-key-tag", 'name: x\nsegmenter: {type: pelt, "[/b]": 1}\n', "segmenter.[/b]: unknown key"),
    recipe("param-value-tag", 'name: x\nsegmenter: {type: pelt, penalty: "[/b]"}\n', "(got '[/b]')"),
    recipe("name-tag", 'name: "[/red]"\n', "'[/red]' is not a plain folder name"),
    recipe("set-key-tag", OK, "--set [/red]=1: [/red]: unknown section", "--set", "[/red]=1"),
    recipe("set-value-tag", OK, "--set seed=[b]: seed:", "--set", "seed=[b]"),
    Case("recipe-path-tag", ["recipe", "validate", "[/red].yaml"], "[/red].yaml: no such recipe file"),
    Case(
        "recipe-folder-tag",
        ["recipe", "validate", "[b]dir/r.yaml"],
        "[b]dir/r.yaml:2: seed:",
        {"[b]dir/r.yaml": "name: x\nseed: [1]\n"},
    ),
    Case("demo-path-tag", ["demos", "info", "[/x].h5"], "demo file [/x].h5 does not exist"),
    Case("demo-format-tag", ["demos", "info", "{in}/markup.h5"], "attribute 'format' is '[/red]'"),
    Case(
        "collect-task-tag",
        ["demos", "collect", "--task", "[/red]", "-n", "1", "--out", "x.h5"],
        "unknown task '[/red]'",
    ),
    Case("plugins-kind-tag", ["plugins", "--kind", "[/red]"], "unknown kind '[/red]'"),
    Case("segmenter-tag", ["segment", "{in}/good.h5", "--segmenter", "[/b]"], "unknown segmenter '[/b]'"),
    Case("checkpoint-tag", ["eval", "{in}/ok.yaml", "--checkpoint", "[/x]"], "--checkpoint [/x]: no such folder"),
    Case("report-tag", ["report", "[/x]"], "[/x]: no such folder"),
    Case("show-demo-tag", ["demos", "show", "[b].h5", "--out", "x.png"], "demo file [b].h5 does not exist"),
]

# ---------------------------------------------------------------------------- 2. output paths
OUTPUTS = [
    Case(
        "template-unwritable", ["recipe", "template", "--out", "/proc/x/y.yaml"], "--out /proc/x/y.yaml: cannot write"
    ),
    Case("template-folder", ["recipe", "template", "--out", "{in}/adir"], "is a folder; give a file name"),
    Case("template-under-file", ["recipe", "template", "--out", "{in}/afile/t.yaml"], "afile is a file, not a folder"),
    Case(
        "collect-unwritable",
        ["demos", "collect", "--task", "stack-cube", "-n", "1", "--out", "/proc/x/y.h5"],
        "--out /proc/x/y.h5: cannot write",
    ),
    Case("collect-folder", ["demos", "collect", "--task", "stack-cube", "--out", "{in}/adir"], "is a folder"),
    Case(
        "collect-under-file",
        ["demos", "collect", "--task", "stack-cube", "--out", "{in}/afile/x.h5"],
        "afile is a file, not a folder",
    ),
    Case("collect-suffix", ["demos", "collect", "--task", "stack-cube", "--out", "x.txt"], "ending in .h5 or .hdf5"),
    Case(
        "collect-exists",
        ["demos", "collect", "--task", "stack-cube", "--out", "{in}/good.h5"],
        "exists; pass --fresh to replace it",
    ),
    Case(
        "collect-partial-is-file",
        ["demos", "collect", "--task", "stack-cube", "--out", "y.h5"],
        "y.h5.partial is a file, not a folder",
        {"y.h5.partial": "x"},
    ),
    Case(
        "show-unwritable", ["demos", "show", "{in}/good.h5", "--out", "/proc/x.png"], "--out /proc/x.png: cannot write"
    ),
    Case("show-folder", ["demos", "show", "{in}/good.h5", "--out", "{in}/adir"], "is a folder; give a file name"),
    Case("show-under-file", ["demos", "show", "{in}/good.h5", "--out", "{in}/afile/x.png"], "is a file, not a folder"),
    Case("show-suffix", ["demos", "show", "{in}/good.h5", "--out", "x"], "ending in .png"),
    Case(
        "segment-plot-unwritable",
        ["segment", "{in}/good.h5", "--plot", "/proc/x.png"],
        "--plot /proc/x.png: cannot write",
    ),
    Case("segment-plot-folder", ["segment", "{in}/good.h5", "--plot", "{in}/adir"], "--plot"),
    Case("segment-plot-suffix", ["segment", "{in}/good.h5", "--plot", "s.pdf"], "ending in .png"),
    Case(
        "calibrate-plot-unwritable", ["calibrate", "penalty", "{in}/good.h5", "--plot", "/proc/c.png"], "cannot write"
    ),
    Case("calibrate-plot-folder", ["calibrate", "penalty", "{in}/good.h5", "--plot", "{in}/adir"], "is a folder"),
    Case("run-out-file", ["run", "{in}/ok.yaml", "--out", "{in}/afile"], "--out {in}/afile is a file, not a folder"),
    Case("run-out-unwritable", ["run", "{in}/ok.yaml", "--out", "/proc/run"], "--out /proc/run: cannot write"),
    Case("run-out-under-file", ["run", "{in}/ok.yaml", "--out", "{in}/afile/run"], "afile is a file, not a folder"),
    Case("train-out-file", ["train", "{in}/ok.yaml", "--out", "{in}/afile"], "is a file, not a folder"),
    Case("train-out-unwritable", ["train", "{in}/ok.yaml", "--out", "/proc/run"], "cannot write"),
    Case(
        "eval-out-file",
        ["eval", "{in}/ok.yaml", "--checkpoint", "{in}/adir", "--out", "{in}/afile"],
        "--out {in}/afile is a file",
    ),
    Case(
        "eval-out-unwritable", ["eval", "{in}/ok.yaml", "--checkpoint", "{in}/adir", "--out", "/proc/e"], "cannot write"
    ),
    Case("ablate-out-file", ["ablate", "{in}/ok.yaml", "--segmenter", "fixed20", "--out", "{in}/afile"], "is a file"),
]

# ---------------------------------------------------------------------------- 5. recipe values
NAMES = [
    recipe("name-parent", "name: ../x\n", "'../x' is not a plain folder name"),
    recipe("name-absolute", "name: /tmp/x\n", "'/tmp/x' is not a plain folder name"),
    recipe("name-empty", 'name: ""\n', "'' is not a plain folder name"),
    recipe("name-dot", 'name: "."\n', "'.' is not a plain folder name"),
    recipe("name-dotdot", 'name: ".."\n', "'..' is not a plain folder name"),
    recipe("name-slash", "name: a/b\n", "'a/b' is not a plain folder name"),
    recipe("name-space", "name: a b\n", "'a b' is not a plain folder name"),
    recipe("name-long", "name: " + "a" * 101 + "\n", "is not a plain folder name"),
    recipe("name-number", "name: 5\n", "name: Input should be a valid string"),
    recipe("name-list", "name: [a]\n", "name: Input should be a valid string"),
    recipe("name-newline", 'name: "a\\nb"\n', "is not a plain folder name"),
    Case(
        "name-from-file",
        ["recipe", "validate", "my recipe.yaml"],
        "'my recipe' is not a plain folder name",
        {"my recipe.yaml": "tasks: [stack-cube]\n"},
    ),
]
ENCODING = [
    recipe("latin-1", b"name: caf\xe9\n", "r.yaml:1: not UTF-8 text (byte 0xe9"),
    recipe("binary", b"name: x\nseed: \xff\xfe\n", "r.yaml:2: not UTF-8 text (byte 0xff"),
    recipe("utf-16", "name: x\n".encode("utf-16"), "not UTF-8 text"),
    recipe("nul", "name: x\x00\n", "not valid YAML"),
]
KEYS = [
    recipe("int-key-top", "name: x\n1: 2\n", "r.yaml:2: 1: the key 1 is a number, not a name"),
    recipe("int-key-part", "name: x\nsegmenter: {1: 2}\n", "segmenter.1: the key 1 is a number"),
    recipe("bool-key", "name: x\nyes: 1\n", "the key True is a boolean, not a name (YAML reads yes/no"),
    recipe("null-key", "name: x\n~: 1\n", "the key None is empty, not a name"),
    recipe("float-key", "name: x\nevaluation: {1.5: 2}\n", "the key 1.5 is a number"),
    recipe("int-key-nested", "name: x\npolicy: {training: {3: 1}}\n", "policy.training.3: the key 3"),
    recipe("duplicate-top", "name: x\nseed: 1\nseed: 2\n", "r.yaml:3: seed: key given twice (first on line 2)"),
    recipe("duplicate-part", "name: x\nsegmenter:\n  penalty: 1\n  penalty: 2\n", "segmenter.penalty: key given twice"),
    recipe(
        "duplicate-nested", "name: x\nevaluation: {episodes: 2, episodes: 3}\n", "evaluation.episodes: key given twice"
    ),
    recipe("duplicate-section", "name: x\ndemos: {}\ndemos: {count: 2}\n", "demos: key given twice"),
]
COUNTS = [
    recipe("episodes-inf", "name: x\nevaluation: {episodes: .inf}\n", "evaluation.episodes: expected a finite number"),
    recipe("episodes-nan", "name: x\nevaluation: {episodes: .nan}\n", "expected a finite number, got nan"),
    recipe("episodes-huge-int", "name: x\nevaluation: {episodes: 1000000000000}\n", "beyond 2147483647"),
    recipe("episodes-huge-float", "name: x\nevaluation: {episodes: 1.0e+12}\n", "beyond 2147483647"),
    recipe("episodes-absurd", "name: x\nevaluation: {episodes: 1000000}\n", "less than or equal to 100000"),
    recipe("episodes-zero", "name: x\nevaluation: {episodes: 0}\n", "greater than or equal to 1 (got 0)"),
    recipe("episodes-negative", "name: x\nevaluation: {episodes: -5}\n", "greater than or equal to 1"),
    recipe("episodes-fraction", "name: x\nevaluation: {episodes: 2.5}\n", "fractional part"),
    recipe("episodes-text", "name: x\nevaluation: {episodes: many}\n", "valid integer"),
    recipe(
        "runs-zero", "name: x\nevaluation: {runs: 0}\n", "evaluation.runs: Input should be greater than or equal to 1"
    ),
    recipe("runs-absurd", "name: x\nevaluation: {runs: 100000}\n", "less than or equal to 1000"),
    recipe("demo-count-zero", "name: x\ndemos: {count: 0}\n", "demos.count"),
    recipe("demo-count-absurd", "name: x\ndemos: {count: 1000000}\n", "less than or equal to 1000"),
    recipe("attempts-zero", "name: x\ndemos: {max_attempts: 0}\n", "demos.max_attempts"),
    recipe(
        "training-steps-huge",
        "name: x\npolicy: {training: {steps: 10000000000000}}\n",
        "policy.training.steps: 10000000000000 is beyond",
    ),
    recipe("penalty-inf", "name: x\nsegmenter: {penalty: .inf}\n", "segmenter.penalty: expected a finite number"),
    recipe("penalty-nan", "name: x\nsegmenter: {penalty: .nan}\n", "expected a finite number"),
    recipe(
        "distractors-absurd",
        "name: x\nsimulator: {perturbations: {distractors: 99}}\n",
        "simulator.perturbations.distractors",
    ),
]
BOOLEANS = [
    recipe(
        "episodes-true",
        "name: x\nevaluation: {episodes: true}\n",
        "evaluation.episodes: expected a number, got the boolean true",
    ),
    recipe("runs-false", "name: x\nevaluation: {runs: false}\n", "got the boolean false"),
    recipe("count-yes", "name: x\ndemos: {count: yes}\n", "demos.count: expected a number, got the boolean true"),
    recipe("seed-true", "name: x\nseed: true\n", "seed: expected a number"),
    recipe("eval-seed-true", "name: x\nevaluation: {seed: true}\n", "evaluation.seed: expected a number"),
    recipe("width-true", "name: x\npolicy: {width: true}\n", "policy.width: expected a number"),
    recipe("penalty-true", "name: x\nsegmenter: {penalty: true}\n", "segmenter.penalty: expected a number"),
    recipe(
        "plot-episode-true",
        "name: x\nevaluation: {plot_episodes: [true]}\n",
        "evaluation.plot_episodes: expected a number",
    ),
    recipe("steps-false", "name: x\npolicy: {training: {steps: false}}\n", "policy.training.steps: expected a number"),
]
RANGES = [
    recipe(
        "plot-beyond",
        "name: x\nevaluation: {episodes: 3, plot_episodes: [5]}\n",
        "evaluation.plot_episodes[0]: episode 5 does not exist: evaluation.episodes is 3",
    ),
    recipe("plot-negative", "name: x\nevaluation: {plot_episodes: [-1]}\n", "episode -1 does not exist"),
    recipe(
        "plot-twice", "name: x\nevaluation: {plot_episodes: [0, 0]}\n", "plot_episodes[1]: episode 0 is listed twice"
    ),
    recipe("plot-text", "name: x\nevaluation: {plot_episodes: all}\n", "plot_episodes: Input should be a valid list"),
    recipe(
        "plot-beyond-by-set",
        "name: x\nevaluation: {plot_episodes: [10]}\n",
        "evaluation.episodes is 4",
        "--set",
        "evaluation.episodes=4",
    ),
    recipe("eval-seed-overlap", "name: x\nevaluation: {seed: 5}\n", "evaluation.seed: 5 overlaps the demo seeds 0..19"),
    recipe(
        "eval-seed-overlap-attempts",
        "name: x\ndemos: {max_attempts: 200}\nevaluation: {seed: 150}\n",
        "overlaps the demo seeds 0..199",
    ),
    recipe("eval-seed-negative", "name: x\nevaluation: {seed: -1}\n", "evaluation.seed"),
    recipe("seed-negative", "name: x\nseed: -1\n", "seed: Input should be greater than or equal to 0"),
    recipe("demo-seed-negative", "name: x\ndemos: {seed: -3}\n", "demos.seed"),
    recipe(
        "eval-seeds-overflow",
        "name: x\nevaluation: {seed: 2147483000, episodes: 1000, runs: 3}\n",
        "the episode seeds would run to",
    ),
    recipe("tasks-empty", "name: x\ntasks: []\n", "tasks: List should have at least 1 item"),
    recipe("tasks-twice", "name: x\ntasks: [stack-cube, stack-cube]\n", "tasks[1]: 'stack-cube' is listed twice"),
    recipe("tasks-string", "name: x\ntasks: stack-cube\n", "tasks: Input should be a valid list"),
    recipe("tasks-unknown", "name: x\ntasks: [stack-cubes]\n", "unknown task 'stack-cubes'; available:"),
]
SHAPES = [
    recipe("top-list", "- a\n- b\n", "a recipe must be a mapping of sections, got a list"),
    recipe("top-scalar", "hello\n", "a recipe must be a mapping of sections, got a string"),
    recipe("invalid-yaml", "name: [x\n", "not valid YAML"),
    recipe("tab-indent", "name: x\nsegmenter:\n\ttype: pelt\n", "not valid YAML"),
    recipe("unknown-section", "name: x\nsegmentor: pelt\n", "segmentor: unknown section; accepted:"),
    recipe("unknown-demos-key", "name: x\ndemos: {cuont: 2}\n", "demos.cuont: unknown key; accepted: count"),
    recipe("demos-scalar", "name: x\ndemos: 3\n", "demos: expected a mapping of settings, got 3"),
    recipe("evaluation-list", "name: x\nevaluation: [1]\n", "evaluation: expected a mapping of settings"),
    recipe("part-number", "name: x\nsegmenter: 5\n", "segmenter: expected a plugin name or a mapping"),
    recipe("part-list", "name: x\nsegmenter: [pelt]\n", "segmenter: expected a plugin name or a mapping"),
    recipe("part-type-number", "name: x\nsegmenter: {type: 5}\n", "segmenter.type: expected a plugin name, got 5"),
    recipe("part-unknown", "name: x\nsegmenter: pelz\n", "unknown segmenter 'pelz'; available:"),
    recipe("part-unknown-param", "name: x\nsegmenter: {type: pelt, penality: 1}\n", "accepted: backend"),
    recipe("policy-lr-negative", "name: x\npolicy: {training: {lr: -1}}\n", "policy.training.lr"),
    recipe("nested-unknown", "name: x\npolicy: {training: {stpes: 3}}\n", "policy.training.stpes: unknown key"),
    recipe("heads-width", "name: x\npolicy: {width: 64, heads: 3}\n", "policy: width 64 is not divisible by heads 3"),
    recipe(
        "literal-value", "name: x\npolicy: {sampling: best}\n", "policy.sampling: Input should be 'fps' or 'random'"
    ),
    Case("recipe-missing", ["recipe", "validate", "nope.yaml"], "nope.yaml: no such recipe file"),
    Case("recipe-is-folder", ["recipe", "validate", "{in}/adir"], "is a folder, not a recipe file"),
]
OVERRIDES = [
    recipe("set-double-dot", OK, "'segmenter..penalty' has an empty part", "--set", "segmenter..penalty=0.3"),
    recipe("set-leading-dot", OK, "has an empty part", "--set", ".seed=1"),
    recipe("set-trailing-dot", OK, "has an empty part", "--set", "seed.=1"),
    recipe("set-no-key", OK, "the key is empty", "--set", "=1"),
    recipe("set-no-equals", OK, "expected KEY.PATH=VALUE", "--set", "seed"),
    recipe("set-empty-value", OK, "the value is empty", "--set", "segmenter.penalty="),
    recipe(
        "set-bad-value",
        OK,
        "--set segmenter.penalty=abc: segmenter.penalty: Input should be a valid number",
        "--set",
        "segmenter.penalty=abc",
    ),
    recipe(
        "set-out-of-range", OK, "--set evaluation.episodes=0: evaluation.episodes:", "--set", "evaluation.episodes=0"
    ),
    recipe("set-into-scalar", "name: x\nseed: 3\n", "'seed' is a number, not a mapping", "--set", "seed.x=1"),
    recipe("set-creates-mapping", OK, "--set seed.x=1: seed: Input should be a valid integer", "--set", "seed.x=1"),
    recipe("set-section-scalar", OK, "--set evaluation=3: evaluation: expected a mapping", "--set", "evaluation=3"),
    recipe(
        "set-bool-count",
        OK,
        "--set policy.training.steps=true: policy.training.steps: expected a number",
        "--set",
        "policy.training.steps=true",
    ),
    recipe(
        "set-unknown-part", OK, "--set segmenter=pelz: segmenter.type: unknown segmenter", "--set", "segmenter=pelz"
    ),
    recipe("set-unknown-key", OK, "--set demos.cuont=1: demos.cuont: unknown key", "--set", "demos.cuont=1"),
    recipe("set-name", OK, "--set name=../up: name:", "--set", "name=../up"),
]
COMPOSITION = [
    recipe("base-missing", "base: suite.yaml\nname: x\n", "r.yaml:1: base: no such recipe file suite.yaml"),
    recipe("base-self", "base: r.yaml\nname: x\n", "base: r.yaml includes itself"),
    Case(
        "base-a-folder",
        ["recipe", "validate", "r.yaml"],
        "r.yaml:1: base: adir is a folder, not a recipe file",
        {"r.yaml": "base: adir\nname: x\n", "adir/notes.txt": "x"},
    ),
    recipe("base-number", "base: 5\nname: x\n", "base: expected a recipe file name or a list"),
    recipe("base-empty-list", "base: []\nname: x\n", "base: expected a recipe file name or a list"),
    Case(
        "base-error-inside",
        ["recipe", "validate", "r.yaml"],
        "b.yaml:2: evaluation.episodes:",
        {"r.yaml": "base: b.yaml\nname: x\n", "b.yaml": "tasks: [stack-cube]\nevaluation: {episodes: 0}\n"},
    ),
    Case(
        "base-not-utf8",
        ["recipe", "validate", "r.yaml"],
        "b.yaml:1: not UTF-8 text",
        {"r.yaml": "base: b.yaml\nname: x\n", "b.yaml": b"seed: \xe9\n"},
    ),
    Case(
        "base-cycle",
        ["recipe", "validate", "r.yaml"],
        "includes itself (r.yaml -> b.yaml -> r.yaml)",
        {"r.yaml": "base: b.yaml\nname: x\n", "b.yaml": "base: r.yaml\n"},
    ),
    recipe(
        "base-by-set", OK, "--set base=b.yaml: base: a base is read from a recipe file only", "--set", "base=b.yaml"
    ),
    Case("show-bad", ["recipe", "show", "r.yaml"], "r.yaml:2: seed:", {"r.yaml": "name: x\nseed: -4\n"}),
]
# `recipe validate` applies every check `run` applies, and `run`, `train`, `eval`, `ablate` the same
SAME_CHECKS = [
    Case(
        "run-bad-recipe",
        ["run", "r.yaml"],
        "evaluation.seed: 5 overlaps",
        {"r.yaml": "name: x\nevaluation: {seed: 5}\n"},
    ),
    Case("train-bad-recipe", ["train", "r.yaml"], "name: '../x' is not", {"r.yaml": "name: ../x\n"}),
    Case(
        "eval-bad-recipe",
        ["eval", "r.yaml", "--checkpoint", "{in}/adir"],
        "seed: key given twice",
        {"r.yaml": "name: x\nseed: 1\nseed: 2\n"},
    ),
    Case(
        "ablate-bad-variant",
        ["ablate", "{in}/ok.yaml", "--segmenter", "fixed20", "--segmenter", "pelz"],
        "--segmenter pelz: segmenter.type: unknown segmenter 'pelz'",
    ),
    Case("ablate-bad-policy", ["ablate", "{in}/ok.yaml", "--policy", "nope"], "unknown policy 'nope'"),
    Case("run-bad-stage", ["run", "{in}/ok.yaml", "--stage", "trian", "--out", "r"], "unknown stage(s) ['trian']"),
]

# ---------------------------------------------------------------------------- 6. demo files
DEMO_FILES = [
    Case("info-traj-abc", ["demos", "info", "{in}/abc.h5"], "group 'traj_abc' is not a demo group"),
    Case(
        "info-version-text", ["demos", "info", "{in}/fv.h5"], "attribute 'format_version' is 'one', expected an integer"
    ),
    Case("info-version-fraction", ["demos", "info", "{in}/fv2.h5"], "'format_version' is 2.5"),
    Case("info-version-newer", ["demos", "info", "{in}/fv99.h5"], "demo format version 99"),
    Case(
        "info-no-foci-group",
        ["demos", "info", "{in}/nofoci.h5"],
        "demo 0 (traj_0) is incomplete or corrupt: object 'foci'",
    ),
    Case(
        "info-no-tcp",
        ["demos", "info", "{in}/nottcp.h5"],
        "demo 1 (traj_1) is incomplete or corrupt: object 'tcp_poses'",
    ),
    Case("info-no-observations", ["demos", "info", "{in}/noobs.h5"], "object 'observations' doesn't exist"),
    Case("info-not-hdf5", ["demos", "info", "{in}/junk.h5"], "is not a readable HDF5 file"),
    Case("info-empty-file", ["demos", "info", "{in}/empty.h5"], "is not a readable HDF5 file"),
    Case("info-foreign-hdf5", ["demos", "info", "{in}/foreign.h5"], "is an HDF5 file but not a Foci demo file"),
    Case("info-folder", ["demos", "info", "{in}/adir"], "is a folder, not a demo file"),
    Case("info-missing", ["demos", "info", "missing.h5"], "demo file missing.h5 does not exist"),
    Case("show-no-such-demo", ["demos", "show", "{in}/good.h5", "--demo", "5", "--out", "x.png"], "there is no demo 5"),
    Case("show-negative-demo", ["demos", "show", "{in}/good.h5", "--demo", "-1", "--out", "x.png"], "'--demo'"),
    Case("show-corrupt", ["demos", "show", "{in}/nofoci.h5", "--out", "x.png"], "incomplete or corrupt"),
    Case("segment-traj-abc", ["segment", "{in}/abc.h5"], "group 'traj_abc' is not a demo group"),
    Case("segment-no-such-demo", ["segment", "{in}/good.h5", "--demo", "9"], "--demo 9"),
    Case("segment-bad-setting", ["segment", "{in}/good.h5", "--set", "penalty=abc"], "parameter penalty"),
    Case("calibrate-one-demo", ["calibrate", "penalty", "{in}/one.h5"], "holds 1 demo(s) of task 'stack-cube'"),
    Case("calibrate-corrupt", ["calibrate", "penalty", "{in}/nottcp.h5"], "incomplete or corrupt"),
    Case("calibrate-length-term", ["calibrate", "penalty", "{in}/good.h5", "--length-term", "x"], "--length-term"),
    Case("analyze-one-demo", ["analyze", "variance", "{in}/one.h5"], "needs at least 2"),
]

# ---------------------------------------------------------------------------- command lines
ARGUMENTS = [
    Case("eval-episodes-zero", ["eval", "{in}/ok.yaml", "-c", "{in}/adir", "--episodes", "0"], "'--episodes'"),
    Case("eval-episodes-negative", ["eval", "{in}/ok.yaml", "-c", "{in}/adir", "--episodes", "-3"], "'--episodes'"),
    Case("eval-episodes-text", ["eval", "{in}/ok.yaml", "-c", "{in}/adir", "--episodes", "abc"], "'--episodes'"),
    Case("eval-episodes-huge", ["eval", "{in}/ok.yaml", "-c", "{in}/adir", "--episodes", "1000000000"], "'--episodes'"),
    Case("eval-runs-zero", ["eval", "{in}/ok.yaml", "-c", "{in}/adir", "--runs", "0"], "'--runs'"),
    Case("eval-runs-float", ["eval", "{in}/ok.yaml", "-c", "{in}/adir", "--runs", "1.5"], "'--runs'"),
    Case("eval-no-checkpoint-option", ["eval", "{in}/ok.yaml"], "Missing option '--checkpoint'"),
    Case("eval-checkpoint-missing", ["eval", "{in}/ok.yaml", "-c", "nope"], "--checkpoint nope: no such folder"),
    Case("eval-checkpoint-file", ["eval", "{in}/ok.yaml", "-c", "{in}/afile"], "a file; give the run folder"),
    Case("eval-checkpoint-empty", ["eval", "{in}/ok.yaml", "-c", "{in}/adir"], "no checkpoint for task 'stack-cube'"),
    Case("eval-recipe-missing", ["eval", "nope.yaml", "-c", "{in}/adir"], "nope.yaml: no such recipe file"),
    Case(
        "eval-plot-beyond-episodes",
        ["eval", "{in}/ok.yaml", "-c", "{in}/adir", "--episodes", "2", "--set", "evaluation.plot_episodes=[3]"],
        "plot_episodes[0]: episode 3 does not exist: evaluation.episodes is 2",
    ),
    Case("report-missing", ["report", "nope"], "nope: no such folder"),
    Case("report-file", ["report", "{in}/afile"], "a file, not a run folder"),
    Case("report-no-recipe", ["report", "{in}/adir"], "not a run folder (no recipe.yaml)"),
    Case("report-bad-recipe", ["report", "{in}/run-badyaml"], "recipe.yaml:2: not valid YAML"),
    Case("report-latin-recipe", ["report", "{in}/run-latin"], "not UTF-8 text"),
    Case("report-no-results", ["report", "{in}/run"], "no results.jsonl yet"),
    Case("collect-no-task", ["demos", "collect", "--out", "x.h5"], "Missing option '--task'"),
    Case("collect-n-zero", ["demos", "collect", "--task", "stack-cube", "-n", "0", "--out", "x.h5"], "'-n' / '--num'"),
    Case(
        "collect-attempts-zero",
        ["demos", "collect", "-t", "stack-cube", "--max-attempts", "0", "--out", "x.h5"],
        "'--max-attempts'",
    ),
    Case(
        "collect-seed-negative", ["demos", "collect", "-t", "stack-cube", "--seed", "-1", "--out", "x.h5"], "'--seed'"
    ),
    Case(
        "collect-seed-huge",
        ["demos", "collect", "-t", "stack-cube", "--seed", "99999999999", "--out", "x.h5"],
        "'--seed'",
    ),
    Case(
        "collect-unknown-task", ["demos", "collect", "-t", "stack-cubes", "--out", "x.h5"], "unknown task 'stack-cubes'"
    ),
    Case(
        "collect-unknown-simulator",
        ["demos", "collect", "-t", "stack-cube", "--simulator", "nope", "--out", "x.h5"],
        "unknown simulator 'nope'",
    ),
    Case("unknown-command", ["trian"], "No such command 'trian'"),
    Case("unknown-subcommand", ["recipe", "vaildate"], "No such command 'vaildate'"),
    Case("unknown-option", ["run", "--bogus"], "No such option: --bogus"),
    Case("plugins-unknown-kind", ["plugins", "--kind", "segmentor"], "unknown kind 'segmentor'"),
    Case("tasks-extra-argument", ["tasks", "extra"], "unexpected extra argument"),
    Case("validate-no-file", ["recipe", "validate"], "Missing argument"),
    Case("segment-no-file", ["segment"], "Missing argument"),
]

# ---------------------------------------------------------------------------- hostile files
BOMB = "name: x\na: &a [lol, lol, lol, lol, lol, lol, lol, lol, lol]\n" + "".join(
    f"{b}: &{b} [{', '.join(['*' + a] * 9)}]\n" for a, b in zip("abcdef", "bcdefg")
)
DEEP_MAPPING = "name: x\n" + "".join("  " * i + f"k{i}:\n" for i in range(200)) + "  " * 200 + "v: 1\n"
HOSTILE = [
    recipe("alias-bomb", BOMB, "its aliases (*name) expand to more than 100000 values"),
    recipe("alias-recursive", "name: x\na: &a [1, *a]\n", "an alias (*name) inside the value it names"),
    recipe("alias-recursive-map", "name: x\nsegmenter: &s {type: pelt, again: *s}\n", "inside the value it names"),
    recipe("nesting-deep-flow", "name: x\nseed: " + "[" * 5000 + "]" * 5000 + "\n", "nested more than 64 levels"),
    recipe("nesting-deep-block", DEEP_MAPPING, "nested more than 64 levels"),
    recipe(
        "seed-overlap-later-run",
        "name: x\ndemos: {seed: 100000}\nevaluation: {seed: 0, runs: 2}\n",
        "overlaps the demo seeds 100000..100019 (demos.seed + demos.count x demos.max_attempts): run 1 plays",
    ),
    recipe(
        "seed-overlap-third-run",
        "name: x\ndemos: {seed: 200010, count: 2}\nevaluation: {seed: 5, runs: 3}\n",
        "run 2 plays seeds 200005..200029",
    ),
    Case(
        "demo-format-array",
        ["demos", "info", "{in}/fmtarray.h5"],
        "attribute 'format' is [1, 2], expected 'foci-demos'",
    ),
    Case("demo-cloud-2-columns", ["segment", "{in}/cloud2.h5"], "cloud 'cube_a' has shape (50, 2), expected (N, 3)"),
    Case("demo-ends-past-end", ["segment", "{in}/ends.h5"], "subtask_ends [10, 999] run outside the demo's steps"),
    Case("demo-ends-backwards", ["segment", "{in}/backwards.h5"], "subtask_ends [20, 10] are not in order"),
    Case("demo-nan-tcp", ["segment", "{in}/nantcp.h5"], "tcp_poses holds NaN or infinite values"),
    # text where a flag is: "no" would read as true
    Case("demo-success-text", ["segment", "{in}/successtext.h5"], "attribute 'success' is 'no', expected true or"),
    Case("demo-success-text-info", ["demos", "info", "{in}/successtext.h5"], "attribute 'success' is 'no'"),
    Case("demo-seed-fraction", ["segment", "{in}/seedfrac.h5"], "attribute 'seed' is 3.7, expected a whole number"),
    Case("demo-nan-object", ["segment", "{in}/nanobj.h5"], "the poses of object 'cube_a' holds NaN"),
    Case("demo-nan-cloud", ["segment", "{in}/nancloud.h5"], "cloud 'cube_a' holds NaN or infinite points"),
    Case(
        "demo-meta-not-json", ["demos", "compare", "{in}/good.h5", "{in}/metatext.h5"], "attribute 'meta' is not JSON"
    ),
    Case("demo-mesh-faces", ["segment", "{in}/meshbad.h5"], "has faces of shape (1, 3) naming vertices outside"),
    Case("demo-camera-nan", ["segment", "{in}/camnan.h5"], "camera extrinsics holds NaN"),
    Case("demo-meta-list", ["demos", "compare", "{in}/good.h5", "{in}/metalist.h5"], "attribute 'meta' is a JSON list"),
]

GROUPS = {
    "markup": MARKUP,
    "outputs": OUTPUTS,
    "names": NAMES,
    "encoding": ENCODING,
    "keys": KEYS,
    "counts": COUNTS,
    "booleans": BOOLEANS,
    "ranges": RANGES,
    "shapes": SHAPES,
    "overrides": OVERRIDES,
    "composition": COMPOSITION,
    "same-checks": SAME_CHECKS,
    "demo-files": DEMO_FILES,
    "arguments": ARGUMENTS,
    "hostile": HOSTILE,
}
ALL = [pytest.param(case, id=f"{group}:{case.id}") for group, cases in GROUPS.items() for case in cases]


# ---------------------------------------------------------------------------- inputs and checks


def _replace(f, name: str, data) -> None:
    del f[name]
    f[name] = data


def _damage(f, name: str, index: tuple, value: float) -> None:
    data = f[name][()]
    data[index] = value
    _replace(f, name, data)


def _demo_file(path: Path, demos) -> None:
    write_demos(path, demos, env_info=ENV, versions={})


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    """Shared inputs: demo files good and broken, a file, a folder, run folders."""
    folder = tmp_path_factory.mktemp("inputs")
    _demo_file(folder / "good.h5", [_demo(0), _demo(2)])
    _demo_file(folder / "one.h5", [_demo(0)])
    broken = {
        "abc": lambda f: f.create_dataset("traj_abc", data=np.zeros(3)),
        "fv": lambda f: f.attrs.__setitem__("format_version", "one"),
        "fv2": lambda f: f.attrs.__setitem__("format_version", 2.5),
        "fv99": lambda f: f.attrs.__setitem__("format_version", 99),
        "nofoci": lambda f: f.__delitem__("traj_0/foci"),
        "nottcp": lambda f: f.__delitem__("traj_1/foci/tcp_poses"),
        "noobs": lambda f: f.__delitem__("traj_0/foci/observations"),
        "markup": lambda f: f.attrs.__setitem__("format", "[/red]"),
        "fmtarray": lambda f: f.attrs.__setitem__("format", np.array([1, 2])),
        "cloud2": lambda f: _replace(f, "traj_0/foci/observations/0/clouds/cube_a", np.zeros((50, 2))),
        "ends": lambda f: f["traj_0/foci"].attrs.__setitem__("subtask_ends", [10, 999]),
        "backwards": lambda f: f["traj_1/foci"].attrs.__setitem__("subtask_ends", [20, 10]),
        "nantcp": lambda f: _damage(f, "traj_0/foci/tcp_poses", (5, 0, 3), np.nan),
        "successtext": lambda f: f["traj_1/foci"].attrs.__setitem__("success", "no"),
        "seedfrac": lambda f: f["traj_0/foci"].attrs.__setitem__("seed", 3.7),
        "nanobj": lambda f: _damage(f, "traj_1/foci/objects/cube_a", (3, 1, 3), np.inf),
        "nancloud": lambda f: _damage(f, "traj_0/foci/observations/12/clouds/cube_a", (7, 2), np.nan),
        "metatext": lambda f: f["traj_0/foci"].attrs.__setitem__("meta", "{not json"),
        "metalist": lambda f: f["traj_0/foci"].attrs.__setitem__("meta", "[1, 2]"),
        "meshbad": lambda f: _replace(f, f"meshes/{next(iter(f['meshes']))}/faces", np.array([[0, 1, 99]])),
        "camnan": lambda f: _damage(f, "traj_0/foci/observations/0/camera/extrinsics", (0, 3), np.nan),
    }
    for name, damage in broken.items():
        _demo_file(folder / f"{name}.h5", [_demo(0), _demo(2)])
        with h5py.File(folder / f"{name}.h5", "a") as f:
            damage(f)
    (folder / "junk.h5").write_text("not hdf5")
    (folder / "empty.h5").write_bytes(b"")
    with h5py.File(folder / "foreign.h5", "w") as f:
        f["traj_0/actions"] = np.zeros((3, 8))
    (folder / "afile").write_text("a file\n")
    (folder / "adir").mkdir()
    (folder / "ok.yaml").write_text((ROOT / "recipes" / "quickstart.yaml").read_text())
    (folder / "run").mkdir()
    (folder / "run" / "recipe.yaml").write_text((ROOT / "recipes" / "quickstart.yaml").read_text())
    (folder / "run-badyaml").mkdir()
    (folder / "run-badyaml" / "recipe.yaml").write_text("[unclosed\n")
    (folder / "run-latin").mkdir()
    (folder / "run-latin" / "recipe.yaml").write_bytes(b"name: caf\xe9\n")
    return folder


def snapshot(*folders: Path) -> dict[str, tuple]:
    out = {}
    for folder in folders:
        for p in sorted(folder.rglob("*")):
            st = p.lstat()
            out[str(p)] = (p.is_dir(), st.st_size, st.st_mtime_ns, None if p.is_dir() else p.read_bytes())
    return out


def _prepare(case: Case, folder: Path, inputs: Path) -> list[str]:
    for name, content in case.files.items():
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        (path.write_bytes if isinstance(content, bytes) else path.write_text)(content)
    return [a.replace("{in}", str(inputs)) for a in case.args]


def check_one_line(code: int, stdout: str, stderr: str, case: Case, inputs: Path) -> None:
    shown = f"stdout: {stdout!r}\nstderr: {stderr!r}"
    assert code == 2, shown
    assert "Traceback" not in stdout + stderr, shown
    assert stdout == "", shown
    lines = stderr.splitlines()
    assert len(lines) == 1 and stderr.endswith("\n"), shown
    assert lines[0].startswith("error: "), shown
    assert case.expect.replace("{in}", str(inputs)) in lines[0], shown


@pytest.mark.parametrize("case", ALL)
def test_bad_input_gets_one_line_exit_2_and_writes_nothing(case, inputs, tmp_path, monkeypatch):
    monkeypatch.delenv("FOCI_DEBUG", raising=False)
    monkeypatch.chdir(tmp_path)
    args = _prepare(case, tmp_path, inputs)
    before = snapshot(tmp_path, inputs)
    result = CliRunner().invoke(app, args)
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    check_one_line(result.exit_code, result.stdout, result.stderr, case, inputs)
    assert snapshot(tmp_path, inputs) == before, "the command wrote or changed files"


# one case of each class through the installed `foci` executable, as a user runs it
SUBPROCESS = [
    "markup:seed-closing-tag",
    "markup:demo-format-tag",
    "outputs:collect-unwritable",
    "outputs:run-out-file",
    "keys:duplicate-top",
    "overrides:set-double-dot",
    "demo-files:calibrate-one-demo",
    "arguments:eval-episodes-zero",
]


@pytest.mark.parametrize("case", [p for p in ALL if p.id in SUBPROCESS])
def test_bad_input_through_the_foci_executable(case, inputs, tmp_path):
    args = _prepare(case, tmp_path, inputs)
    before = snapshot(tmp_path, inputs)
    env = {k: v for k, v in __import__("os").environ.items() if k != "FOCI_DEBUG"}
    proc = subprocess.run([FOCI, *args], cwd=tmp_path, capture_output=True, text=True, timeout=120, env=env)
    check_one_line(proc.returncode, proc.stdout, proc.stderr, case, inputs)
    assert snapshot(tmp_path, inputs) == before


def test_the_corpus_is_large_and_its_ids_unique():
    ids = [p.id for p in ALL]
    assert len(ids) == len(set(ids)) and len(ids) >= 150
    assert set(SUBPROCESS) <= set(ids)


def test_foci_debug_shows_the_traceback_behind_the_line(inputs, tmp_path, monkeypatch):
    monkeypatch.setenv("FOCI_DEBUG", "1")
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(app, ["demos", "info", str(inputs / "abc.h5")])
    assert result.exit_code != 0 and type(result.exception).__name__ == "DataFileError"
