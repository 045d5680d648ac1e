"""``Controller.step`` of several revisions, taking turns every few hundred steps.

Where ``revisions.py`` runs each revision's whole ``step_time.py`` in turn (minutes
apart, so that a change of the machine's load between runs shows as a difference),
this keeps one process per revision, each with a controller on the recorded skate
(its own ``benchmarks/_common.py``'s ``SkateReplay``), and asks them in turn for the
median of one pass over the recorded steps: ``--turns`` passes each, the order
reversed every turn. The ratio to the first revision is taken turn by turn, so a
load change within the run touches both sides of every ratio alike.

Usage::

    python benchmarks/interleaved.py --mode hqp 85786f2 HEAD
    python benchmarks/interleaved.py --mode dls --turns 60 ../old-checkout .
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

try:
    from .revisions import checkouts
except ImportError:  # run as a script
    from revisions import checkouts

#: What each revision's process runs: a warm pass, then one timed pass per "go".
CHILD = r"""
import json, os, sys, time
tree = sys.argv[1]
sys.path[:0] = [tree, os.path.join(tree, "benchmarks")]
import numpy as np
from _common import SkateReplay
replay = SkateReplay.record(int(sys.argv[3]))
controller, prescribed = replay.scenario.build_controller(mode=sys.argv[2], solver="daqp")
clock = time.perf_counter_ns
for k in range(len(replay)):
    replay.apply(k, prescribed)
    controller.step(replay.q[k], replay.dt)
print("ready", flush=True)
for _ in sys.stdin:
    times = []
    for k in range(len(replay)):
        replay.apply(k, prescribed)
        start = clock()
        controller.step(replay.q[k], replay.dt)
        times.append(clock() - start)
    print(json.dumps(float(np.median(times)) / 1e3), flush=True)
"""


def measure(trees: list[Path], mode: str, turns: int, steps: int) -> np.ndarray:
    """``(len(trees), turns)`` medians of ``Controller.step`` (µs), one pass each turn."""
    processes = [
        subprocess.Popen(
            [sys.executable, "-c", CHILD, str(tree), mode, str(steps)],
            env={**os.environ, "PYTHONPATH": str(tree)},
            cwd=tree,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        for tree in trees
    ]
    return take_turns(processes, turns)


def take_turns(processes: list[subprocess.Popen], turns: int) -> np.ndarray:
    """``(len(processes), turns)``: each process's answer (one JSON number per line)
    to ``go``, once it has said ``ready``, asked in turn ``turns`` times, the order
    reversed every turn; the processes are closed at the end."""
    try:
        for process in processes:
            assert process.stdout is not None
            while process.stdout.readline().strip() != "ready":
                if process.poll() is not None:
                    raise RuntimeError(f"a measured process ended (exit {process.returncode})")
        medians = np.zeros((len(processes), turns))
        for turn in range(turns):
            order = range(len(processes)) if turn % 2 == 0 else reversed(range(len(processes)))
            for i in order:
                process = processes[i]
                assert process.stdin is not None and process.stdout is not None
                process.stdin.write("go\n")
                process.stdin.flush()
                medians[i, turn] = json.loads(process.stdout.readline())
        return medians
    finally:
        for process in processes:
            if process.stdin is not None:
                process.stdin.close()
            process.wait()


def table(labels: list[str], medians: np.ndarray, mode: str) -> str:
    """Markdown: per revision its median and quartiles, and its ratio to the first."""
    ratios = medians / medians[0]
    lines = [
        f"| revision | {mode} ctrl.step µs (median of turns) | quartiles µs | "
        f"× {labels[0]} (median of the turns' ratios) | ratio quartiles |",
        "|---|---:|---|---:|---|",
    ]
    for label, row, ratio in zip(labels, medians, ratios):
        q1, q3 = np.percentile(row, [25, 75])
        r1, r3 = np.percentile(ratio, [25, 75])
        lines.append(
            f"| {label} | {np.median(row):.1f} | {q1:.1f}–{q3:.1f} | "
            f"{np.median(ratio):.2f} | {r1:.2f}–{r3:.2f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("revisions", nargs="+", help="git revisions or checkout folders")
    parser.add_argument("--mode", default="hqp", choices=("hqp", "weighted", "dls"))
    parser.add_argument("--turns", type=int, default=30)
    parser.add_argument("--steps", type=int, default=300, help="recorded steps per pass")
    args = parser.parse_args()
    load = os.getloadavg()[0]
    with checkouts(args.revisions) as trees:
        medians = measure(trees, args.mode, args.turns, args.steps)
    print(table(args.revisions, medians, args.mode))
    print(
        f"\n- {args.turns} turns of {args.steps} recorded skate steps per revision, daqp; "
        f"load average {load:.2f} at the start, {os.getloadavg()[0]:.2f} at the end."
    )


if __name__ == "__main__":
    main()
