"""The ``chester-qp`` command line.

::

    chester-qp info                              the model's joints, limits and frames
    chester-qp scenarios                         the shipped scenarios
    chester-qp run [SCENARIO] [--mode hqp|weighted|dls] [--solver NAME]
                   [--duration S] [--out DIR] [--video] [--no-plots] [--set KEY=VALUE ...]
    chester-qp compare [SCENARIO] [--modes hqp,dls] [--with SCENARIO] [--out DIR]
                       [--video] [--no-plots] [--set KEY=VALUE ...]
    chester-qp render LOG.npz [--scenario NAME] [--out FILE.mp4] [--fps N] [--floor fixed|follow]
    chester-qp view LOG.npz [LOG.npz …] [--host H] [--port P]   replay in the browser
    chester-qp live [SCENARIO] [--mode M] [--host H] [--port P]  live, with draggable goals
    chester-qp sweep [SCENARIO] [--grid KEY=[...]] ... [--engine processes|dask]
    chester-qp tune [SCENARIO] --objective EXPR --trials N [--uniform KEY=[LOW,HIGH]] ...

Errors of chester_qp (an unknown scenario, mode or solver, a malformed file, a
damaged log, an output folder that cannot be written to) print one line on stderr and
exit with code 2, as command-line mistakes do; they are found before a run starts
where they can be.

``run`` and ``compare`` write their files into the output folder together, once all
are complete (:class:`~chester_qp.app.files.OutputFolder`): interrupted, they leave
the folder as it was; ``summary.json`` records the run's id and the SHA-256 of each
of its files (:func:`~chester_qp.app.files.check_outputs`). ``render`` writes its
video whole or not at all.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from ..errors import ChesterError, InvalidInputError
from .camera import FPS_RANGE
from .choices import check_run_choices

_DEFAULT_SCENARIO = "skate"


def _info(args: argparse.Namespace) -> int:
    from ..model.robot import Chester

    print(Chester().describe())
    return 0


def _scenarios(args: argparse.Namespace) -> int:
    from .scenario import list_scenarios, load_scenario

    names = list_scenarios()
    width = max((len(n) for n in names), default=0)
    for name in names:
        # A scenario whose model needs an optional package (example-robot-data's arm)
        # is listed with the reason it cannot load here; the others are still listed.
        try:
            scenario = load_scenario(name)
        except ChesterError as error:
            reason = str(error).splitlines()[0]
            print(f"{name:<{width}}  cannot load here: {reason}")
            continue
        print(f"{name:<{width}}  {scenario.duration:5.1f} s  {scenario.description}")
    return 0


def _run(scenario, mode: str, solver: str | None, duration: float | None):
    """One run of ``scenario``, with a progress bar on stderr when it is slow."""
    from .progress import ProgressBar

    with ProgressBar(f"{scenario.name} {mode}") as bar:
        return scenario.run(duration=duration, mode=mode, solver=solver, progress=bar)


def _render(rollout, scenario, path: Path, floor: str | None, fps: float | None = None) -> Path:
    from .progress import ProgressBar
    from .render import render_rollout

    with ProgressBar(f"render {path.name}", delay=0.5) as bar:
        return render_rollout(rollout, scenario, path, fps=fps, floor=floor, progress=bar)


def _print_written(paths: Sequence[Path]) -> None:
    print("\nwritten:")
    for path in paths:
        print(f"  {path}")


def _run_command(args: argparse.Namespace) -> int:
    from .files import OutputFolder
    from .plots import save_figures
    from .scenario import load_scenario
    from .summary import format_summary

    check_run_choices([args.mode] if args.mode else [], args.solver)
    scenario = load_scenario(args.scenario, overrides=_overrides(args))
    scenario.steps(args.duration)  # a duration too long for the machine, before anything
    out = Path(args.out) if args.out else Path("runs") / scenario.name
    mode = args.mode or scenario.controller_settings.get("mode", "hqp")
    with OutputFolder(out) as folder:  # refuses a folder it cannot write into, at once
        rollout = _run(scenario, mode, args.solver, args.duration)
        summary = rollout.summary()
        print(format_summary(summary))
        staged = [rollout.save(folder.staging / "log.npz")]
        if not args.no_plots:
            staged += save_figures(rollout, folder.staging)
        if args.video:
            video = folder.staging / f"{scenario.name}.mp4"
            staged.append(_render(rollout, scenario, video, args.floor))
        written = folder.commit(staged, summary)
    _print_written(written)
    return 0


def _compare_command(args: argparse.Namespace) -> int:
    from .files import OutputFolder
    from .plots import save_figures
    from .scenario import load_scenario
    from .summary import format_summary, run_labels

    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    if not modes:
        raise InvalidInputError(f"--modes needs at least one mode, got {args.modes!r}")
    check_run_choices(modes, args.solver)
    scenario = load_scenario(args.scenario, overrides=_overrides(args))
    scenarios = [scenario] + [load_scenario(name) for name in args.with_ or []]
    for each in scenarios:
        each.steps(args.duration)
    out = Path(args.out) if args.out else Path("runs") / scenario.name / "compare"
    with OutputFolder(out) as folder:
        rollouts = [
            _run(each, mode, args.solver, args.duration) for each in scenarios for mode in modes
        ]
        summaries = [r.summary() for r in rollouts]
        labels = run_labels(rollouts)
        print(format_summary(summaries))
        staged = [
            rollout.save(folder.staging / f"log_{_file_part(label)}.npz")
            for label, rollout in zip(labels, rollouts)
        ]
        if not args.no_plots:
            staged += save_figures(rollouts, folder.staging)
        if args.video:
            for label, rollout in zip(labels, rollouts):
                path = folder.staging / f"{scenario.name}_{_file_part(label)}.mp4"
                staged.append(_render(rollout, scenario, path, args.floor))
        written = folder.commit(staged, dict(zip(labels, summaries)), labelled=True)
    _print_written(written)
    return 0


def _overrides(args: argparse.Namespace) -> dict:
    """The ``--set KEY=VALUE`` options as the overrides of :func:`load_scenario`."""
    from .scenario.overrides import parse_assignment

    return dict(parse_assignment(text) for text in args.set or [])


def _file_part(label: str) -> str:
    """A run label made safe for a file name (``"hqp (osqp)"`` → ``"hqp_osqp"``)."""
    return "".join(c if c.isalnum() else "_" for c in label).strip("_").replace("__", "_")


def _render_command(args: argparse.Namespace) -> int:
    from .camera import check_fps
    from .files import writable_folder
    from .rollout import Rollout
    from .scenario import load_scenario

    if args.fps is not None:
        check_fps(args.fps, "--fps")
    log = Path(args.log)
    rollout = Rollout.load(log)
    scenario = load_scenario(args.scenario or rollout.scenario)
    out = Path(args.out) if args.out else log.with_name(f"{scenario.name}.mp4")
    writable_folder(out.parent, "the video's folder")
    _print_written([_render(rollout, scenario, out, args.floor, args.fps)])
    return 0


def _add_run_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "scenario",
        nargs="?",
        default=_DEFAULT_SCENARIO,
        help=f"a scenario name (see 'chester-qp scenarios') or a .toml path; "
        f"default {_DEFAULT_SCENARIO}",
    )
    parser.add_argument(
        "--solver", help="QP backend (daqp, osqp, proxqp, …); default: the scenario's"
    )
    parser.add_argument(
        "--duration", type=float, help="seconds to run; default: the scenario's duration"
    )
    parser.add_argument("--video", action="store_true", help="also render an MP4 video")
    parser.add_argument(
        "--floor",
        choices=("fixed", "follow"),
        help="video floor: where the scenario puts it (fixed) or just under Chester (follow)",
    )
    parser.add_argument("--no-plots", action="store_true", help="do not write the figures")
    parser.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="replace a value of the scenario file, by its dotted TOML path "
        "(tasks.front_right_toe.gain=30, controller.damping=[1e-4,1e-6]); repeatable",
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``chester-qp`` and its sub-commands."""
    parser = argparse.ArgumentParser(
        prog="chester-qp",
        description="QP-based task-priority control of Chester, the snowboarding SpotMicro.",
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    info = commands.add_parser("info", help="print the model's joints, limits and frames")
    info.set_defaults(handler=_info)

    scenarios = commands.add_parser("scenarios", help="list the shipped scenarios")
    scenarios.set_defaults(handler=_scenarios)

    run = commands.add_parser(
        "run",
        help="run a scenario; write its figures, summary.json and log.npz",
        description="Run a scenario, print its summary table and write into --out the "
        "figures (joint values, condition numbers, tracking errors), summary.json, "
        "log.npz and, with --video, SCENARIO.mp4.",
    )
    _add_run_options(run)
    run.add_argument("--mode", help="hqp (strict priority), weighted, or dls (the report's)")
    run.add_argument("--out", help="output folder; default runs/SCENARIO/")
    run.set_defaults(handler=_run_command)

    compare = commands.add_parser(
        "compare",
        help="run several modes and draw them on the same axes",
        description="Run a scenario in several controller modes, print their summaries "
        "side by side and write into --out the shared figures, summary.json and one log "
        "per mode.",
    )
    _add_run_options(compare)
    compare.add_argument(
        "--modes", default="hqp,dls", help="comma-separated modes; default hqp,dls"
    )
    compare.add_argument("--out", help="output folder; default runs/SCENARIO/compare/")
    compare.add_argument(
        "--with",
        dest="with_",
        action="append",
        metavar="SCENARIO",
        help="another scenario run in the same modes, drawn on the same axes (e.g. "
        "compare skate_clearance --with skate); may be given more than once",
    )
    compare.set_defaults(handler=_compare_command)

    render = commands.add_parser(
        "render",
        help="render a saved log to an MP4 video",
        description="Render a log written by 'chester-qp run' (log.npz) to an MP4 video.",
    )
    render.add_argument("log", help="the log (.npz) to render")
    render.add_argument(
        "--scenario", help="scenario name or .toml path; default: the one named in the log"
    )
    render.add_argument("--out", help="video file; default SCENARIO.mp4 beside the log")
    render.add_argument(
        "--fps",
        type=float,
        help=f"frames per second, {FPS_RANGE[0]:g} to {FPS_RANGE[1]:g}; default: the "
        "scenario's [render] fps",
    )
    render.add_argument(
        "--floor",
        choices=("fixed", "follow"),
        help="where the scenario puts the floor (fixed) or just under Chester (follow)",
    )
    render.set_defaults(handler=_render_command)

    from .viewer.commands import add_commands  # the browser viewer's view and live

    add_commands(commands, _DEFAULT_SCENARIO)

    from .sweep.cli import add_commands as add_sweep_commands

    add_sweep_commands(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``chester-qp``; returns the process exit code.

    Parameters
    ----------
    argv
        The arguments (without the program name); default ``sys.argv[1:]``.

    Returns
    -------
    int
        0 on success; 2 for a usage error or a :class:`~chester_qp.ChesterError`
        (its message is printed on stderr).
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # argparse exits on usage errors and --help
        return int(exit_.code or 0) if not isinstance(exit_.code, str) else 2
    if not getattr(args, "handler", None):
        parser.print_help()
        return 0
    try:
        return args.handler(args)
    except ChesterError as error:
        print(f"chester-qp: error: {error}", file=sys.stderr)
        return 2
    except OSError as error:  # an output folder that is a file, a disk that is full, …
        print(f"chester-qp: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("chester-qp: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
