"""The ``chester-qp sweep`` and ``chester-qp tune`` commands.

::

    chester-qp sweep [SCENARIO] [--grid KEY=[V1,V2,...]] [--uniform KEY=[LOW,HIGH]]
                     [--log-uniform KEY=[LOW,HIGH]] [--choice KEY=[V1,V2,...]]
                     [--space FILE.toml] [--samples N] [--seed S] [--set KEY=VALUE]
                     [--duration S] [--out DIR] [--engine processes|dask]
                     [--workers N] [--scheduler ADDRESS] [--retry-failed]
                     [--objective EXPR] [--figures]
    chester-qp tune [SCENARIO] --objective EXPR --trials N [the space options]
                    [--duration S] [--out DIR] [--engine ...] [--workers N]
                    [--scheduler ADDRESS] [--sampler tpe|random]

Values are TOML (``30``, ``[1e-4, 1e-6]``, ``"dls"``). A space file maps quoted
dotted keys to lists or distribution tables::

    "tasks.*_toe.gain" = [10, 20, 30]
    "controller.dls_damping" = { log_uniform = [0.01, 1.0] }
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ...errors import ScenarioError

__all__ = ["add_commands"]


def _space(args: argparse.Namespace) -> dict[str, Any]:
    """The space of the command line: the file's, then each option's."""
    from ..scenario.overrides import parse_assignment

    space: dict[str, Any] = {}
    if args.space:
        if sys.version_info >= (3, 11):
            import tomllib
        else:  # pragma: no cover - Python 3.10
            import tomli as tomllib
        try:
            space.update(tomllib.loads(Path(args.space).read_text("utf-8")))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
            raise ScenarioError(f"space file {args.space}: cannot be read: {error}") from None
    for option, kind in (("grid", None), ("uniform", "uniform"),
                         ("log_uniform", "log_uniform"), ("choice", "choice")):  # fmt: skip
        for text in getattr(args, option) or []:
            key, value = parse_assignment(text)
            if not isinstance(value, list):
                name = option.replace("_", "-")
                raise ScenarioError(f"--{name} {key}: give a TOML list [...], got {value!r}")
            space[key] = value if kind is None else {kind: value}
    if not space:
        raise ScenarioError("a sweep needs a space: --grid, --uniform, … or --space FILE")
    return space


def _scenario_and_options(args: argparse.Namespace, suffix: str) -> tuple[Any, dict[str, Any]]:
    """The scenario of the command line (with its ``--set`` overrides), and the
    options that ``sweep`` and ``tune`` both take: the space, where to write (default
    ``sweeps/SCENARIO{suffix}/``), the rollouts' duration, the engine and the seed."""
    from ..scenario import load_scenario
    from ..scenario.overrides import parse_assignment

    overrides = dict(parse_assignment(text) for text in args.set or [])
    scenario = load_scenario(args.scenario, overrides=overrides)
    options = {
        "space": _space(args),
        "duration": args.duration,
        "out": Path(args.out) if args.out else Path("sweeps") / f"{scenario.name}{suffix}",
        "engine": args.engine,
        "workers": args.workers,
        "scheduler": args.scheduler,
        "seed": args.seed,
    }
    return scenario, options


def _sweep_command(args: argparse.Namespace) -> int:
    from .figures import best_settings, save_sweep_figures
    from .sweep import sweep

    scenario, options = _scenario_and_options(args, "")
    frame = sweep(scenario, **options, samples=args.samples, retry_failed=args.retry_failed)
    out = options["out"]
    failed = int((frame["status"] != "ok").sum())
    print(f"{len(frame)} rollouts, {failed} failed: {out / 'results.parquet'}")
    if args.objective:
        print(best_settings(frame, args.objective))
    if args.figures:
        for path in save_sweep_figures(frame, out, args.objective):
            print(f"  {path}")
    return 0


def _tune_command(args: argparse.Namespace) -> int:
    from .tune import tune

    scenario, options = _scenario_and_options(args, "-tune")
    result = tune(
        scenario, objective=args.objective, trials=args.trials, sampler=args.sampler, **options
    )
    print(result.report())
    return 0


def _add_space_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "scenario", nargs="?", default="skate", help="a scenario name or .toml path"
    )
    for option, what in (
        ("--grid", "KEY=[V1,V2,...]: values of a grid key (the grid is their product)"),
        ("--uniform", "KEY=[LOW,HIGH]: a uniform distribution"),
        ("--log-uniform", "KEY=[LOW,HIGH]: a log-uniform distribution"),
        ("--choice", "KEY=[V1,V2,...]: a choice, each value as likely"),
    ):
        parser.add_argument(option, action="append", metavar="KEY=LIST", help=what)
    parser.add_argument("--space", help="a TOML file of the space (keys quoted)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the draws; default 0")
    parser.add_argument(
        "--set", action="append", metavar="KEY=VALUE", help="a fixed override of every rollout"
    )
    parser.add_argument("--duration", type=float, help="seconds per rollout; default the file's")
    parser.add_argument("--engine", default="processes", help="processes (default) or dask")
    parser.add_argument("--workers", type=int, help="worker processes; default: every core")
    parser.add_argument(
        "--scheduler", help="address of a running Dask scheduler (with --engine dask)"
    )


def add_commands(commands: Any) -> None:
    """Register ``sweep`` and ``tune`` in ``chester-qp``'s sub-command parsers."""
    sweep = commands.add_parser(
        "sweep",
        help="run a scenario over a grid or random settings, in parallel",
        description="Run a scenario at every point of a space of settings on local "
        "processes or a Dask cluster; every finished row is written to OUT/rows/ and "
        "OUT/results.parquet. Run again into the same OUT, it runs only what is missing.",
    )
    _add_space_options(sweep)
    sweep.add_argument("--samples", type=int, help="draws of the distributions per grid point")
    sweep.add_argument("--out", help="the sweep's folder; default sweeps/SCENARIO/")
    sweep.add_argument(
        "--retry-failed", action="store_true", help="run again the rows that hold an error"
    )
    sweep.add_argument("--objective", help="an expression of the figures: print the best rows")
    sweep.add_argument(
        "--figures", action="store_true", help="write heat maps and the Pareto front into OUT"
    )
    sweep.set_defaults(handler=_sweep_command)

    tune = commands.add_parser(
        "tune",
        help="search a space of settings for the least objective (Optuna)",
        description="An Optuna study over a space of settings, its trials run on "
        "local processes or a Dask cluster, stored in OUT so that it resumes.",
    )
    _add_space_options(tune)
    tune.add_argument(
        "--objective", required=True, help="an expression of the summary's figures to minimise"
    )
    tune.add_argument("--trials", type=int, required=True, help="trials the study should have")
    tune.add_argument("--sampler", default="tpe", help="tpe (default) or random")
    tune.add_argument("--out", help="the study's folder; default sweeps/SCENARIO-tune/")
    tune.set_defaults(handler=_tune_command)
