"""Sweeps at scale: rollout cost against the controller's, worker scaling, a big grid.

Three measurements, each in the same run so that they share the machine's load:

1. **Rollout against step**: ``Scenario.run`` of the skate in every mode, its wall
   time per step against the controller's own step time (the sum of the rollout's
   ``step_time``) over ``--repeats`` runs: median and spread of the ratio.
2. **Workers**: rollouts per second of a sweep of ``--scaling`` rollouts on 1 and on 2
   worker processes (each sweep's wall time includes checking its space and forking
   its workers; the worker server they fork from is started once before, and timed
   on a row of its own), the speed-up, and the machine's own speed-up for plain
   Python loops in 1 and 2 processes, measured between the sweeps: the ceiling the
   sweep's is read against. A sweep's rate is what a long sweep's would be less
   what it pays once (checking its space, starting its workers, its last rollout
   running alone on 2 workers while the other worker has none left): 24 rollouts by
   default, so that those take half the share of its time they took with 12, over
   λ and λs (6 × 4) as a user's sweep of several keys is.
3. **The grid**: ``--grid`` rollouts of the skate (``--duration`` s each): in
   ``hqp`` a grid over λ (the toe gains), λs (the elbow-down gain) and level 0's
   damping, in ``dls`` over λ, λs and γ, on ``--workers`` processes; its wall time.
   Its tables are kept in ``--out`` (``hqp/`` and ``dls/``: ``results.parquet``)
   for the figures (:mod:`chester_qp.app.sweep.figures`).

Usage::

    python benchmarks/sweep.py                    # 1000 rollouts of the 20 s skate
    python benchmarks/sweep.py --grid 8 --scaling 4 --duration 1 --repeats 1
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import chester_qp as cq

try:
    from ._common import default_output, machine_line, write_table
except ImportError:  # run as a script: python benchmarks/sweep.py
    from _common import default_output, machine_line, write_table

SCRIPT = "sweep"
HEADERS = ["measure", "value", "spread", "goal", "met"]

#: The grids of the big sweep, per mode: ``{key: values}``, 10 × 10 × 5 each.
LAMBDA = [5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0, 60.0, 80.0]
LAMBDA_S = [1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 15.0, 20.0, 30.0, 50.0]
GRIDS = {
    "hqp": {
        "tasks.*_toe.gain": LAMBDA,
        "tasks.elbow_down.gain": LAMBDA_S,
        "controller.damping.0": [1e-6, 1e-5, 1e-4, 2e-4, 1e-3],
    },
    "dls": {
        "tasks.*_toe.gain": LAMBDA,
        "tasks.elbow_down.gain": LAMBDA_S,
        "controller.dls_damping": [0.02, 0.05, 0.1, 0.2, 0.5],
    },
}
#: A smaller grid with the same keys, holding the report's gains (λ = 20, λs = 10,
#: γ = 0.1) and the skate's level-0 damping (2e-4): 4 × 3 × 2 per mode.
REDUCED = {
    "hqp": {
        "tasks.*_toe.gain": [10.0, 20.0, 30.0, 50.0],
        "tasks.elbow_down.gain": [5.0, 10.0, 20.0],
        "controller.damping.0": [2e-4, 1e-3],
    },
    "dls": {
        "tasks.*_toe.gain": [10.0, 20.0, 30.0, 50.0],
        "tasks.elbow_down.gain": [5.0, 10.0, 20.0],
        "controller.dls_damping": [0.1, 0.3],
    },
}


def _grid(mode: str, count: int) -> dict[str, list[float]]:
    """The first keys' values cut so that the grid has about ``count`` points."""
    grid = {k: list(v) for k, v in GRIDS[mode].items()}
    while math.prod(len(v) for v in grid.values()) > count:
        longest = max(grid, key=lambda k: len(grid[k]))
        grid[longest] = grid[longest][::2] if len(grid[longest]) > 1 else grid[longest]
        if all(len(v) == 1 for v in grid.values()):
            break
    return grid


def rollout_ratio(duration: float, repeats: int) -> list[list[object]]:
    """Rows of ``Scenario.run`` wall time per step over the controller's step time."""
    skate = cq.load_scenario("skate")
    rows: list[list[object]] = []
    for mode in ("hqp", "weighted", "dls"):
        # The mode's kernels loaded before its first timed run (else that run's steps
        # take the loading, and its ratio reads near 1).
        skate.run(duration=0.5, mode=mode, solver="daqp")
        ratios, per_step = [], []
        for _ in range(repeats):
            start = time.perf_counter()
            rollout = skate.run(duration=duration, mode=mode, solver="daqp")
            wall = time.perf_counter() - start
            ratios.append(wall / float(np.sum(rollout.step_time)))
            per_step.append(wall / rollout.steps * 1e6)
        median = float(np.median(ratios))
        spread = 100 * (max(ratios) - min(ratios)) / median
        rows.append([
            f"Scenario.run / controller step, {mode} (run: {np.median(per_step):.0f} µs/step)",
            f"{median:.2f}x", f"{spread:.0f} %", "<= 1.5x", "yes" if median <= 1.5 else "no",
        ])  # fmt: skip
    return rows


def details_share(duration: float, repeats: int) -> list[list[object]]:
    """Rows of what reading a step's :class:`~chester_qp.StepInfo` details costs (the
    tasks' residuals, reach, condition matrices, active limits and bounds, which the
    controller computes only when read) against the controller's step: what a caller
    reading every step's details pays. ``Scenario.run`` does not: its recorder copies
    the step's rows (:attr:`~chester_qp.StepInfo.rows`) and derives the figures it
    records from them in batches."""
    skate = cq.load_scenario("skate")
    rows: list[list[object]] = []
    for mode in ("hqp", "weighted", "dls"):
        shares = []
        for _ in range(repeats):
            scenario = skate.copy()
            controller, prescribed = scenario.build_controller(mode=mode, solver="daqp")
            q, step, details = skate.q_start.copy(), 0.0, 0.0
            for k in range(1, skate.steps(duration) + 1):
                t_prev, t = (k - 1) * skate.dt, k * skate.dt
                if prescribed is not None:
                    prescribed.set_values(scenario.prescribed_values(t, q))
                scenario.set_targets(t_prev, t)
                start = time.perf_counter()
                q, info = controller.step(q, skate.dt)
                middle = time.perf_counter()
                info.task_residuals  # noqa: B018 (read: the details are computed)
                details += time.perf_counter() - middle
                step += middle - start
            shares.append(details / step)
        median = float(np.median(shares))
        spread = 100 * (max(shares) - min(shares)) / median
        rows.append([f"StepInfo details read per step / controller step, {mode} (what "
                     "Scenario.run no longer pays)", f"{median:.2f}x", f"{spread:.0f} %",
                     "", ""])  # fmt: skip
    return rows


def _timed_sweep(scenario: cq.Scenario, grid: dict, duration: float, workers: int,
                 out: Path) -> tuple[float, int, int]:  # fmt: skip
    """Wall time, rollouts and failed rollouts of one sweep into a fresh ``out``."""
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    frame = cq.sweep(scenario, grid, duration=duration, out=out, workers=workers)
    wall = time.perf_counter() - start
    return wall, len(frame), int((frame["status"] != "ok").sum())


def _busy_loop(count: int) -> int:
    """Pure Python work of a fixed size (no chester_qp, no NumPy)."""
    total = 0
    for i in range(count):
        total += i
    return total


def _machine_speedup(loops: int = 4, size: int = 4_000_000) -> float:
    """The machine's own 1 → 2 process speed-up: ``loops`` equal pure-Python loops in
    one process, then shared by a pool of two (what two cores give, whatever runs)."""
    import multiprocessing

    start = time.perf_counter()
    for _ in range(loops):
        _busy_loop(size)
    one = time.perf_counter() - start
    with multiprocessing.get_context("fork").Pool(2) as pool:
        start = time.perf_counter()
        pool.map(_busy_loop, [size] * loops)
        two = time.perf_counter() - start
    return one / two


#: The λs of the scaling sweeps: λ takes a quarter of their rollouts' values.
SCALING_LAMBDA_S = [2.0, 5.0, 10.0, 20.0]


def _scaling_grid(count: int) -> dict[str, list[float]]:
    """A grid of about ``count`` points over λ and λs, shaped as a user's sweep of
    several keys (whose values are checked together, one load per λ)."""
    elbow = SCALING_LAMBDA_S[: max(1, min(len(SCALING_LAMBDA_S), count))]
    toes = max(1, round(count / len(elbow)))
    return {
        "tasks.*_toe.gain": [float(v) for v in np.linspace(10.0, 40.0, toes)],
        "tasks.elbow_down.gain": elbow,
    }


def scaling(count: int, duration: float, repeats: int, folder: Path) -> list[list[object]]:
    """Rows of rollouts per second on 1 and 2 workers, the speed-up, and the machine's
    own speed-up measured between the sweeps."""
    scenario = cq.load_scenario("skate", overrides={"controller.mode": "hqp"})
    grid = _scaling_grid(count)
    count = math.prod(len(v) for v in grid.values())
    shape = " × ".join(f"{len(v)} {k}" for k, v in grid.items())
    rates: dict[int, list[float]] = {1: [], 2: []}
    machine: list[float] = []
    # The worker server (chester_qp imported, kernels loaded) starts with a process's
    # first sweep and serves every later one: started here, untimed by the sweeps, so
    # that the first of them (1 worker) does not pay it alone.
    start = time.perf_counter()
    _timed_sweep(scenario, {"tasks.*_toe.gain": [10.0, 20.0]}, 2 * scenario.dt, 1,
                 folder / "server")  # fmt: skip
    server = time.perf_counter() - start
    for _ in range(repeats):
        for workers in (1, 2):  # taking turns, so that both see the same load
            wall, done, _ = _timed_sweep(scenario, grid, duration, workers, folder / "scaling")
            rates[workers].append(done / wall)
        machine.append(_machine_speedup())
    rows: list[list[object]] = [
        ["starting the worker server and a first sweep of 2 two-step rollouts (once per "
         "process, not in the rates below)", f"{server:.1f} s", "", "", ""]
    ]  # fmt: skip
    for workers, values in rates.items():
        median = float(np.median(values))
        spread = 100 * (max(values) - min(values)) / median
        rows.append([f"rollouts/s, {workers} worker{'s' if workers > 1 else ''} "
                     f"({count} rollouts of {duration:g} s: {shape})", f"{median:.3f}",
                     f"{spread:.0f} %", "", ""])  # fmt: skip
    speedup = float(np.median(rates[2])) / float(np.median(rates[1]))
    rows.append(["speed-up 1 → 2 workers", f"{speedup:.2f}x", "", ">= 1.8x",
                 "yes" if speedup >= 1.8 else "no"])  # fmt: skip
    own = float(np.median(machine))
    own_spread = 100 * (max(machine) - min(machine)) / own
    rows.append(["the machine's own 1 → 2 speed-up (4 pure-Python loops in 1, then 2 "
                 "processes, between the sweeps)", f"{own:.2f}x", f"{own_spread:.0f} %",
                 "", ""])  # fmt: skip
    return rows


def big_grid(
    count: int, duration: float, workers: int, out: Path, reduced: bool = False
) -> list[list[object]]:
    """Rows of the big sweep's wall time, per mode and in all (with ``reduced``, the
    :data:`REDUCED` grids instead, and the time 1000 rollouts would take at their rate)."""
    rows: list[list[object]] = []
    total_wall, total = 0.0, 0
    for mode in ("hqp", "dls"):
        grid = REDUCED[mode] if reduced else _grid(mode, count // 2)
        scenario = cq.load_scenario("skate", overrides={"controller.mode": mode})
        wall, done, failed = _timed_sweep(scenario, grid, duration, workers, out / mode)
        total_wall, total = total_wall + wall, total + done
        keys = " × ".join(f"{len(v)} {k}" for k, v in grid.items())
        rows.append([f"{mode}: {done} rollouts ({keys}), {failed} failed", f"{wall:.0f} s",
                     "", "", ""])  # fmt: skip
    goal = 120.0 * total / 1000
    rows.append([f"{total} rollouts of the {duration:g} s skate on {workers} workers",
                 f"{total_wall:.0f} s ({total / total_wall:.3f}/s)", "",
                 f"<= {goal:.0f} s", "yes" if total_wall <= goal else "no"])  # fmt: skip
    if total != 1000:
        projected = 1000 * total_wall / total
        rows.append([f"1000 rollouts at that rate (projected from {total})",
                     f"{projected:.0f} s", "", "<= 120 s",
                     "yes" if projected <= 120 else "no"])  # fmt: skip
    return rows


#: The report's gains, and the skate's level-0 damping.
REPORT = {"tasks.*_toe.gain": 20.0, "tasks.elbow_down.gain": 10.0}
THIRD = {"hqp": ("controller.damping.0", 2e-4), "dls": ("controller.dls_damping", 0.1)}
TRACKING = "tracking.left.rms_mm.all + tracking.right.rms_mm.all"
CONDITION = "max(tracking.left.condition_max, tracking.right.condition_max)"


def figures(out: Path, folder: Path) -> list[str]:
    """The big sweep's figures into ``folder`` (heat maps per mode, Pareto fronts of
    both modes) and lines describing where the report's gains sit."""
    import pandas as pd

    from chester_qp.app.sweep.figures import best_settings, pareto_front, plot_heatmap, plot_pareto
    from chester_qp.app.sweep.objective import Objective

    frames = {}
    for mode in ("hqp", "dls"):
        frame = pd.read_parquet(out / mode / "results.parquet")
        frame["tracking_mm"] = Objective(TRACKING)(frame)
        frame["condition_max"] = Objective(CONDITION)(frame)
        frame["clearance_mm"] = frame["clearance.board"] * 1e3
        frames[mode] = frame
    both = pd.concat(list(frames.values()), ignore_index=True)
    lines = []
    for mode in ("hqp", "dls"):
        key, value = THIRD[mode]
        frame = frames[mode]
        plot_heatmap(frame, *REPORT, "tracking_mm", reduce="min",
                     marks={"report": REPORT}, path=folder / f"heatmap_{mode}.png",
                     title=f"{mode}: tracking RMS left + right (mm), best over {key}")  # fmt: skip
        at = frame[(frame["tasks.*_toe.gain"] == 20.0) & (frame["tasks.elbow_down.gain"] == 10.0)
                   & (frame[key] == value)]  # fmt: skip
        ok = frame[frame["status"] == "ok"]
        rank = int((ok["tracking_mm"] < at["tracking_mm"].iloc[0]).sum()) + 1 if len(at) else 0
        if len(at):
            point = at.iloc[0]
            lines.append(
                f"{mode} at λ = 20, λs = 10, {key} = {value:g}: tracking "
                f"{point['tracking_mm']:.2f} mm, largest condition number "
                f"{point['condition_max']:.3g}, board clearance {point['clearance_mm']:.1f} mm: "
                f"rank {rank} of {len(ok)} by tracking"
            )
        else:
            lines.append(f"{mode}: the report's point is not in the grid")
        lines.append(best_settings(frame, TRACKING, count=3))
        front = pareto_front(frame, "tracking_mm", "condition_max")
        lines.append(f"{mode}: {len(front)} rows on the tracking / condition Pareto front")
    marks = {"report (hqp)": {**REPORT, "controller.damping.0": 2e-4},
             "report (dls)": {**REPORT, "controller.dls_damping": 0.1}}  # fmt: skip
    plot_pareto(both, "tracking_mm", "condition_max", color_by="controller.mode", marks=marks,
                path=folder / "pareto_condition.png", log="y",
                title="tracking RMS (mm) against the largest condition number")  # fmt: skip
    both["minus_clearance_mm"] = -both["clearance_mm"]
    plot_pareto(both, "tracking_mm", "minus_clearance_mm", color_by="controller.mode",
                marks=marks, path=folder / "pareto_clearance.png",
                title="tracking RMS (mm) against minus the board clearance (mm)")  # fmt: skip
    return lines


def tuned(trials: int, duration: float, workers: int, out: Path) -> str:
    """Tune hqp's λ, λs and level-0 damping for the tracking of both toe groups (with
    a penalty on steps outside the limits), and the summary of the best settings
    against the report's gains, side by side."""
    from chester_qp.app.summary import format_summary
    from chester_qp.app.sweep import LogUniform, Uniform

    space = {
        "tasks.*_toe.gain": Uniform(5.0, 80.0),
        "tasks.elbow_down.gain": Uniform(1.0, 50.0),
        "controller.damping.0": LogUniform(1e-6, 1e-2),
    }
    objective = f"{TRACKING} + 10 * joint_limits.steps_outside"
    scenario = cq.load_scenario("skate", overrides={"controller.mode": "hqp"})
    result = cq.tune(scenario, space, objective, trials, duration=duration, out=out,
                     workers=workers)  # fmt: skip
    if result.best is None:
        return result.report()
    best = {k: result.best[k] for k in space}
    report = {**REPORT, "controller.damping.0": 2e-4}
    runs = []
    for settings in (report, best):
        loaded = cq.load_scenario("skate", overrides={"controller.mode": "hqp", **settings})
        runs.append(loaded.run(duration=duration).summary())
    labels = "  ".join(f"{k} = {v:.4g}" for k, v in best.items())
    return (
        f"{result.report()}\n\nfirst column: the report's gains (λ = 20, λs = 10, "
        f"ε₀ = 2e-4); second: the tuned ones ({labels})\n{format_summary(runs)}"
    )


def main(argv: Sequence[str] | None = None) -> list[list[object]]:
    """Run the measurements and print (and write) their table; returns its rows."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--grid", type=int, default=1000, help="rollouts of the big sweep")
    parser.add_argument("--scaling", type=int, default=24, help="rollouts per scaling sweep")
    parser.add_argument("--duration", type=float, default=20.0, help="seconds per rollout")
    parser.add_argument("--repeats", type=int, default=3, help="repeats of each measurement")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument(
        "--reduced", action="store_true", help="the 4 × 3 × 2 grids per mode, not --grid"
    )
    parser.add_argument("--out", help="folder of the big sweep's tables (default: a temporary one)")
    parser.add_argument("--skip", default="", help="comma-separated parts to leave out: "
                        "ratio, scaling, grid")  # fmt: skip
    parser.add_argument("--output", help=f"table file; default {default_output(SCRIPT)}")
    parser.add_argument(
        "--figures", help="with --out of a finished grid: write its figures into this folder"
    )
    parser.add_argument(
        "--tune", type=int, help="tune hqp with this many trials (into --out/tune) and stop"
    )
    args = parser.parse_args(argv)
    skip = {s.strip() for s in args.skip.split(",") if s.strip()}
    if args.tune:
        if not args.out:
            parser.error("--tune needs --out, the folder of its study")
        print(tuned(args.tune, args.duration, args.workers, Path(args.out) / "tune"))
        return []
    if args.figures:
        if not args.out:
            parser.error("--figures needs --out, the folder of a finished grid")
        for line in figures(Path(args.out), Path(args.figures)):
            print(line)
        return []
    load_start = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    scratch = Path(tempfile.mkdtemp(prefix="chester-sweep-bench-"))
    out = Path(args.out) if args.out else scratch / "grid"
    rows: list[list[object]] = []
    try:
        if "grid" not in skip:
            rows += big_grid(args.grid, args.duration, args.workers, out, args.reduced)
        if "ratio" not in skip:
            rows += rollout_ratio(args.duration, args.repeats)
            rows += details_share(args.duration, args.repeats)
        if "scaling" not in skip:
            rows += scaling(args.scaling, args.duration, args.repeats, scratch)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    notes = [
        f"load average {load_start:.2f} at the start; the machine is shared, so the "
        "ratios (peers in the same run) are what to read, not the absolute times",
        machine_line(),
    ]
    write_table(
        f"Sweeps of the skate ({args.duration:g} s rollouts)",
        HEADERS,
        rows,
        Path(args.output) if args.output else default_output(SCRIPT),
        notes,
    )
    return rows


if __name__ == "__main__":
    main(sys.argv[1:])
    sys.exit(0)
