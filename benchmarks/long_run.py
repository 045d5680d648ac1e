"""A long skate: do the hard constraints stay exact and the memory flat?

Runs the skate for ``--steps`` steps (default 100 000, 1000 s of skating) in one mode
and keeps only running maxima: the drift of the locked joints from their start
values, the error of every coupling, and how far any joint passes a limit. Every
``--every`` steps it prints those maxima, the resident memory (``VmRSS``) and
tracemalloc's traced size, and it ends with a verdict.

Usage::

    python benchmarks/long_run.py                 # 100 000 steps of hqp + daqp
    python benchmarks/long_run.py --steps 20000 --no-tracemalloc
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
import tracemalloc
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import chester_qp as cq

try:
    from ._common import default_output, machine_line, write_table
except ImportError:  # run as a script: python benchmarks/long_run.py
    from _common import default_output, machine_line, write_table

SCRIPT = "long_run"
HEADERS = [
    "step",
    "t (s)",
    "max lock drift",
    "max coupling error",
    "max limit excess",
    "RSS MiB",
    "traced KiB",
    "traced peak KiB",
    "µs/step",
]
# Verdict thresholds: exact equalities hold to round-off, limits are never passed, and
# the memory does not grow after the first checkpoint.
LOCK_TOLERANCE = 0.0
COUPLING_TOLERANCE = 1e-9
LIMIT_TOLERANCE = 1e-9
RSS_GROWTH_MIB = 4.0
TRACED_GROWTH_KIB = 512.0


def rss_mib() -> float:
    """Resident set size now (``VmRSS`` of ``/proc/self/status``), else the peak RSS."""
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0 * 1024.0 if sys.platform == "darwin" else 1024.0)


@dataclass
class Checkpoint:
    """The state of the run after ``step`` steps (maxima since the start; memory in MiB
    for the RSS, KiB for tracemalloc's sizes)."""

    step: int
    t: float
    lock_drift: float
    coupling_error: float
    limit_excess: float
    rss: float
    traced: float
    traced_peak: float
    us_per_step: float

    def row(self) -> list[str]:
        """The checkpoint as table cells."""
        traced = "–" if np.isnan(self.traced) else f"{self.traced:.1f}"
        peak = "–" if np.isnan(self.traced_peak) else f"{self.traced_peak:.1f}"
        return [
            str(self.step),
            f"{self.t:.0f}",
            f"{self.lock_drift:.1e}",
            f"{self.coupling_error:.1e}",
            f"{self.limit_excess:.1e}",
            f"{self.rss:.1f}",
            traced,
            peak,
            f"{self.us_per_step:.0f}",
        ]


@dataclass
class LongRun:
    """Result of a long run: its checkpoints, counts and verdict."""

    mode: str
    solver: str
    steps: int
    checkpoints: list[Checkpoint] = field(default_factory=list)
    infeasible: int = 0
    failure: str | None = None
    seconds: float = 0.0

    def verdict(self) -> tuple[bool, str]:
        """Whether the run is clean, and one line that says so (or why not)."""
        problems = []
        if self.failure is not None:
            problems.append(f"stopped: {self.failure}")
        if not self.checkpoints:
            return False, "VERDICT: FAIL — no checkpoint reached"
        last = self.checkpoints[-1]
        if last.lock_drift > LOCK_TOLERANCE:
            problems.append(f"locked joints drifted {last.lock_drift:.1e}")
        if last.coupling_error > COUPLING_TOLERANCE:
            problems.append(f"coupling error {last.coupling_error:.1e} > {COUPLING_TOLERANCE:g}")
        if last.limit_excess > LIMIT_TOLERANCE:
            problems.append(f"a limit was passed by {last.limit_excess:.1e}")
        if self.infeasible:
            problems.append(f"{self.infeasible} steps held as infeasible")
        first = self.checkpoints[0]
        rss_growth = last.rss - first.rss
        traced_growth = last.traced - first.traced
        if rss_growth > RSS_GROWTH_MIB:
            problems.append(f"RSS grew {rss_growth:.1f} MiB after step {first.step}")
        if not np.isnan(traced_growth) and traced_growth > TRACED_GROWTH_KIB:
            problems.append(f"traced memory grew {traced_growth:.0f} KiB after step {first.step}")
        summary = (
            f"{self.steps} steps of {self.mode} + {self.solver} in {self.seconds:.0f} s "
            f"({1e6 * self.seconds / max(self.steps, 1):.0f} µs/step with the checks): "
            f"lock drift {last.lock_drift:.1e}, coupling error {last.coupling_error:.1e}, "
            f"limit excess {last.limit_excess:.1e}, RSS {first.rss:.1f} → {last.rss:.1f} MiB"
        )
        if not np.isnan(traced_growth):
            summary += f", traced {first.traced:.1f} → {last.traced:.1f} KiB"
        if problems:
            return False, f"VERDICT: FAIL — {'; '.join(problems)} ({summary})"
        return True, f"VERDICT: OK — {summary}"


def run(steps: int, every: int, mode: str, solver: str, trace: bool, echo: bool = True) -> LongRun:
    """Skate ``steps`` steps, checking the hard constraints after every one.

    Parameters
    ----------
    steps, every
        Steps to run and steps between checkpoints.
    mode, solver
        Controller mode and QP backend.
    trace
        Measure Python allocations with :mod:`tracemalloc` (slows the run down).
    echo
        Print every checkpoint's row as it is reached.
    """
    sc = cq.load_scenario("skate")
    robot = sc.robot
    ctrl, prescribed = sc.build_controller(mode=mode, solver=solver)
    q = sc.q_start.copy()
    locked = np.array([robot.joint_index(j) for j in sc.locked], dtype=int)
    locked_start = q[locked].copy()
    C = np.array([c.row(robot) for c in sc.couplings]).reshape(len(sc.couplings), robot.nq)
    value = np.array([c.value for c in sc.couplings])
    lower, upper = np.asarray(robot.lower), np.asarray(robot.upper)
    result = LongRun(mode, solver, steps)
    drift = coupling = excess = 0.0
    dt = sc.dt
    # One step before tracing starts loads the compiled kernels (and their caches),
    # so that the traced size is the steady state's.
    if prescribed is not None:
        prescribed.set_values(sc.prescribed_values(dt, q))
    sc.set_targets(0.0, dt)
    ctrl.step(q, dt)
    if trace:
        tracemalloc.start()
    if echo:
        print("| " + " | ".join(HEADERS) + " |", flush=True)
    start = chunk_start = time.perf_counter()
    chunk_steps = 0
    try:
        for k in range(1, steps + 1):
            t_prev, t = (k - 1) * dt, k * dt
            if prescribed is not None:
                prescribed.set_values(sc.prescribed_values(t, q))
            sc.set_targets(t_prev, t)
            q, info = ctrl.step(q, dt)
            if info.infeasible is not None:
                result.infeasible += 1
            # Running maxima only: nothing is kept per step.
            if locked.size:
                drift = max(drift, float(np.max(np.abs(q[locked] - locked_start))))
            if C.shape[0]:
                coupling = max(coupling, float(np.max(np.abs(C @ q - value))))
            excess = max(excess, float(np.max(lower - q)), float(np.max(q - upper)))
            chunk_steps += 1
            if k % every == 0 or k == steps:
                now = time.perf_counter()
                traced = peak = float("nan")
                if trace:
                    traced, peak = (v / 1024 for v in tracemalloc.get_traced_memory())
                point = Checkpoint(
                    k,
                    t,
                    drift,
                    coupling,
                    max(excess, 0.0),
                    rss_mib(),
                    traced,
                    peak,
                    1e6 * (now - chunk_start) / chunk_steps,
                )
                result.checkpoints.append(point)
                if echo:
                    print("| " + " | ".join(point.row()) + " |", flush=True)
                chunk_start, chunk_steps = time.perf_counter(), 0
    except cq.ChesterError as error:
        result.failure = f"step {k}: {type(error).__name__}: {error}"
    finally:
        result.seconds = time.perf_counter() - start
        if trace:
            tracemalloc.stop()
    return result


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000, help="steps to run")
    parser.add_argument("--every", type=int, default=10_000, help="steps between checkpoints")
    parser.add_argument("--mode", default="hqp", help="hqp, weighted or dls")
    parser.add_argument("--solver", default="daqp", help="QP backend")
    parser.add_argument(
        "--no-tracemalloc", action="store_true", help="do not trace Python allocations"
    )
    parser.add_argument("--output", type=Path, default=None, help="markdown file to write")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.every < 1:
        parser.error("--steps and --every must be >= 1")
    return args


def main(argv: Sequence[str] | None = None) -> LongRun:
    """Run the long skate; returns its :class:`LongRun`."""
    args = parse_args(argv)
    print(
        f"long run: {args.steps} steps of the skate, {args.mode} + {args.solver}, "
        f"checkpoint every {args.every} steps"
        + ("" if args.no_tracemalloc else ", tracemalloc on"),
        flush=True,
    )
    result = run(args.steps, args.every, args.mode, args.solver, not args.no_tracemalloc)
    _, verdict = result.verdict()
    notes = [
        "Maxima since the start: lock drift = max |q_locked − q_start|, coupling error = "
        "max |C q − v|, limit excess = max(lower − q, q − upper, 0) over every joint.",
        "RSS: VmRSS of /proc/self/status; traced: tracemalloc's current and peak size "
        "(tracing slows the steps down); µs/step: wall time of the chunk, scenario "
        "functions and checks included.",
        machine_line(),
    ]
    print()
    write_table(
        f"Long run: {args.steps} steps of the skate, {args.mode} + {args.solver}",
        HEADERS,
        [c.row() for c in result.checkpoints],
        args.output or default_output(SCRIPT),
        notes,
        extra=verdict,
    )
    return result


if __name__ == "__main__":
    main()
