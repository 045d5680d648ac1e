"""Controller time per step on the skate: every mode × QP backend, and mink and pink.

Every contender steps from the same recorded skate configurations (see
:class:`_common.SkateReplay`): ``hqp`` and ``weighted`` with every installed backend,
the report's ``dls`` once, and the same weighted problem written with mink's and
with pink's own tasks (see :mod:`_peers`). The skate with collision avoidance
(``skate_clearance``: 20 mm between legs and to the board) steps in ``hqp`` and
``weighted`` with daqp from its own recorded path, the same times. Contenders take
turns within every repeat, so that a change of machine load touches all of them
alike.

Usage::

    python benchmarks/step_time.py                 # --steps 500 --repeats 5
    python benchmarks/step_time.py --profile 2000  # cProfile of hqp+daqp steps
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import chester_qp as cq

try:
    from ._common import (
        SkateReplay,
        Stats,
        default_output,
        machine_line,
        markdown_table,
        quiet_backends,
        stats,
        write_table,
    )
    from ._peers import MinkPeer, MinkPointTaskPeer, PinkPeer, ProblemSpec
except ImportError:  # run as a script: python benchmarks/step_time.py
    from _common import (
        SkateReplay,
        Stats,
        default_output,
        machine_line,
        markdown_table,
        quiet_backends,
        stats,
        write_table,
    )
    from _peers import MinkPeer, MinkPointTaskPeer, PinkPeer, ProblemSpec

SCRIPT = "step_time"
HEADERS = [
    "contender",
    "median µs",
    "p10 µs",
    "p90 µs",
    "spread %",
    "× mink",
    "ctrl.step µs",
    "kin %",
    "asm %",
    "solve %",
    "qp %",
    "other %",
]
GOALS = (
    ("hqp + daqp", "≤ 0.5 × mink", 0.5),
    ("weighted + daqp", "≤ 0.3 × mink", 0.3),
)
DLS_GOAL_US = 30.0
AVOIDANCE = "skate_clearance"
AVOIDANCE_GOAL = (f"hqp + daqp, {AVOIDANCE}", "hqp + daqp", 1.5)  # ≤ 1.5 × the plain step
_PARTS = ("kinematics", "assembly", "solve", "qp", "total")


@dataclass
class Measured:
    """Samples and time shares of one contender.

    Attributes
    ----------
    name
        Row label.
    full
        Per repeat, ns of every whole step (setting the step's inputs included).
    step
        Per repeat, ns of ``Controller.step`` alone (chester_qp contenders).
    parts
        Per repeat, an array of every step's parts (chester_qp: ``info.timings``
        kinematics, assembly, solve, qp, total in s; peers: update, targets, solve,
        integrate in ns).
    failure
        Why the contender stopped, if it did.
    """

    name: str
    full: list[np.ndarray] = field(default_factory=list)
    step: list[np.ndarray] = field(default_factory=list)
    parts: list[np.ndarray] = field(default_factory=list)
    failure: str | None = None

    @property
    def full_stats(self) -> Stats:
        """Statistics of the whole step."""
        return stats(self.full)

    @property
    def step_stats(self) -> Stats:
        """Statistics of ``Controller.step`` alone."""
        return stats(self.step)


class ChesterContender:
    """A chester_qp controller of the skate in one mode with one backend.

    Parameters
    ----------
    replay
        The recorded skate.
    mode, solver
        Controller mode and QP backend (``solver`` is ignored by ``dls``).
    suffix
        Added to the row's name (the scenario, when it is not the skate).
    """

    def __init__(
        self, replay: SkateReplay, mode: str, solver: str, suffix: str | None = None
    ) -> None:
        self.replay = replay
        self.mode = mode
        self.name = "dls" if mode == "dls" else f"{mode} + {solver}"
        if suffix:
            self.name += f", {suffix}"
        self.ctrl, self.prescribed = replay.scenario.build_controller(mode=mode, solver=solver)
        self.measured = Measured(self.name)

    def run(self, indices: Sequence[int], record: bool) -> None:
        """Step from every recorded step in ``indices``; keep the times if ``record``."""
        if self.measured.failure is not None:
            return
        replay, ctrl, prescribed, dt = self.replay, self.ctrl, self.prescribed, self.replay.dt
        clock = time.perf_counter_ns
        full = np.empty(len(indices), dtype=np.int64)
        step = np.empty(len(indices), dtype=np.int64)
        parts = np.zeros((len(indices), len(_PARTS)))
        try:
            for i, k in enumerate(indices):
                t0 = clock()
                replay.apply(k, prescribed)
                t1 = clock()
                _, info = ctrl.step(replay.q[k], dt)
                t2 = clock()
                full[i], step[i] = t2 - t0, t2 - t1
                timings = info.timings
                parts[i] = [timings.get(part, 0.0) for part in _PARTS]
        except cq.ChesterError as error:
            self.measured.failure = f"{type(error).__name__}: {error}"
            return
        if record:
            self.measured.full.append(full)
            self.measured.step.append(step)
            self.measured.parts.append(parts)

    def shares(self) -> tuple[float, float, float, float | None, float]:
        """Percent of ``Controller.step`` in kinematics, assembly, solve, QP (within
        solve) and the rest: medians over the steps of each part's fraction of the
        step (robust to the odd step that the machine delays)."""
        kin, asm, solve, qp = _median_shares(self.measured.parts, (0, 1, 2, 3), total=4)
        return kin, asm, solve, (qp if self.mode != "dls" else None), 100.0 - kin - asm - solve


def _median_shares(
    parts: list[np.ndarray], columns: Sequence[int], total: int | None = None
) -> list[float]:
    """Median over steps of ``100 · part / total`` for each column of the per-step parts
    (``total=None``: the row sum is the total)."""
    if not parts:
        return [float("nan")] * len(columns)
    every = np.concatenate(parts)
    whole = every.sum(axis=1) if total is None else every[:, total]
    whole = np.where(whole > 0, whole, np.nan)
    return [float(np.nanmedian(100.0 * every[:, c] / whole)) for c in columns]


class PeerContender:
    """mink or pink on the same skate steps (each its own full step).

    Parameters
    ----------
    peer
        A :class:`_peers.MinkPeer` or :class:`_peers.PinkPeer`.
    """

    def __init__(self, peer: MinkPeer | PinkPeer) -> None:
        self.peer = peer
        self.name = f"{peer.name} + {peer.solver}"
        self.measured = Measured(self.name)

    def run(self, indices: Sequence[int], record: bool) -> None:
        """Step from every recorded step in ``indices``; keep the times if ``record``."""
        if self.measured.failure is not None:
            return
        full = np.empty(len(indices), dtype=np.int64)
        parts = np.zeros((len(indices), 4))
        clock = time.perf_counter_ns
        try:
            for i, k in enumerate(indices):
                t0 = clock()
                _, split = self.peer.step(k)
                full[i] = clock() - t0
                parts[i] = split
        except Exception as error:  # a peer's own failure is reported, not raised
            self.measured.failure = f"{type(error).__name__}: {error}"
            return
        if record:
            self.measured.full.append(full)
            self.measured.parts.append(parts)

    def shares(self) -> tuple[float, float, float, float | None, float]:
        """Percent of the step in configuration update, target updates, ``solve_ik``
        (its QP assembly and solve together) and integration (medians over steps)."""
        kin, asm, solve, rest = _median_shares(self.measured.parts, (0, 1, 2, 3))
        return kin, asm, solve, None, rest


def _fmt(value: float | None, digits: int = 1) -> str:
    if value is None or not np.isfinite(value):
        return "–"
    return f"{value:.{digits}f}"


def contenders_for(
    replay: SkateReplay, solvers: Sequence[str], avoidance: SkateReplay | None = None
) -> list:
    """Every chester_qp mode × backend, the skate with collision avoidance (hqp and
    weighted with daqp, from the ``avoidance`` replay), dls once, then mink and pink
    (daqp)."""
    out: list = []
    for mode in ("hqp", "weighted"):
        out += [ChesterContender(replay, mode, s) for s in solvers]
    if avoidance is not None:
        out += [ChesterContender(avoidance, m, "daqp", AVOIDANCE) for m in ("hqp", "weighted")]
    out.append(ChesterContender(replay, "dls", "daqp"))
    spec = ProblemSpec(replay)
    out.append(PeerContender(MinkPeer(spec, "daqp")))
    out.append(PeerContender(PinkPeer(spec, "daqp")))
    return out


def measure(contenders: Sequence, warmup: int, steps: int, repeats: int) -> None:
    """Warm up and time every contender, taking turns within each repeat."""
    warm = range(warmup)
    timed = range(warmup, warmup + steps)
    with quiet_backends():
        for _ in range(repeats):
            for c in contenders:
                c.run(warm, record=False)
                c.run(timed, record=True)


def table_rows(contenders: Sequence) -> tuple[list[list[str]], dict[str, Measured]]:
    """Rows of the table (and the measurements by name)."""
    by_name = {c.name: c.measured for c in contenders}
    mink = by_name.get("mink + daqp")
    mink_median = mink.full_stats.median if mink is not None else float("nan")
    rows = []
    for c in contenders:
        m = c.measured
        if m.failure is not None and not m.full:
            rows.append([c.name, "failed", *["–"] * (len(HEADERS) - 3), m.failure[:60]])
            continue
        full = m.full_stats
        kin, asm, solve, qp, other = c.shares()
        rows.append(
            [
                c.name,
                _fmt(full.median),
                _fmt(full.p10),
                _fmt(full.p90),
                _fmt(full.spread),
                _fmt(full.median / mink_median, 2),
                _fmt(m.step_stats.median) if m.step else "–",
                _fmt(kin, 0),
                _fmt(asm, 0),
                _fmt(solve, 0),
                _fmt(qp, 0),
                _fmt(other, 0),
            ]
        )
    return rows, by_name


def goal_lines(by_name: dict[str, Measured]) -> list[str]:
    """One line per speed goal: the measured value and whether it is met."""
    lines = []
    mink = by_name.get("mink + daqp")
    mink_median = mink.full_stats.median if mink is not None else float("nan")
    for name, text, limit in GOALS:
        m = by_name.get(name)
        if m is None or not m.full:
            lines.append(f"goal {name} {text}: not measured")
            continue
        ratio = m.full_stats.median / mink_median
        verdict = "met" if ratio <= limit else "NOT met"
        lines.append(
            f"goal {name} {text}: {ratio:.2f} × mink "
            f"({m.full_stats.median:.1f} µs vs {mink_median:.1f} µs) — {verdict}"
        )
    name, plain_name, limit = AVOIDANCE_GOAL
    avoiding, plain = by_name.get(name), by_name.get(plain_name)
    if avoiding is not None and plain is not None and avoiding.full and plain.full:
        ratio = avoiding.full_stats.median / plain.full_stats.median
        verdict = "met" if ratio <= limit else "NOT met"
        lines.append(
            f"goal {name} ≤ {limit:g} × {plain_name}: {ratio:.2f} × "
            f"({avoiding.full_stats.median:.1f} µs vs {plain.full_stats.median:.1f} µs) "
            f"— {verdict}"
        )
    dls = by_name.get("dls")
    if dls is not None and dls.step:
        value = dls.step_stats.median
        verdict = "met" if value <= DLS_GOAL_US else "NOT met"
        lines.append(
            f"goal dls ≤ {DLS_GOAL_US:.0f} µs: ctrl.step {value:.1f} µs "
            f"(with inputs {dls.full_stats.median:.1f} µs) — {verdict}"
        )
    return lines


# -- equivalence of the peers ------------------------------------------------------------


def equivalence(replay: SkateReplay, samples: int = 50) -> tuple[str, dict[str, float]]:
    """Compare the peers' ``Δq`` with chester_qp's weighted mode on the same steps.

    chester_qp steps from the configuration with the prescribed joints already at their
    new values (so that its prescribed change is zero, as the peers see it), with the
    same goals. Returns a markdown section (table and notes) and the max difference per
    peer.
    """
    spec = ProblemSpec(replay)
    sc = replay.scenario
    ctrl, prescribed = sc.build_controller(mode="weighted")
    peers = [MinkPeer(spec), PinkPeer(spec), MinkPointTaskPeer(spec)]
    n = len(replay)
    steps = sorted(set(np.linspace(0, n - 1, min(samples, n)).round().astype(int).tolist()))
    names = sc.robot.joint_names
    free = np.flatnonzero(~np.isin(np.arange(sc.robot.nq), spec.frozen))
    sides = {
        side: np.array([j for j in free if names[j].split("_")[:2][-1] == side], dtype=int)
        for side in ("left", "right")
    }
    diff = {p.name: np.zeros(len(steps)) for p in peers}
    side_diff = {p.name: dict.fromkeys(sides, 0.0) for p in peers}
    natural = np.zeros(len(steps))
    scale = np.zeros(len(steps))
    for i, k in enumerate(steps):
        q_eval = replay.q_eval(k)
        replay.apply(k, prescribed)
        reference = ctrl.step(q_eval, replay.dt)[0] - q_eval
        replay.apply(k, prescribed)
        natural[i] = np.max(np.abs(ctrl.step(replay.q[k], replay.dt)[0] - q_eval - reference))
        scale[i] = np.max(np.abs(reference[free]))
        for peer in peers:
            delta = np.abs(peer.step(k)[0] - q_eval - reference)
            diff[peer.name][i] = np.max(delta)
            for side, idx in sides.items():
                side_diff[peer.name][side] = max(
                    side_diff[peer.name][side], float(delta[idx].max())
                )
    rows = []
    for peer in peers:
        d = diff[peer.name]
        rows.append(
            [
                peer.name,
                f"{d.max():.2e}",
                f"{np.median(d):.2e}",
                f"{(d / np.maximum(scale, 1e-12)).max():.1e}",
                f"{side_diff[peer.name]['right']:.1e}",
                f"{side_diff[peer.name]['left']:.1e}",
            ]
        )
    rows.append(
        [
            "chester weighted from q",
            f"{natural.max():.2e}",
            f"{np.median(natural):.2e}",
            f"{(natural / np.maximum(scale, 1e-12)).max():.1e}",
            "–",
            "–",
        ]
    )
    table = markdown_table(
        [
            "against weighted at q_eval",
            "max abs diff",
            "median",
            "max rel.",
            "right legs",
            "left legs",
        ],
        rows,
    )
    notes = [
        "The same problem in every row: toe gain α = λΔt and target p_d + v_d/λ (equal to "
        "Δt (v_d + λ (p_d − p))), toe cost = level weight × task cost, posture cost "
        "w₁ = 0.01 on the four foot joints only and α = λsΔt, damping ε of level 0, joint "
        "limits with gain 1, locked + prescribed joints frozen by equalities, the board "
        "coupling as one more equality; peers step from q with the prescribed joints set.",
        "mink + cq.PointTask: mink.solve_ik on chester_qp's own PointTask objects (they "
        "are mink tasks): the weighted problem term for term, so weights, damping and "
        "constraints agree.",
        "mink: RelativeFrameTask with the toe's current rotation as target rotation. Its "
        "SE3 jlog is the identity at zero relative rotation (mink.lie.SE3.ljacinv), so its "
        "position rows are exactly the point task's: its right legs agree as closely as "
        "mink + cq.PointTask does. A left toe (goal on x, z only) gets cost 0 on its "
        "local y and a goal put in its plane of motion; mink's cost is then the norm in "
        "the toe's local x, z, ours in world_yaw_d's x, z (they differ when base_pitch "
        "tilts that plane).",
        "pink: FrameTask differentiates the SE(3) log exactly: its position rows gain "
        "½[ρ]× J_ω with ρ = R_toeᵀ(p − p_target) ≈ v_d/λ (≈ 1 cm), which a point task does "
        "not have; the difference is first order in ρ, largest on the right legs that "
        "follow the ellipses (and at the straight-leg start).",
        "chester weighted from q (not a peer): chester_qp's own step, which moves the "
        "prescribed change into the QP (J_X Δq_X on the right-hand side) so the toes "
        "follow the body in the same step; at q_eval the body's motion is seen as an "
        "error corrected at rate λ. This is a design difference, first order in Δq_X.",
    ]
    text = (
        f"### Equivalence: Δq against chester_qp weighted + daqp on {len(steps)} steps "
        f"(max |Δq| there {scale.max():.3f})\n\n{table}\n\n"
        + "\n".join(f"- {line}" for line in notes)
        + "\n"
    )
    return text, {name: float(d.max()) for name, d in diff.items()}


# -- profile -----------------------------------------------------------------------------


def profile(steps: int, top: int = 25, path: Path | None = None) -> str:
    """cProfile over ``steps`` hqp + daqp steps of the skate (``Controller.step`` only).

    Prints the ``top`` lines by cumulative and by total (own) time.
    """
    replay = SkateReplay.record(min(steps, 2000) + 50)
    contender = ChesterContender(replay, "hqp", "daqp")
    contender.run(range(50), record=False)
    ctrl, prescribed, dt = contender.ctrl, contender.prescribed, replay.dt
    profiler = cProfile.Profile()
    n = len(replay)
    start = time.perf_counter()
    for i in range(steps):
        k = 50 + i % (n - 50)
        replay.apply(k, prescribed)
        profiler.enable()
        ctrl.step(replay.q[k], dt)
        profiler.disable()
    elapsed = time.perf_counter() - start
    out = io.StringIO()
    out.write(
        f"cProfile of {steps} hqp + daqp steps of the skate ({1e6 * elapsed / steps:.0f} µs "
        "per step under the profiler, inputs included; only Controller.step is profiled)\n"
    )
    for key, title in (("cumulative", "cumulative time"), ("tottime", "total (own) time")):
        out.write(f"\n==== top {top} by {title} ====\n")
        pstats.Stats(profiler, stream=out).strip_dirs().sort_stats(key).print_stats(top)
    text = out.getvalue()
    print(text, flush=True)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return text


# -- command line --------------------------------------------------------------------------


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500, help="timed steps per repeat")
    parser.add_argument("--repeats", type=int, default=5, help="repeats of the timed steps")
    parser.add_argument("--warmup", type=int, default=50, help="untimed steps before each run")
    parser.add_argument(
        "--skip",
        type=int,
        default=0,
        help="steps of the skate run before the recorded ones (e.g. 800: from t = 8 s, "
        "where collision avoidance is at work)",
    )
    parser.add_argument(
        "--solvers", nargs="*", default=None, help="backends (default: every installed one)"
    )
    parser.add_argument(
        "--check-steps", type=int, default=50, help="steps of the peers' equivalence check"
    )
    parser.add_argument("--output", type=Path, default=None, help="markdown file to write")
    parser.add_argument(
        "--profile",
        type=int,
        nargs="?",
        const=2000,
        default=None,
        metavar="N",
        help="only profile N hqp + daqp steps (default N 2000)",
    )
    args = parser.parse_args(argv)
    if args.steps < 1 or args.repeats < 1 or args.warmup < 0 or args.skip < 0:
        parser.error("--steps and --repeats must be >= 1, --warmup and --skip >= 0")
    return args


def main(argv: Sequence[str] | None = None) -> dict[str, Measured] | str:
    """Run the benchmark; returns the measurements by contender (or the profile)."""
    args = parse_args(argv)
    if args.profile is not None:
        path = args.output or default_output(f"{SCRIPT}_profile").with_suffix(".txt")
        return profile(args.profile, path=path)
    solvers = args.solvers or cq.installed_solvers()
    replay = SkateReplay.record(args.warmup + args.steps, skip=args.skip)
    avoidance = SkateReplay.record(
        args.warmup + args.steps, cq.load_scenario(AVOIDANCE), skip=args.skip
    )
    contenders = contenders_for(replay, solvers, avoidance)
    measure(contenders, args.warmup, args.steps, args.repeats)
    rows, by_name = table_rows(contenders)
    check, _ = equivalence(replay, args.check_steps)
    notes = [
        f"{args.repeats} repeats × {args.steps} steps of the skate (t = "
        f"{replay.t[args.warmup]:.2f}–{replay.t[-1]:.2f} s) after {args.warmup} warm-up "
        "steps each; every contender steps from the same recorded configurations, goals "
        "and prescribed values (recorded with hqp + daqp).",
        "median/p10/p90: the whole step. chester_qp: setting the step's inputs "
        "(Prescribed.set_values, 4 × PointTask.set_target) + Controller.step; ctrl.step µs "
        "is Controller.step alone. Peers: configuration update + target updates + "
        "solve_ik + integrate, from q with the prescribed joints set.",
        f"{AVOIDANCE}: the skate with collision avoidance as a hard constraint (104 "
        "pairs of shapes, a broad phase, the pairs within 30 mm in the QPs), stepping "
        "from its own recorded path (recorded with hqp + daqp), the same time span.",
        "spread: (max − min) of the per-repeat medians over the median.",
        "× mink: median over mink's median. Shares (medians over steps) are of "
        "Controller.step (info.timings): kin = configuration update + task rows, asm = levels and "
        "inequalities, solve = the hierarchy (qp: inside the backends), other = input "
        "checks, finishing, residuals, condition numbers, StepInfo. Peers: kin = "
        "configuration update, asm = target updates, solve = solve_ik (QP assembly + "
        "solve), other = integration.",
        *[m.name + " failed: " + m.failure for m in by_name.values() if m.failure],
        *goal_lines(by_name),
        machine_line(),
    ]
    write_table(
        "Controller time per step on the skate",
        HEADERS,
        rows,
        args.output or default_output(SCRIPT),
        notes,
        extra=check,
    )
    return by_name


if __name__ == "__main__":
    main()
