"""Per-step time on a real robot of several checkouts' controllers and of mink, taking turns.

``robots.py`` times each contender over whole repeats, minutes apart on a loaded
machine; this keeps one process per contender (a checkout's controller in one mode, and
mink on the same weighted problem, from the first checkout's ``benchmarks/robots.py``),
each stepping the closed loop of ``robots.py`` on one robot (the same start, the same
goals), and asks them in turn for the median of one pass of ``--steps`` steps, timed by
the process's CPU time (setting the targets and the whole step, as ``robots.py``);
the order is reversed every turn and the ratios are taken turn by turn, so that a
change of the machine's load touches both sides of every ratio alike.

Usage::

    python benchmarks/interleaved_robots.py G1 mjcf weighted ../main . --turns 12
    python benchmarks/interleaved_robots.py arm urdf hqp ../main .
    python benchmarks/interleaved_robots.py G1 mjcf hqp+ff ../main .  # level 0 fed forward
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

try:
    from .interleaved import take_turns
except ImportError:  # run as a script
    from interleaved import take_turns

#: One contender's process: its tree's robots.py builds the robot, the stack and the
#: contender; a warm pass, then one timed pass of the loop per "go".
CHILD = r"""
import json, os, sys, time, warnings
tree, name, model, mode, steps = sys.argv[1:5] + [int(sys.argv[5])]
sys.path[:0] = [tree, os.path.join(tree, "benchmarks")]
warnings.simplefilter("ignore")
import numpy as np
import robots, _robots
case = next(c for c in robots.CASES if c[0] == name)
path = robots.SHARED / case[2] if model == "mjcf" else _robots.registry_model(case[1])
robot = _robots.load_robot(path, case[3])
q0, specs = case[4](robot)
if mode == "mink":
    weighted = robots.Chester(robot, specs, "weighted")
    contender = robots.Mink(
        robot, specs, weighted.ctrl.level_weights, float(weighted.ctrl.damping[0])
    )
else:  # "hqp", "weighted", or "hqp+ff": hqp with level 0's curvature feedforward
    contender = robots.Chester(robot, specs, mode.split("+")[0], feedforward=mode.endswith("+ff"))
plan = robots.goal_plan(specs, steps)
clock = time.process_time_ns
q = q0.copy()
for k in range(steps):
    q = contender.step(q, plan[k])
print("ready", flush=True)
for _ in sys.stdin:
    q, times = q0.copy(), []
    for k in range(steps):
        start = clock()
        q = contender.step(q, plan[k])
        times.append(clock() - start)
    print(json.dumps(float(np.median(times)) / 1e3), flush=True)
"""


def measure(jobs: list[tuple[Path, str]], robot: str, model: str, turns: int, steps: int):
    """``(len(jobs), turns)`` medians of a step (µs), one pass per job and turn."""
    processes = [
        subprocess.Popen(
            [sys.executable, "-c", CHILD, str(tree), robot, model, mode, str(steps)],
            env={**os.environ, "PYTHONPATH": str(tree)},
            cwd=tree,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        for tree, mode in jobs
    ]
    return take_turns(processes, turns)


def table(labels: list[str], medians: np.ndarray, title: str) -> str:
    """Markdown: every contender's median and quartiles, its ratio to the first
    contender and to mink (the last), turn by turn."""
    lines = [
        f"| {title} | median µs | quartiles µs | × {labels[0]} | quartiles | × mink | quartiles |",
        "|---|---:|---|---:|---|---:|---|",
    ]
    first, mink = medians / medians[0], medians / medians[-1]
    for label, row, a, b in zip(labels, medians, first, mink):
        q1, q3 = np.percentile(row, [25, 75])
        a1, a3 = np.percentile(a, [25, 75])
        b1, b3 = np.percentile(b, [25, 75])
        lines.append(
            f"| {label} | {np.median(row):.1f} | {q1:.1f}–{q3:.1f} | {np.median(a):.3f} | "
            f"{a1:.3f}–{a3:.3f} | {np.median(b):.3f} | {b1:.3f}–{b3:.3f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> np.ndarray:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("robot", choices=("Go1", "G1", "arm"))
    parser.add_argument("model", choices=("urdf", "mjcf"))
    parser.add_argument("mode", choices=("hqp", "hqp+ff", "weighted"))
    parser.add_argument("trees", nargs="+", help="checkout folders")
    parser.add_argument("--turns", type=int, default=10)
    parser.add_argument("--steps", type=int, default=200, help="steps per pass")
    args = parser.parse_args(argv)
    trees = [Path(t).resolve() for t in args.trees]
    jobs = [(tree, args.mode) for tree in trees] + [(trees[0], "mink")]
    labels = [f"{tree.name} {args.mode}" for tree in trees] + ["mink + daqp"]
    load = os.getloadavg()[0]
    medians = measure(jobs, args.robot, args.model, args.turns, args.steps)
    print(table(labels, medians, f"{args.robot} {args.model}"))
    print(
        f"\n- {args.turns} turns of {args.steps} steps per contender, CPU time; load "
        f"average {load:.2f} at the start, {os.getloadavg()[0]:.2f} at the end."
    )
    return medians


if __name__ == "__main__":
    main()
