"""Shared helpers of the benchmarks: a replayed skate, timing, statistics, tables.

Every benchmark measures its contenders on *the same problems*: a reference run of
the skate is recorded once (the configuration before every step, the prescribed
joint values and the point goals), and each contender then steps from every recorded
configuration in turn. Its own output never feeds its next input, so a slower or
differently rounding contender never drifts onto an easier or harder path.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import platform
import subprocess
import sys
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import chester_qp as cq

__all__ = [
    "RESULTS_DIR",
    "SkateReplay",
    "Stats",
    "default_output",
    "machine_line",
    "markdown_table",
    "quiet_backends",
    "stats",
    "time_steps",
    "write_table",
]

RESULTS_DIR = Path(__file__).resolve().parent / "results"


# -- the replayed skate ----------------------------------------------------------------


@dataclass
class SkateReplay:
    """A recorded skate: the inputs of every step of a reference run.

    Attributes
    ----------
    scenario
        The skate scenario (its tasks are the ones the chester_qp contenders use).
    t_prev, t
        Start and end time of every step, shape ``(N,)``.
    q
        Configuration before every step, shape ``(N, nq)``.
    prescribed
        Values of :attr:`~chester_qp.Scenario.prescribed_joints` at ``t``, ``(N, P)``.
    point_tasks
        Names of the scenario's point tasks, in file order.
    goal_position
        Full ``(3,)`` goal of every point task at ``t_prev``, relative to its
        reference frame, shape ``(N, T, 3)`` (the scenario's convention: the goal is
        where the configuration should be).
    goal_velocity
        Goal velocity at ``t`` (the feedforward), shape ``(N, T, 3)``.
    """

    scenario: cq.Scenario
    t_prev: np.ndarray
    t: np.ndarray
    q: np.ndarray
    prescribed: np.ndarray
    point_tasks: list[str]
    goal_position: np.ndarray
    goal_velocity: np.ndarray

    @classmethod
    def record(
        cls,
        steps: int,
        scenario: cq.Scenario | None = None,
        mode: str = "hqp",
        solver: str = "daqp",
        skip: int = 0,
    ) -> SkateReplay:
        """Run the skate with a reference controller and keep every step's inputs.

        Parameters
        ----------
        steps
            Number of steps kept.
        scenario
            The scenario; default ``load_scenario("skate")``.
        mode, solver
            The reference controller that produces the path.
        skip
            Steps run before the first one kept (e.g. to leave the straight-leg
            start behind).
        """
        sc = scenario if scenario is not None else cq.load_scenario("skate")
        ctrl, prescribed = sc.build_controller(mode=mode, solver=solver)
        names = [s.name for s in sc.task_specs if isinstance(s.task, cq.PointTask)]
        total = skip + steps
        nq, np_ = sc.robot.nq, len(sc.prescribed_joints)
        out_q = np.zeros((steps, nq))
        out_p = np.zeros((steps, np_))
        out_gp = np.zeros((steps, len(names), 3))
        out_gv = np.zeros((steps, len(names), 3))
        t_prev = np.zeros(steps)
        t_end = np.zeros(steps)
        q = sc.q_start.copy()
        for k in range(1, total + 1):
            t0, t1 = (k - 1) * sc.dt, k * sc.dt
            values = sc.prescribed_values(t1, q)
            i = k - 1 - skip
            if i >= 0:
                t_prev[i], t_end[i] = t0, t1
                out_q[i], out_p[i] = q, values
                for j, name in enumerate(names):
                    out_gp[i, j] = sc.goal(name, t0)[0]
                    out_gv[i, j] = sc.goal(name, t1)[1]
            if prescribed is not None:
                prescribed.set_values(values)
            sc.set_targets(t0, t1)
            q, _ = ctrl.step(q, sc.dt)
        return cls(sc, t_prev, t_end, out_q, out_p, names, out_gp, out_gv)

    def __post_init__(self) -> None:
        self._tasks = [self.scenario.task(name) for name in self.point_tasks]
        robot = self.scenario.robot
        self._prescribed_idx = np.array(
            [robot.joint_index(n) for n in self.scenario.prescribed_joints], dtype=int
        )

    def __len__(self) -> int:
        return self.q.shape[0]

    @property
    def dt(self) -> float:
        """Control step of the scenario (s)."""
        return self.scenario.dt

    def q_eval(self, k: int) -> np.ndarray:
        """Configuration of step ``k`` with its prescribed joints already at their new
        values (where mink and pink evaluate the step)."""
        q = self.q[k].copy()
        q[self._prescribed_idx] = self.prescribed[k]
        return q

    @property
    def prescribed_indices(self) -> np.ndarray:
        """Indices in ``q`` of the prescribed joints."""
        return self._prescribed_idx.copy()

    def apply(self, k: int, prescribed: cq.Prescribed | None) -> None:
        """Give the scenario's tasks and ``prescribed`` the inputs of step ``k``."""
        if prescribed is not None:
            prescribed.set_values(self.prescribed[k])
        positions, velocities = self.goal_position[k], self.goal_velocity[k]
        for j, task in enumerate(self._tasks):
            task.set_target(positions[j], velocities[j])


# -- timing and statistics -------------------------------------------------------------


def time_steps(step: Callable[[int], object], indices: Sequence[int]) -> np.ndarray:
    """Call ``step(k)`` for every ``k`` and return each call's duration in ns.

    Only the call is inside the clock (``time.perf_counter_ns``); nothing else is
    recorded per step.
    """
    clock = time.perf_counter_ns
    out = np.empty(len(indices), dtype=np.int64)
    for i, k in enumerate(indices):
        start = clock()
        step(k)
        out[i] = clock() - start
    return out


@dataclass(frozen=True)
class Stats:
    """Distribution of step durations, in microseconds.

    Attributes
    ----------
    median, p10, p90
        Median and 10th/90th percentiles of every sample.
    spread
        Between-repeat spread: ``(max − min)`` of the per-repeat medians over the
        overall median, in percent (how reproducible the median is on this machine).
    n
        Number of samples.
    """

    median: float
    p10: float
    p90: float
    spread: float
    n: int


def stats(samples_ns: Sequence[np.ndarray]) -> Stats:
    """:class:`Stats` of per-repeat arrays of durations in ns.

    Parameters
    ----------
    samples_ns
        One array of per-step durations (ns) per repeat.
    """
    repeats = [np.asarray(s, dtype=float) / 1e3 for s in samples_ns if len(s)]
    if not repeats:
        nan = float("nan")
        return Stats(nan, nan, nan, nan, 0)
    every = np.concatenate(repeats)
    median = float(np.median(every))
    medians = [float(np.median(r)) for r in repeats]
    spread = 100.0 * (max(medians) - min(medians)) / median if median > 0 else float("nan")
    p10, p90 = np.percentile(every, [10, 90])
    return Stats(median, float(p10), float(p90), spread, every.size)


@contextlib.contextmanager
def quiet_backends() -> Iterator[None]:
    """Silence what QP backends print from C (OSQP prints a line per polished QP) and
    qpsolvers' dense-to-sparse conversion warnings, for the duration of a run.

    The C library's ``stdout`` (file descriptor 1) goes to ``/dev/null`` and comes
    back afterwards; Python's own ``sys.stdout`` is flushed first. Nothing here runs
    inside a timed step.
    """
    try:
        libc = ctypes.CDLL(None)
    except OSError:  # pragma: no cover - not a POSIX libc
        libc = None
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # pragma: no cover - no file descriptor 1
        saved = None
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        if saved is not None:
            os.dup2(devnull, 1)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=r".*to scipy\.sparse\.csc_matrix.*")
            yield
    finally:
        if libc is not None:
            libc.fflush(None)
        if saved is not None:
            os.dup2(saved, 1)
            os.close(saved)
        os.close(devnull)


# -- tables ------------------------------------------------------------------------------


def markdown_table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A GitHub-flavoured markdown table; numbers right-aligned, text left-aligned.

    Parameters
    ----------
    headers
        Column titles.
    rows
        Cells, already formatted (``str``) or anything ``str()`` accepts.
    """
    cells = [[str(c) for c in row] for row in rows]
    for row in cells:
        if len(row) != len(headers):
            raise ValueError(f"row {row} has {len(row)} cells, expected {len(headers)}")

    def numeric(col: int) -> bool:
        values = [row[col] for row in cells if row[col] not in ("", "–", "-")]
        return bool(values) and all(_looks_numeric(v) for v in values)

    right = [c > 0 and numeric(c) for c in range(len(headers))]  # labels stay left
    widths = [max([len(h)] + [len(row[c]) for row in cells]) for c, h in enumerate(headers)]

    def line(values: Sequence[str]) -> str:
        padded = [v.rjust(w) if r else v.ljust(w) for v, w, r in zip(values, widths, right)]
        return "| " + " | ".join(padded) + " |"

    rule = "|" + "|".join(
        ("-" * (w + 1) + ":") if r else "-" * (w + 2) for w, r in zip(widths, right)
    )
    rule += "|"
    return "\n".join([line(list(headers)), rule, *(line(row) for row in cells)])


def _looks_numeric(text: str) -> bool:
    head = text.split()[0] if text.split() else text
    head = head.lstrip("×≤≥<>~").replace("%", "").replace(",", "")
    try:
        float(head)
    except ValueError:
        return False
    return True


def code_version() -> str:
    """The commit the numbers were measured on, and whether ``chester_qp/`` differed."""
    root = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--", "chester_qp"],
            cwd=root,
            capture_output=True,
            text=True,
        ).stdout.strip()
    except OSError:
        return "commit unknown"
    if not commit:
        return "commit unknown"
    return f"commit {commit}" + (" + uncommitted changes in chester_qp/" if dirty else "")


# Taken when the benchmark starts (chester_qp is imported with it), not when it ends:
# the tree may change while a long benchmark runs.
_CODE_AT_START = code_version()


def machine_line() -> str:
    """One line that says where the numbers come from (code, CPUs, load, versions)."""
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (
        f"{_CODE_AT_START} at the start; python {platform.python_version()}, "
        f"numpy {np.__version__}, "
        f"{os.cpu_count()} CPUs ({platform.processor() or platform.machine()}), "
        f"load average {load:.2f} at the end of the run"
    )


def default_output(script: str) -> Path:
    """``benchmarks/results/<script>.md``."""
    return RESULTS_DIR / f"{script}.md"


def write_table(
    title: str,
    headers: Sequence[str],
    rows: Sequence[Sequence[object]],
    path: Path | str | None,
    notes: Sequence[str] = (),
    extra: str = "",
) -> str:
    """Print a markdown table (with a title and notes) and write it to ``path``.

    Parameters
    ----------
    title
        Heading of the table.
    headers, rows
        See :func:`markdown_table`.
    path
        File to write (its folder is created); ``None`` only prints.
    notes
        Lines printed under the table, as a list.
    extra
        Further markdown appended after the notes (e.g. a second table).

    Returns
    -------
    str
        The markdown text.
    """
    parts = [f"## {title}", "", markdown_table(headers, rows)]
    if notes:
        parts += ["", *(f"- {n}" for n in notes)]
    if extra:
        parts += ["", extra.rstrip()]
    text = "\n".join(parts) + "\n"
    print(text, end="", flush=True)
    if path is not None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        print(f"(written to {_shown(path)})", file=sys.stderr)
    return text


def _shown(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(path)
