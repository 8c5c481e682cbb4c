"""Ablation variants and the results page they are written into (no simulator)."""

from __future__ import annotations

import pytest

from foci_core.errors import FociError
from foci_core.results.ablation_tables import ablation_markdown
from foci_core.results.pages import write_section
from foci_core.results.suite import suite_mean
from foci_core.running.ablation import parse_variant


def test_variant_text_is_label_then_settings():
    assert parse_variant("5 demos: demos.count=5; simulator.perturbations.object_scale=[0.8, 1.2]", "--variant") == (
        "5 demos",
        ["demos.count=5", "simulator.perturbations.object_scale=[0.8, 1.2]"],
    )
    for bad in ("no colon", ": demos.count=5", "label:", "label: demos.count"):
        with pytest.raises(FociError, match="expected 'LABEL: key=value"):
            parse_variant(bad, "--variant")


def _row(label, per_task, eval_only=False):
    return {
        "variant": label,
        "folder": label,
        "eval_only": eval_only,
        "changes": [],
        "results": {
            "tasks": {
                t: {
                    "episodes": 4,
                    "success_mean": m,
                    "success_std": 0.0,
                    "failures": {"planning": round(4 * (1 - m))},
                    "training_seconds": 12.0,
                }
                for t, m in per_task.items()
            }
        },
    }


def test_ablation_table_averages_tasks_and_counts_failures():
    rows = [_row("base", {"a": 1.0, "b": 0.5}), _row("gt", {"a": 1.0, "b": 1.0}, eval_only=True)]
    assert suite_mean(rows[0]) == pytest.approx(0.75)
    text = ablation_markdown(rows, ["a", "b"], "foci ablate x.yaml")
    assert "| base | 100.0 ± 0.0 | 50.0 ± 0.0 | 75.0 |" in text
    assert "| base | 8 | 75.0 | 0.0 | 25.0 | 0.0 | 0.0 |" in text  # 2 of 8 episodes: planning
    assert "| gt | reused | reused |" in text and "| base | 12 | 12 |" in text
    assert "foci ablate x.yaml" in text
    assert "| gt | 100.0 ± 0.0 | 100.0 ± 0.0 | 100.0 | +33.3 % |" in text  # (100 - 75) / 75


def test_the_change_from_base_is_relative_and_left_out_without_a_base():
    rows = [_row("base", {"a": 0.589}), _row("all perturbations", {"a": 0.253}, eval_only=True)]
    assert "| all perturbations | 25.3 ± 0.0 | 25.3 | -57.0 % |" in ablation_markdown(rows, ["a"])
    assert "vs base" not in ablation_markdown(rows[1:], ["a"])


def test_a_section_is_replaced_in_place_and_the_rest_kept(tmp_path):
    page = tmp_path / "RESULTS.md"
    page.write_text("# Results\n\nIntro typed by a person.\n")
    write_section(page, "Main", "## Main\n\nfirst")
    write_section(page, "Other", "## Other\n\nx")
    write_section(page, "Main", "## Main\n\nsecond")
    text = page.read_text()
    assert text.startswith("# Results\n\nIntro typed by a person.")
    assert "second" in text and "first" not in text and text.count("<!-- foci:section Main -->") == 1
    assert text.index("Main") < text.index("Other")


def test_demos_can_be_recorded_with_other_simulator_settings_than_the_evaluation():
    from pathlib import Path

    from foci_core.errors import RecipeError
    from foci_core.recipes.recipe import load_recipe
    from foci_core.running.ablation import demos_folder

    suite = Path(__file__).resolve().parents[1] / "recipes" / "suite.yaml"
    plain = load_recipe(suite)
    assert plain.demo_simulator is None and plain.demo_simulator_choice is plain.parts["simulator"]
    sizes = load_recipe(
        suite,
        ["demos.simulator.perturbations.object_scale=[0.8,1.0]", "simulator.perturbations.object_scale=[1.05,1.25]"],
    )
    demo_sim, sim = sizes.demo_simulator.config, sizes.parts["simulator"].config
    assert demo_sim.perturbations.object_scale == (0.8, 1.0) and sim.perturbations.object_scale == (1.05, 1.25)
    assert demo_sim.camera == sim.camera  # merged over the simulator's settings, not in their place
    # the demos' folder follows the simulator they are recorded on, not the evaluation's
    same_demos = load_recipe(suite, ["demos.simulator.perturbations.object_scale=[0.8,1.0]"])
    assert demos_folder(sizes) == demos_folder(same_demos) != demos_folder(plain)
    for bad, said in (
        ("demos.simulator.perturbations.object_scale=2", "within 0.7..1.3"),
        ("demos.simulator.perturbationz=1", "accepted: camera"),
        ("demos.simulator.type=other", "change its settings only"),
    ):
        with pytest.raises(RecipeError, match=f"demos.simulator.*{said}"):
            load_recipe(suite, [bad])


def _demo_count_ablation(root):
    """An ablation folder as `foci ablate` leaves it: ablation.json and each variant's resolved
    recipe (only the keys the curve reads)."""
    import json

    import yaml

    variants = [
        ("base", [], 1, "foci", 0.4),
        ("3 demos", ["demos.count=3"], 3, "foci", 0.6),
        (
            "keyframe-bc",
            ["policy=keyframe-bc", "policy settings it does not accept dropped: horizon"],
            1,
            "keyframe-bc",
            0.1,
        ),
        ("keyframe-bc, 3 demos", ["policy.type=keyframe-bc", "demos.count=3"], 3, "keyframe-bc", 0.2),
    ]
    rows = []
    for label, changes, count, policy, success in variants:
        folder = label.replace(" ", "-").replace(",", "")
        (root / folder).mkdir(parents=True)
        (root / folder / "recipe.yaml").write_text(
            yaml.safe_dump({"demos": {"count": count}, "policy": {"type": policy}})
        )
        row = _row(label, {"a": success, "b": success})
        rows.append({**row, "folder": folder, "changes": changes})
    (root / "ablation.json").write_text(
        json.dumps({"command": "foci ablate x.yaml", "tasks": ["a", "b"], "variants": rows})
    )


def test_the_data_efficiency_curve_has_one_line_per_policy(tmp_path):
    from tests.conftest import foci_here

    root = tmp_path / "demos-ablate"
    _demo_count_ablation(root)
    ran = foci_here("report", root, "--curve", "demos.count")
    assert ran.returncode == 0, ran.stdout + ran.stderr
    assert "| base | 40.0 | 60.0 |" in ran.stdout
    assert "| policy.type=keyframe-bc | 10.0 | 20.0 |" in ran.stdout  # `--policy X` and `policy.type=X` alike
    assert (root / "curve-demos-count.png").stat().st_size > 1000
    page = tmp_path / "RESULTS.md"
    ran = foci_here("report", root, "--curve", "demos.count", "--into", page, "--section", "Demos")
    assert ran.returncode == 0, ran.stdout + ran.stderr
    text = page.read_text()
    assert "| line | demos.count = 1 | demos.count = 3 |" in text
    assert (
        "(results/demos-curve-demos-count.png)" in text
        and (tmp_path / "results" / "demos-curve-demos-count.png").is_file()
    )
    ran = foci_here("report", root, "--curve", "policy.type")
    assert ran.returncode != 0 and "'policy.type' is 'foci', not a number" in ran.stdout + ran.stderr


def test_the_table_gives_each_grounding_group_its_average_beside_the_tasks():
    from foci_core.results.suite import group_means

    grounding = {"a": "easy", "b": "hard", "c": "hard"}
    rows = [_row("base", {"a": 1.0, "b": 0.5, "c": 0.0}), _row("gt pose", {"a": 1.0, "b": 1.0, "c": 0.5}, True)]
    assert group_means(rows[0], grounding) == {"easy": pytest.approx(1.0), "hard": pytest.approx(0.25)}
    text = ablation_markdown(rows, ["a", "b", "c"], grounding=grounding)
    assert "| variant | a | b | c | average | easy average | hard average | vs base |" in text
    assert "| base | 100.0 ± 0.0 | 50.0 ± 0.0 | 0.0 ± 0.0 | 50.0 | 100.0 | 25.0 | - |" in text
    assert "| gt pose | 100.0 ± 0.0 | 100.0 ± 0.0 | 50.0 ± 0.0 | 83.3 | 100.0 | 75.0 | +66.7 % |" in text
    # a suite whose tasks are all easy gets only that group's column
    assert "hard average" not in ablation_markdown(rows, ["a"], grounding=grounding)


def test_a_run_report_gives_the_grounding_groups_their_averages(tmp_path):
    from foci_core.results.report import group_rows

    def task(mean, episodes=4):
        return {"episodes": episodes, "success_mean": mean, "success_std": 0.0, "failures": {}}

    summary = {"tasks": {"stack-cube": task(1.0), "open-drawer": task(0.5), "peg-insertion": task(0.25)}}
    assert group_rows(summary) == [
        "| *easy average* (2 tasks) | 75.0 | 8 | |",
        "| *hard average* (1 task) | 25.0 | 4 | |",
    ]
    assert group_rows({"tasks": {"stack-cube": task(1.0)}}) == []  # one group: the task rows say it
