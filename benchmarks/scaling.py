"""How the step time grows with the number of point tasks and of priority levels.

Chester stands in a bent configuration (the one of ``CHESTER.md`` §1) with its world
and base joints locked, the board coupled and joint limits on. ``n`` point tasks
(1 to 8: the four toes, then the four foot-link origins, the "knees", all relative to
``world_yaw_d`` on x, y, z) follow small ellipses around where they are; they are split
in order over ``L`` priority levels (1 to 4), and the same stack is timed in ``hqp``
and in ``weighted`` mode. Every step starts from the bent configuration, so that each
cell times the same kind of problem.

Usage::

    python benchmarks/scaling.py            # --steps 200 --repeats 5
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import chester_qp as cq

try:
    from ._common import Stats, default_output, machine_line, markdown_table, stats, write_table
except ImportError:  # run as a script: python benchmarks/scaling.py
    from _common import Stats, default_output, machine_line, markdown_table, stats, write_table

SCRIPT = "scaling"
FRAMES = [f"{leg}_toe_link" for leg in cq.Chester.LEGS] + [
    f"{leg}_foot_link" for leg in cq.Chester.LEGS
]
REFERENCE = "world_yaw_d"
BENT = {
    "base_vert": 0.125,
    "base_roll": 0.794,
    "base_pitch": 0.551,
    "front_left_shoulder": -0.301,
    "front_left_leg": -0.4,
    "front_left_foot": -0.039,
    "attach-board": -0.989,
    "front_right_shoulder": 0.352,
    "front_right_leg": 0.594,
    "front_right_foot": -0.064,
    "rear_left_shoulder": -0.216,
    "rear_left_leg": -0.443,
    "rear_left_foot": -0.72,
    "rear_right_shoulder": -0.06,
    "rear_right_leg": 0.009,
    "rear_right_foot": 0.107,
}
LOCKED = [
    "world_horiz",
    "world_vert",
    "world_y",
    "world_yaw",
    "base_vert",
    "base_roll",
    "base_pitch",
]
GAIN = 20.0  # 1/s, the skate's toe gain
RADIUS = 0.01  # m, the goals' ellipse
OMEGA = 3.0  # rad/s
DAMPING = 1e-4
DT = 0.01


def bent_configuration(robot: cq.Robot) -> np.ndarray:
    """The bent configuration, world joints at 0."""
    q = np.zeros(robot.nq)
    for joint, value in BENT.items():
        q[robot.joint_index(joint)] = value
    return q


class Cell:
    """One stack: ``n`` point tasks over ``levels`` levels, in one mode.

    Parameters
    ----------
    robot
        Chester.
    n, levels
        Number of point tasks (first ``n`` of :data:`FRAMES`) and of levels.
    mode, solver
        Controller mode and QP backend.
    """

    def __init__(self, robot: cq.Robot, n: int, levels: int, mode: str, solver: str) -> None:
        self.n, self.levels, self.mode = n, levels, mode
        self.q = bent_configuration(robot)
        self.tasks = [
            cq.PointTask(frame, relative_to=REFERENCE, axes="xyz", gain=GAIN)
            for frame in FRAMES[:n]
        ]
        self.home = np.array([robot.frame_position(self.q, f, REFERENCE) for f in FRAMES[:n]])
        groups = np.array_split(np.arange(n), levels)
        stack = [[self.tasks[i] for i in group] for group in groups]
        constraints = [
            cq.JointLimits(),
            cq.JointLock(LOCKED),
            cq.Coupling({"attach-board": 1.0, "front_left_leg": 1.0, "front_left_foot": 1.0}),
        ]
        self.ctrl = cq.Controller(
            robot, stack, constraints, mode=mode, solver=solver, damping=DAMPING
        )
        self.samples: list[np.ndarray] = []
        self.failure: str | None = None

    def set_goals(self, t: float) -> None:
        """Every goal on its ellipse at ``t`` (phase-shifted per task)."""
        for i, (task, home) in enumerate(zip(self.tasks, self.home)):
            phase = OMEGA * t + i
            offset = RADIUS * np.array([np.sin(phase), 0.5 * np.sin(phase + 1.0), np.cos(phase)])
            velocity = (
                RADIUS
                * OMEGA
                * np.array([np.cos(phase), 0.5 * np.cos(phase + 1.0), -np.sin(phase)])
            )
            task.set_target(home + offset, velocity)

    def run(self, steps: int, record: bool, t0: float = 0.0) -> None:
        """``steps`` steps from the bent configuration; keep ``Controller.step``'s times."""
        if self.failure is not None:
            return
        clock = time.perf_counter_ns
        out = np.empty(steps, dtype=np.int64)
        ctrl, q = self.ctrl, self.q
        try:
            for k in range(steps):
                self.set_goals(t0 + k * DT)
                start = clock()
                ctrl.step(q, DT)
                out[k] = clock() - start
        except cq.ChesterError as error:
            self.failure = f"{type(error).__name__}: {error}"
            return
        if record:
            self.samples.append(out)

    @property
    def stats(self) -> Stats:
        """Statistics of the recorded steps."""
        return stats(self.samples)


def build_cells(
    robot: cq.Robot, max_tasks: int, max_levels: int, modes: Sequence[str], solver: str
) -> dict[tuple[str, int, int], Cell]:
    """Every (mode, n tasks, L levels) with ``L ≤ n``."""
    return {
        (mode, n, levels): Cell(robot, n, levels, mode, solver)
        for mode in modes
        for n in range(1, max_tasks + 1)
        for levels in range(1, min(n, max_levels) + 1)
    }


def cell_text(cell: Cell | None) -> str:
    """``median (p10–p90)`` in µs, or why there is none."""
    if cell is None:
        return "–"
    if cell.failure is not None:
        return "failed"
    s = cell.stats
    return f"{s.median:.0f} ({s.p10:.0f}–{s.p90:.0f})"


def mode_rows(
    cells: dict[tuple[str, int, int], Cell], mode: str, max_tasks: int, max_levels: int
) -> tuple[list[str], list[list[str]]]:
    """Headers and rows of one mode's table: rows = point tasks, columns = levels."""
    headers = ["point tasks (rows)"] + [
        f"{L} level{'s' if L > 1 else ''}" for L in range(1, max_levels + 1)
    ]
    rows = [
        [f"{n} ({3 * n})"] + [cell_text(cells.get((mode, n, L))) for L in range(1, max_levels + 1)]
        for n in range(1, max_tasks + 1)
    ]
    return headers, rows


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200, help="timed steps per repeat")
    parser.add_argument("--repeats", type=int, default=5, help="repeats of the timed steps")
    parser.add_argument("--warmup", type=int, default=20, help="untimed steps before each run")
    parser.add_argument("--solver", default="daqp", help="QP backend")
    parser.add_argument("--max-tasks", type=int, default=len(FRAMES), help="1 to 8")
    parser.add_argument("--max-levels", type=int, default=4, help="1 to 4 (or more)")
    parser.add_argument("--modes", nargs="+", default=["hqp", "weighted"], help="modes to time")
    parser.add_argument("--output", type=Path, default=None, help="markdown file to write")
    args = parser.parse_args(argv)
    if not 1 <= args.max_tasks <= len(FRAMES):
        parser.error(f"--max-tasks must be between 1 and {len(FRAMES)}")
    if args.steps < 1 or args.repeats < 1 or args.warmup < 0 or args.max_levels < 1:
        parser.error("--steps, --repeats and --max-levels must be >= 1, --warmup >= 0")
    return args


def main(argv: Sequence[str] | None = None) -> dict[tuple[str, int, int], Cell]:
    """Run the benchmark; returns the cells by ``(mode, n tasks, levels)``."""
    args = parse_args(argv)
    robot = cq.Chester()
    cells = build_cells(robot, args.max_tasks, args.max_levels, args.modes, args.solver)
    for _ in range(args.repeats):
        for cell in cells.values():
            cell.run(args.warmup, record=False)
            cell.run(args.steps, record=True, t0=args.warmup * DT)
    first, *others = args.modes
    extra = "\n".join(
        f"### {mode} + {args.solver}\n\n"
        + markdown_table(*mode_rows(cells, mode, args.max_tasks, args.max_levels))
        + "\n"
        for mode in others
    )
    failures = [
        f"{mode} n={n} L={L} failed: {c.failure}"
        for (mode, n, L), c in cells.items()
        if c.failure is not None
    ]
    notes = [
        "µs per Controller.step: median (p10–p90) over "
        f"{args.repeats} repeats × {args.steps} steps after {args.warmup} warm-up steps, "
        f"solver {args.solver}.",
        "Point tasks in order: the four toes, then the four foot-link origins (knees), "
        f"all relative to {REFERENCE} on x, y, z (3 rows each), gain {GAIN:g}/s, goals on "
        f"{1000 * RADIUS:.0f} mm ellipses; split in order over the levels "
        f"(numpy.array_split); damping {DAMPING:g} per level (weighted: level weights "
        "1, 1e-2, …).",
        "Chester from the bent configuration of CHESTER.md §1; world and base joints locked, "
        "board coupled, joint limits on: 12 free joints.",
        *failures,
        machine_line(),
    ]
    write_table(
        f"Step time against the stack's size: {first} + {args.solver}",
        *mode_rows(cells, first, args.max_tasks, args.max_levels),
        args.output or default_output(SCRIPT),
        notes,
        extra=extra,
    )
    return cells


if __name__ == "__main__":
    main()
