"""The segmentation plugin's commands: `foci segment`, `foci analyze variance|intervals` and
`foci calibrate penalty|sweep`. Each works with any registered segmenter.

Attached through the `foci_register_commands` hook; heavy modules load inside the commands.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from foci_core.cli import FociTyper, console, err_console, print_json, print_table

SEGMENTER_HELP = "Segmenter name or alias (see `foci plugins --kind segmenter`)."
SET_HELP = "Segmenter parameter key=value (repeatable)."


def _fmt(x) -> str:
    return "—" if x is None else f"{x:.2f}"


def attach(app: typer.Typer) -> None:
    _attach_segment(app)
    _attach_analyze(app)
    _attach_calibrate(app)


def _attach_segment(app: typer.Typer) -> None:
    @app.command("segment")
    def segment(
        file: Path = typer.Argument(..., help="Demo file (HDF5, as written by `foci demos`)."),
        segmenter: str = typer.Option(
            "pelt", "--segmenter", "-s", help="Segmenter name or alias: pelt, fixed10/15/20, none, ..."
        ),
        settings: list[str] | None = typer.Option(None, "--set", help=SET_HELP),
        demo: int | None = typer.Option(None, "--demo", help="Only the demo at this position in the file."),
        plot: Path | None = typer.Option(
            None, "--plot", help="Write the segmentation figure of the first demo here (PNG)."
        ),
        as_json: bool = typer.Option(False, "--json", help="Print JSON."),
    ) -> None:
        """Interaction segments (t_s to t_g) and change points of every subtask of every demo."""
        from foci_core.data.inputs import build_part, read_demo_file, task_of
        from foci_core.errors import FociError
        from foci_core.files import atomic_output, check_output_file

        if plot is not None:
            check_output_file(plot, "--plot", suffixes=(".png",))
        demos = read_demo_file(file)
        if demo is not None:
            if not 0 <= demo < len(demos):
                raise FociError(f"--demo {demo}: {file} holds demos 0..{len(demos) - 1}")
            demos = [demos[demo]]
        part = build_part("segmenter", segmenter, settings or [])
        records = []
        for d in demos:
            task = task_of(d.task)
            records.append((d, task, part.segment(d, task)))
        if plot is not None:
            from .plotting import plot_segmentation

            d, task, segs = records[0]
            with atomic_output(plot) as tmp:
                plot_segmentation(d, task, segs, tmp)
        if as_json:
            print_json(
                {
                    "file": str(file),
                    "segmenter": segmenter,
                    "params": part.config.model_dump(),
                    "demos": [
                        {
                            "task": d.task,
                            "seed": int(d.seed),
                            "length": d.length,
                            "segments": [s.to_dict() for s in segs],
                        }
                        for d, _, segs in records
                    ],
                    "plot": str(plot) if plot else None,
                }
            )
            return
        rows = []
        for d, _, segs in records:
            for s in segs:
                rows.append(
                    [
                        d.task,
                        d.seed,
                        s.subtask_index,
                        s.kind.value,
                        f"{s.source} → {s.target}",
                        s.t_start,
                        s.t_goal,
                        s.length,
                        ", ".join(map(str, s.change_points)) or "-",
                    ]
                )
        print_table(
            f"Interaction segments ({segmenter}) of {file}",
            ["task", "seed", "#", "kind", "source → target", "t_s", "t_g", "length", "change points"],
            rows,
        )
        if plot is not None:
            d = records[0][0]
            console.print(f"plot of {d.task} seed {d.seed} written to {plot}", highlight=False, markup=False)


def _attach_analyze(app: typer.Typer) -> None:
    group = FociTyper(help="Analyse the interaction segments of a demo file.")
    app.add_typer(group, name="analyze")

    @group.command("variance")
    def variance(
        file: Path = typer.Argument(..., help="Demo file with several demos of a task."),
        segmenter: str = typer.Option("pelt", "--segmenter", "-s", help=SEGMENTER_HELP),
        settings: list[str] | None = typer.Option(None, "--set", help=SET_HELP),
        waypoints: int = typer.Option(50, "--waypoints", min=2, help="Resampled waypoints per trajectory."),
        as_json: bool = typer.Option(False, "--json", help="Print JSON."),
    ) -> None:
        """Cross-demo translation (cm) / rotation (deg) std: full TCP trajectories vs GOI/OOI segments."""
        from foci_core.data.inputs import build_part, group_by_task, read_demo_file

        from .analysis import variability

        part = build_part("segmenter", segmenter, settings or [])
        reports = [
            variability(demos, task, part, waypoints)
            for task, demos in group_by_task(read_demo_file(file), 2, "a spread across demos", file)
        ]
        if as_json:
            print_json({"file": str(file), "reports": reports})
            return
        rows = []
        for r in reports:
            full = r["full"]
            rows.append(
                [
                    f"{r['task']} ({r['demos']} demos)",
                    "full: TCP in world",
                    _fmt(full["translation_cm"]),
                    _fmt(full["rotation_deg"]),
                    "",
                    "",
                    "",
                ]
            )
            for s in r["subtasks"]:
                rows.append(
                    [
                        "",
                        f"{s['kind']} {s['subtask']}: {s['source']} in {s['target']}",
                        _fmt(s["translation_cm"]),
                        _fmt(s["rotation_deg"]),
                        _fmt(s["translation_reduction_pct"]),
                        _fmt(s["rotation_reduction_pct"]),
                        _fmt(s["interval_mean"]),
                    ]
                )
        print_table(
            f"Cross-demo std of {file} ({segmenter}, {waypoints} waypoints); "
            "t = translation (cm), r = rotation (deg), len = mean interval (frames)",
            ["task", "trajectory", "t std", "r std", "t ↓%", "r ↓%", "len"],
            rows,
        )

    @group.command("intervals")
    def intervals_cmd(
        file: Path = typer.Argument(..., help="Demo file."),
        segmenter: str = typer.Option("pelt", "--segmenter", "-s", help=SEGMENTER_HELP),
        settings: list[str] | None = typer.Option(None, "--set", help=SET_HELP),
        as_json: bool = typer.Option(False, "--json", help="Print JSON."),
    ) -> None:
        """Interval length (frames) mean and std per subtask kind."""
        from foci_core.data.inputs import build_part, group_by_task, read_demo_file

        from .analysis import intervals

        part = build_part("segmenter", segmenter, settings or [])
        reports = [intervals(demos, task, part) for task, demos in group_by_task(read_demo_file(file))]
        if as_json:
            print_json({"file": str(file), "reports": reports})
            return
        rows = [
            [
                r["task"],
                k,
                v["count"],
                f"{v['mean']:.1f}",
                f"{v['std']:.1f}",
                v["min"],
                v["max"],
                f"{v['fraction_mean']:.2f}",
            ]
            for r in reports
            for k, v in r["kinds"].items()
        ]
        print_table(
            f"Interaction interval lengths of {file} ({segmenter})",
            ["task", "kind", "segments", "mean", "std", "min", "max", "of subtask"],
            rows,
        )


def _parse_values(text: str) -> list[Any]:
    import yaml

    from foci_core.errors import FociError

    values = []
    for item in (t.strip() for t in text.split(",")):
        value = yaml.safe_load(item) if item else None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise FociError(f"--values {text!r}: give numbers separated by commas, e.g. --values 5,10,15")
        values.append(value)
    if len(values) < 2:
        raise FociError(f"--values {text!r}: a sweep needs at least two values")
    return values


def _calibrate(
    files: list[Path],
    segmenter: str,
    parameter: str,
    values: list[Any],
    settings: list[str],
    length_term: str,
    waypoints: int,
    plot: Path | None,
    as_json: bool,
    recipe: Path | None = None,
) -> None:
    from rich.progress import Progress

    from foci_core.data.inputs import build_part, group_by_task, parse_settings, read_demo_file
    from foci_core.errors import FociError
    from foci_core.files import atomic_output, check_output_file
    from foci_core.plugins.registry import get_registry

    from .calibration import LENGTH_TERMS, calibrate, value_in_use

    if length_term not in LENGTH_TERMS:
        raise FociError(f"--length-term {length_term!r}: accepted: {', '.join(LENGTH_TERMS)}")
    if plot is not None:
        check_output_file(plot, "--plot", suffixes=(".png",))
    fixed = parse_settings(settings)
    if parameter in fixed:
        raise FociError(f"--set {parameter}=...: {parameter} is the parameter being swept; leave it out")
    spec, _ = get_registry().resolve("segmenter", segmenter)
    if parameter not in spec.config_class.model_fields:
        accepted = ", ".join(sorted(spec.config_class.model_fields)) or "none"
        raise FociError(
            f"--param {parameter}: segmenter '{segmenter}' has no such parameter; its parameters: {accepted}"
        )
    in_use = value_in_use(segmenter, parameter, None if recipe is None else str(recipe))
    built = {v: build_part("segmenter", segmenter, [*settings, f"{parameter}={v}"]) for v in values}
    groups = []
    for f in files:
        groups.extend(group_by_task(read_demo_file(f), 2, f"the {parameter} calibration (a spread across demos)", f))
    names = [t.name for t, _ in groups]
    if len(set(names)) != len(names):
        raise FociError(f"a task appears in more than one file: {names}; give each task's demos once")
    with Progress(console=err_console, transient=True) as bar:
        job = bar.add_task(f"segmenting at each {parameter}", total=len(groups) * len(values))
        result = calibrate(
            groups,
            values,
            built.__getitem__,
            waypoints,
            length_term,
            progress=lambda: bar.advance(job),
            parameter=parameter,
        )
    result["segmenter"] = segmenter
    result["in_use"] = in_use
    if plot is not None:
        from .plotting import plot_calibration

        with atomic_output(plot) as tmp:
            plot_calibration(result, tmp)
    if as_json:
        print_json({"files": [str(f) for f in files], **result, "plot": str(plot) if plot else None})
        return
    rows = []
    for i, value in enumerate(result["values"]):
        per_task = [t["sweep"][i] for t in result["tasks"]]
        rows.append(
            [
                str(value),
                f"{result['mean_score'][i]:.3f}",
                *[f"{r['score']:.2f} ({r['interval_frames']:.0f} fr)" for r in per_task],
                " ".join(
                    mark
                    for mark, here in (
                        ("◀ best", value == result["best_value"]),
                        (f"◀ in use ({in_use['from']})", value == in_use["value"]),
                    )
                    if here
                ),
            ]
        )
    print_table(
        f"{segmenter} {parameter} calibration ({length_term}); cells: task score (mean interval)",
        [parameter, "mean score", *names, ""],
        rows,
    )
    console.print(
        f"best {parameter}: {result['best_value']}; in use: {in_use['value']} ({in_use['from']})",
        highlight=False,
        markup=False,
        soft_wrap=True,
    )
    if plot is not None:
        console.print(f"plot written to {plot}", highlight=False, markup=False, soft_wrap=True)


# what `calibrate penalty` and `calibrate sweep` both take
FILES = typer.Argument(..., help="Demo files (10 or so demos per task).")
LENGTH_TERM = typer.Option(
    "completeness",
    "--length-term",
    help="completeness: score 1 - normalised length; compactness: + length.",
)
WAYPOINTS = typer.Option(50, "--waypoints", min=2, help="Resampled waypoints per segment.")
PLOT = typer.Option(None, "--plot", help="Write the calibration figure here (PNG).")
AS_JSON = typer.Option(False, "--json", help="Print JSON.")
IN_USE = typer.Option(
    None,
    "--recipe",
    help="Recipe whose value of the parameter the table and plot mark as in use "
    "(e.g. recipes/suite.yaml); default: the segmenter's default.",
)


def _attach_calibrate(app: typer.Typer) -> None:
    group = FociTyper(help="Calibrate segmentation parameters on development demos.")
    app.add_typer(group, name="calibrate")

    @group.command("penalty")
    def penalty(
        files: list[Path] = FILES,
        segmenter: str = typer.Option("pelt", "--segmenter", "-s", help="A segmenter with a `penalty` parameter."),
        settings: list[str] | None = typer.Option(None, "--set", help="Other parameter key=value (not penalty)."),
        values: str = typer.Option(
            ",".join(f"{0.1 * i:.1f}" for i in range(11)), "--values", help="Penalties to try, comma-separated."
        ),
        length_term: str = LENGTH_TERM,
        waypoints: int = WAYPOINTS,
        plot: Path | None = PLOT,
        as_json: bool = AS_JSON,
        recipe: Path | None = IN_USE,
    ) -> None:
        """Sweep the penalty beta (0, 0.1, ..., 1); score variance and interval length per task; lowest mean wins."""
        tried = _parse_values(values)
        _calibrate(files, segmenter, "penalty", tried, settings or [], length_term, waypoints, plot, as_json, recipe)

    @group.command("sweep")
    def sweep(
        files: list[Path] = FILES,
        segmenter: str = typer.Option(..., "--segmenter", "-s", help=SEGMENTER_HELP),
        parameter: str = typer.Option(..., "--param", help="The numeric parameter to sweep (e.g. frames)."),
        values: str = typer.Option(..., "--values", help="Its values, comma-separated (e.g. 5,10,15,20)."),
        settings: list[str] | None = typer.Option(None, "--set", help="Other parameter key=value."),
        length_term: str = LENGTH_TERM,
        waypoints: int = WAYPOINTS,
        plot: Path | None = PLOT,
        as_json: bool = AS_JSON,
        recipe: Path | None = IN_USE,
    ) -> None:
        """Sweep any numeric parameter of any segmenter, scored as `calibrate penalty` scores beta."""
        tried = _parse_values(values)
        _calibrate(files, segmenter, parameter, tried, settings or [], length_term, waypoints, plot, as_json, recipe)
