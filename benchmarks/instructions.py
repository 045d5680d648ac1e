"""Instructions per controller step of one or more revisions, counted by callgrind.

Wall time on a shared machine moves with its load; the number of instructions a step
executes does not (callgrind counts them, and gives the same count on a rerun
whatever else the machine is doing). So this is how two revisions are told apart
when the difference is smaller than the machine's noise: each revision is checked
out into a temporary git worktree, and its own ``benchmarks/_common.py`` replays the
skate under ``valgrind --tool=callgrind`` with instrumentation switched on only
around ``Controller.step`` (``callgrind_control -i on/off``, then a dump per
contender). Setup, imports and the kernels' compilation are not counted.

Instructions are not time (a cache miss costs many), so read this next to
``revisions.py``, which measures time with mink and pink as the load's witnesses.

A revision may also be a folder holding a checkout (a worktree with uncommitted
changes, say): it is measured where it is, with its own kernel cache. numba takes
valgrind's emulated CPU for another CPU and compiles every kernel for it once (tens of
minutes on a loaded machine); a folder keeps what that first run compiled, so its
later runs under valgrind load them instead.

With ``--calls`` it counts, instead, the calls a step makes (cProfile's count of
Python functions and the built-ins they call), without valgrind: seconds per revision,
and as repeatable.

Usage::

    python benchmarks/instructions.py --revisions 85786f2 HEAD --steps 300
    python benchmarks/instructions.py --revisions ../main . --modes hqp
    python benchmarks/instructions.py --revisions 85786f2 HEAD --calls
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MODES = ("hqp", "weighted", "dls")

# Run inside valgrind, in the revision's tree: step every mode's controller over the
# recorded skate, instrumented only while stepping, one dump per mode.
_CHILD = r"""
import subprocess, sys
tree, steps, modes = sys.argv[1], int(sys.argv[2]), sys.argv[3].split(",")
sys.path[:0] = [tree, tree + "/benchmarks"]
from _common import SkateReplay
replay = SkateReplay.record(250)
pid = str(__import__("os").getpid())
def control(*flags):
    subprocess.run(["callgrind_control", *flags, pid], check=True, capture_output=True)
for mode in modes:
    ctrl, prescribed = replay.scenario.build_controller(mode=mode, solver="daqp")
    for i in range(50):  # warm: kernels loaded, backends' workspaces sized
        k = 50 + i % (len(replay) - 50)
        replay.apply(k, prescribed)
        ctrl.step(replay.q[k], replay.dt)
    states = [replay.q[50 + i % (len(replay) - 50)] for i in range(steps)]
    control("-i", "on")
    for q in states:  # the last targets held: only the step is counted
        ctrl.step(q, replay.dt)
    control("-i", "off")
    control("-d", mode)
"""

# Run in the revision's tree, without valgrind: the calls a step makes (Python
# functions and the built-ins they call, as cProfile counts them), per mode.
_CALLS_CHILD = r"""
import cProfile, json, pstats, sys
tree, steps, modes = sys.argv[1], int(sys.argv[2]), sys.argv[3].split(",")
sys.path[:0] = [tree, tree + "/benchmarks"]
from _common import SkateReplay
replay = SkateReplay.record(250)
calls = {}
for mode in modes:
    ctrl, prescribed = replay.scenario.build_controller(mode=mode, solver="daqp")
    for i in range(50):
        k = 50 + i % (len(replay) - 50)
        replay.apply(k, prescribed)
        ctrl.step(replay.q[k], replay.dt)
    states = [replay.q[50 + i % (len(replay) - 50)] for i in range(steps)]
    profile = cProfile.Profile()
    profile.enable()
    for q in states:
        ctrl.step(q, replay.dt)
    profile.disable()
    stats = pstats.Stats(profile).stats
    # Less the profiler's own disable() call, counted once.
    calls[mode] = (sum(v[1] for v in stats.values()) - 1) / steps
print(json.dumps(calls))
"""


def checkout(revision: str, folder: Path) -> Path:
    """A detached worktree of ``revision`` in ``folder``."""
    subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "add", "--detach", "-f", str(folder), revision],
        check=True,
        capture_output=True,
    )
    return folder


def total_instructions(dump: Path) -> int:
    """The ``totals:`` line of a callgrind dump."""
    text = dump.read_text(errors="replace")
    match = re.search(r"^totals:\s*(\d+)", text, flags=re.MULTILINE)
    if match is None:
        raise RuntimeError(f"no instruction total in {dump}")
    return int(match.group(1))


def count(tree: Path, steps: int, modes: list[str], folder: Path) -> dict[str, float]:
    """``{mode: instructions per step}`` of ``tree``'s controller."""
    out = folder / "callgrind.out"
    command = [
        "valgrind",
        "--tool=callgrind",
        "--instr-atstart=no",
        f"--callgrind-out-file={out}",
        sys.executable,
        "-c",
        _CHILD,
        str(tree),
        str(steps),
        ",".join(modes),
    ]
    env = {**os.environ, "PYTHONPATH": str(tree)}
    subprocess.run(command, check=True, capture_output=True, env=env, cwd=tree)
    # One dump per mode, numbered in the order the modes ran (callgrind.out.1, .2, …).
    dumps = sorted(folder.glob("callgrind.out.*"), key=lambda p: int(p.suffix[1:]))
    if len(dumps) < len(modes):
        raise RuntimeError(f"expected {len(modes)} callgrind dumps in {folder}, got {dumps}")
    per_step = {mode: total_instructions(d) / steps for mode, d in zip(modes, dumps)}
    return per_step


def per_revision(
    revisions: list[str], measure: Callable[[Path, Path], dict[str, float]]
) -> dict[str, dict[str, float]]:
    """``{revision: measure(tree, scratch folder)}``: a folder is measured in place, a
    revision in a temporary worktree of it."""
    results: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i, revision in enumerate(revisions):
            scratch = Path(tmp) / f"dumps{i}"
            scratch.mkdir()
            if Path(revision).is_dir():  # a checkout, measured in place
                results[revision] = measure(Path(revision).resolve(), scratch)
                continue
            tree = checkout(revision, Path(tmp) / f"tree{i}")
            try:
                results[revision] = measure(tree, scratch)
            finally:
                subprocess.run(
                    ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)],
                    capture_output=True,
                )
    return results


def count_calls(tree: Path, steps: int, modes: list[str]) -> dict[str, float]:
    """``{mode: calls per step}`` of ``tree``'s controller (cProfile's count)."""
    command = [sys.executable, "-c", _CALLS_CHILD, str(tree), str(steps), ",".join(modes)]
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run(command, check=True, capture_output=True, text=True, env=env, cwd=tree)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--revisions", nargs="+", default=["HEAD"], help="git revisions, or folders of checkouts"
    )
    parser.add_argument("--steps", type=int, default=300, help="counted steps per mode")
    parser.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    parser.add_argument(
        "--calls",
        action="store_true",
        help="count the Python calls of a step (cProfile, seconds) instead of instructions",
    )
    args = parser.parse_args(argv)
    if args.calls:
        print_calls(args)
        return
    if shutil.which("valgrind") is None or shutil.which("callgrind_control") is None:
        raise SystemExit("valgrind (with callgrind_control) is needed: apt-get install valgrind")
    results = per_revision(
        args.revisions, lambda tree, dumps: count(tree, args.steps, args.modes, dumps)
    )
    first = args.revisions[0]
    header = "| mode | " + " | ".join(f"{r} instr/step" for r in args.revisions)
    header += "".join(f" | {r} / {first}" for r in args.revisions[1:]) + " |"
    print(f"## Instructions per controller step ({args.steps} steps of the skate, daqp)\n")
    print(header)
    print("|" + "---|" * (1 + 2 * len(args.revisions) - 1))
    for mode in args.modes:
        counts = [results[r].get(mode, float("nan")) for r in args.revisions]
        cells = [f"{c / 1e3:.1f} k" for c in counts]
        cells += [f"{c / counts[0]:.3f}" for c in counts[1:]]
        print(f"| {mode} | " + " | ".join(cells) + " |")
    print("\n- callgrind (valgrind) counts: repeatable, independent of the machine's load.")


def print_calls(args: argparse.Namespace) -> None:
    """The ``--calls`` table: Python calls per step of every revision."""
    results = per_revision(
        args.revisions, lambda tree, _: count_calls(tree, args.steps, args.modes)
    )
    print(f"## Calls per controller step ({args.steps} steps of the skate, daqp)\n")
    print("| mode | " + " | ".join(f"{r} calls/step" for r in args.revisions) + " |")
    print("|" + "---|" * (1 + len(args.revisions)))
    for mode in args.modes:
        cells = [f"{results[r].get(mode, float('nan')):.0f}" for r in args.revisions]
        print(f"| {mode} | " + " | ".join(cells) + " |")
    print("\n- cProfile's count: Python functions and the built-ins they call.")


if __name__ == "__main__":
    main()
