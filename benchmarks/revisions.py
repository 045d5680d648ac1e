"""Step time of two revisions of chester_qp, side by side, from ``step_time.py``.

Each revision is checked out into a temporary git worktree and its own
``benchmarks/step_time.py`` is run there (``--solvers daqp``), the two revisions
taking turns over several rounds so that a change of machine load touches both alike.
mink and pink run in every round too: their times show the load each round saw.

A revision may also be a folder holding a checkout (a worktree with its kernels
already compiled, say): it is measured where it is.

Usage::

    python benchmarks/revisions.py --before 85786f2 --after HEAD --rounds 3
    python benchmarks/revisions.py --before ../old-checkout --after . --rounds 3
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CONTENDERS = ("hqp + daqp", "weighted + daqp", "dls", "mink + daqp", "pink + daqp")


def checkout(revision: str, folder: Path) -> Path:
    """A detached worktree of ``revision`` in ``folder``."""
    subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "add", "--detach", "-f", str(folder), revision],
        check=True,
        capture_output=True,
    )
    return folder


@contextmanager
def checkouts(labels: list[str]) -> Iterator[list[Path]]:
    """A tree per label: a folder given is used where it is, a git revision is checked
    out into a temporary worktree, removed afterwards."""
    with tempfile.TemporaryDirectory() as tmp:
        trees = [
            Path(label).resolve()
            if Path(label).is_dir()
            else checkout(label, Path(tmp) / f"tree{i}")
            for i, label in enumerate(labels)
        ]
        try:
            yield trees
        finally:
            for tree in trees:
                if tree.is_relative_to(tmp):  # a folder given is not ours to remove
                    subprocess.run(
                        ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)],
                        capture_output=True,
                    )


def run_step_time(
    tree: Path, steps: int, repeats: int, out: Path
) -> dict[str, tuple[float, float]]:
    """``{contender: (median µs, ctrl.step µs)}`` of one run of ``tree``'s step_time.py,
    its table written to ``out``."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    command = [
        sys.executable,
        str(tree / "benchmarks" / "step_time.py"),
        "--solvers",
        "daqp",
        "--steps",
        str(steps),
        "--repeats",
        str(repeats),
        "--output",
        str(out),
    ]
    subprocess.run(command, check=True, capture_output=True, env=env, cwd=tree)
    rows: dict[str, tuple[float, float]] = {}
    for line in out.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells and cells[0] in CONTENDERS:
            ctrl = cells[6]
            rows[cells[0]] = (
                float(cells[1]),
                float(ctrl) if re.match(r"^[\d.]+$", ctrl) else np.nan,
            )
    return rows


def table(results: dict[str, list[dict[str, tuple[float, float]]]], labels: list[str]) -> str:
    """Markdown table of the medians over rounds, with the spread of the rounds."""
    before, after = labels
    header = (
        f"| contender | {before} µs | {after} µs | {after} / {before} | "
        f"{before} ctrl.step µs | {after} ctrl.step µs | spread % ({before}, {after}) |"
    )
    lines = [header, "|" + "---|" * 7]
    for name in CONTENDERS:
        cells = []
        for label in labels:
            runs = np.array([r[name] for r in results[label] if name in r])
            cells.append((np.median(runs[:, 0]), np.median(runs[:, 1]), runs[:, 0]))
        (b, bc, bs), (a, ac, as_) = cells

        def spread(samples: np.ndarray) -> float:
            return 100 * (samples.max() - samples.min()) / np.median(samples)

        def fmt(x: float) -> str:
            return "–" if np.isnan(x) else f"{x:.1f}"

        lines.append(
            f"| {name} | {b:.1f} | {a:.1f} | {a / b:.2f} | {fmt(bc)} | {fmt(ac)} | "
            f"{spread(bs):.0f}, {spread(as_):.0f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", required=True, help="git revision of the baseline")
    parser.add_argument("--after", default="HEAD", help="git revision to compare")
    parser.add_argument("--rounds", type=int, default=3, help="runs of each revision")
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    labels = [args.before, args.after]
    load = os.getloadavg()[0]
    with checkouts(labels) as folders:
        trees = dict(zip(labels, folders))
        with tempfile.TemporaryDirectory() as tmp:
            tables = {label: Path(tmp) / f"table{i}.md" for i, label in enumerate(labels)}
            for label, tree in trees.items():  # compile and cache each tree's kernels once
                run_step_time(tree, 20, 1, tables[label])
            results: dict[str, list] = {label: [] for label in labels}
            for _ in range(args.rounds):
                for label, tree in trees.items():
                    results[label].append(
                        run_step_time(tree, args.steps, args.repeats, tables[label])
                    )
    print(f"## Step time per revision ({args.rounds} rounds, medians of the rounds' medians)\n")
    print(table(results, labels))
    print(
        f"\n- each round: `step_time.py --solvers daqp --steps {args.steps} --repeats "
        f"{args.repeats}` in each revision's own worktree, the revisions taking turns."
    )
    print(f"- load average at the start: {load:.2f}, at the end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
