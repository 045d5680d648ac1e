"""Step time and tracking on real robots: chester_qp (hqp, weighted) against mink.

Three robots, each as a user brings it: Unitree Go1 and G1 (floating base) and an
arm, from example-robot-data's URDFs (go1, g1 29 dof, panda) and, when
``../shared/robots`` exists, from MuJoCo Menagerie's MJCF scenes (go1, g1, iiwa 14).
The task stacks are the examples' (``examples/quadruped_go1.py``,
``humanoid_g1.py``, ``arm.py``):

- Go1: four feet held (points, level 0), the trunk's pose swaying and rising
  (level 1), the start posture (level 2);
- G1: both feet held, full pose (level 0), the centre of mass over them on x and y
  (level 1), the hands on circles (level 2), the start posture (level 3);
- arm: the end effector's full pose on a figure eight (level 0), the start posture
  (level 1).

On Go1 and G1, hqp runs three times: as it is, correcting level 0 once after every
step (``top_level_corrections=1``, as their examples do), and with level 0's
curvature feedforward (``curvature_feedforward=True``: the last step's second-order
miss taken off the next step, one correction at a pass's first step), each row's time
and error of its one configuration: the correction and the feedforward trade time for
the feet's second-order error.
weighted is not corrected (its step is mink's), nor is the arm (whose level-0 error is
its lag behind a moving goal).

mink solves the same weighted problem (``mink.solve_ik``): a point is a
``mink.FrameTask`` with orientation cost 0, a pose a ``mink.FrameTask``, the centre
of mass a ``mink.ComTask`` with cost 0 on z, the posture a ``mink.PostureTask``;
every cost is the level's weight in chester_qp's weighted mode, the gains are the
fractions ``λ Δt`` with the feedforward velocity as a target shifted by ``v_d/λ``,
the damping is chester_qp's level-0 damping, and the joint limits a
``mink.ConfigurationLimit`` of gain 1 (``q + Δq`` within the limits, as
``cq.JointLimits``).

Every contender runs its own closed loop from the same start over the same goals;
the contenders take turns within every repeat. A step's time covers setting its
targets and the whole step (mink: configuration update, targets, ``solve_ik`` and
integration); the goals' trajectories (the same numbers for every contender) are
worked out before the clock runs, and the errors and limits are measured after
each pass, from the configurations it kept (nothing of this script runs between two
timed steps). The level-0 error is the largest distance of a
level-0 frame from its goal after a step; a limit violation is a step that ends
outside a joint limit by more than 1e-9 (the largest excess, in rad or m, is in the
last column).

    python benchmarks/robots.py                  # --steps 200 --repeats 5
    python benchmarks/robots.py --clock cpu      # on a loaded machine: CPU time
    python benchmarks/robots.py --only arm       # one robot
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import mink
import numpy as np

import chester_qp as cq

try:
    from ._common import default_output, machine_line, quiet_backends, stats, write_table
except ImportError:  # run as a script: python benchmarks/robots.py
    from _common import default_output, machine_line, quiet_backends, stats, write_table

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "examples"))
import _robots  # noqa: E402  (the examples' model lookup and start configurations)

SCRIPT = "robots"
SHARED = ROOT.parent / "shared" / "robots"
DT = 0.01
GOALS = {"hqp": 0.5, "weighted": 0.3}
# Gauss–Newton corrections of level 0 after every hqp step, per robot, as its example
# makes them: the legged robots' long hqp steps leave their feet the step's
# second-order error, which one correction removes; the arm's level-0 error is its lag
# behind a moving goal, which a correction does not change.
TOP_LEVEL_CORRECTIONS = {"Go1": 1, "G1": 1, "arm": 0}
# The clock a step is timed with: wall time, or this process's CPU time (--clock cpu),
# which a loaded machine's waiting for a core does not inflate.
CLOCKS = {"wall": time.perf_counter_ns, "cpu": time.process_time_ns}
CLOCK = [CLOCKS["wall"]]

Goal = Callable[[float], tuple[np.ndarray, np.ndarray]]  # t -> position, velocity


@dataclass
class Spec:
    """One task of a stack: what chester_qp and mink build from it."""

    kind: str  # "point", "frame", "com", "posture"
    level: int
    frame: str = ""
    gain: float = 20.0
    goal: Goal | None = None
    rotation: np.ndarray | None = None
    targets: dict[str, float] = field(default_factory=dict)
    q0: np.ndarray | None = None


def _still(p: np.ndarray) -> Goal:
    return lambda t: (p, np.zeros(3))


def go1(robot: cq.Robot) -> tuple[np.ndarray, list[Spec]]:
    """The quadruped's stack (``examples/quadruped_go1.py``)."""
    q = _robots.start_configuration(
        robot, ["home"], {"thigh_joint": 0.9, "calf_joint": -1.8}, height=0.27
    )
    specs = []
    for leg in ("FR", "FL", "RR", "RL"):
        foot = _robots.first_frame(robot, [leg, f"{leg}_foot"])
        specs.append(Spec("point", 0, foot, 100.0, _still(robot.frame_position(q, foot))))
    trunk = _robots.first_frame(robot, ["trunk", "base"])
    p0, r0 = robot.frame_pose(q, trunk)
    w = 2 * np.pi / 4.0

    def sway(t: float) -> tuple[np.ndarray, np.ndarray]:
        return (
            p0 + [0.0, 0.03 * np.sin(w * t), 0.05 * t],
            np.array([0.0, 0.03 * w * np.cos(w * t), 0.05]),
        )

    specs.append(Spec("frame", 1, trunk, 10.0, sway, r0))
    specs.append(Spec("posture", 2, targets=_robots.hinge_targets(robot, q), gain=2.0, q0=q))
    return q, specs


def g1(robot: cq.Robot) -> tuple[np.ndarray, list[Spec]]:
    """The humanoid's stack (``examples/humanoid_g1.py``)."""
    bent = {"hip_pitch_joint": -0.3, "knee_joint": 0.6, "ankle_pitch_joint": -0.3}
    q = _robots.start_configuration(robot, ["stand"], {**bent, "elbow_joint": 0.8}, height=0.76)
    specs, middle = [], np.zeros(3)
    for side in ("left", "right"):
        foot = _robots.first_frame(robot, [f"{side}_foot", f"{side}_ankle_roll_link"])
        p, r = robot.frame_pose(q, foot)
        middle += p / 2
        specs.append(Spec("frame", 0, foot, 100.0, _still(p), r))
    specs.append(Spec("com", 1, gain=5.0, goal=_still(middle)))
    w = 2 * np.pi / 2.0
    for side in ("left", "right"):
        hand = _robots.first_frame(
            robot, [f"{side}_palm", f"{side}_rubber_hand", f"{side}_wrist_yaw_link"]
        )
        h0 = robot.frame_position(q, hand)

        def circle(t: float, h0: np.ndarray = h0) -> tuple[np.ndarray, np.ndarray]:
            s, c = np.sin(w * t), np.cos(w * t)
            return h0 + 0.05 * np.array([0.0, s, c - 1.0]), 0.05 * w * np.array([0.0, c, -s])

        specs.append(Spec("point", 2, hand, 20.0, circle))
    specs.append(Spec("posture", 3, targets=_robots.hinge_targets(robot, q), gain=2.0, q0=q))
    return q, specs


def arm(robot: cq.Robot) -> tuple[np.ndarray, list[Spec]]:
    """The arm's stack (``examples/arm.py``)."""
    home = {"joint2": -0.785, "joint4": -2.356, "joint6": 1.571, "joint7": 0.785}
    q = _robots.start_configuration(robot, ["home"], home)
    effector = _robots.first_frame(
        robot, ["attachment_site", "panda_hand_tcp", "panda_hand", "panda_link8"]
    )
    p0, r0 = robot.frame_pose(q, effector)
    w = 2 * np.pi / 4.0

    def eight(t: float) -> tuple[np.ndarray, np.ndarray]:
        s, c, s2, c2 = np.sin(w * t), np.cos(w * t), np.sin(2 * w * t), np.cos(2 * w * t)
        return p0 + [0.0, 0.1 * s, 0.05 * s2], np.array([0.0, 0.1 * w * c, 0.1 * w * c2])

    specs = [Spec("frame", 0, effector, 20.0, eight, r0)]
    specs.append(Spec("posture", 1, targets=_robots.hinge_targets(robot, q), gain=2.0, q0=q))
    return q, specs


CASES = [
    ("Go1", "go1_description/urdf/go1.urdf", "unitree_go1/scene.xml", True, go1),
    ("G1", "g1_description/urdf/g1_29dof_rev_1_0.urdf", "unitree_g1/scene.xml", True, g1),
    ("arm", "panda_description/urdf/panda.urdf", "kuka_iiwa_14/scene.xml", False, arm),
]


class Chester:
    """chester_qp's controller on a stack."""

    def __init__(
        self,
        robot: cq.Robot,
        specs: list[Spec],
        mode: str,
        corrections: int = 0,
        feedforward: bool = False,
    ) -> None:
        self.name = f"{mode} + daqp" + (", level 0 corrected" if corrections else "")
        self.name += ", level 0 feedforward" if feedforward else ""
        self.robot, self.specs = robot, specs
        levels: list[list[object]] = [[] for _ in range(max(s.level for s in specs) + 1)]
        self.tasks = []
        for s in specs:
            if s.kind == "point":
                task = cq.PointTask(s.frame, gain=s.gain)
            elif s.kind == "frame":
                task = cq.FrameTask(s.frame, gain=s.gain)
            elif s.kind == "com":
                task = cq.ComTask(axes="xy", gain=s.gain)
            else:
                task = cq.PostureTask(s.targets, gain=s.gain, cost=1e-2)
            levels[s.level].append(task)
            self.tasks.append(task)
        self.ctrl = cq.Controller(
            robot,
            levels,
            [cq.JointLimits()],
            mode=mode,
            solver="daqp",
            top_level_corrections=corrections,
            curvature_feedforward=feedforward,
        )

    def step(self, q: np.ndarray, goals: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        for s, task, (p, v) in zip(self.specs, self.tasks, goals):
            if s.kind == "point":
                task.set_target(p, v)
            elif s.kind == "frame":
                task.set_target(p, s.rotation, velocity=v)
            elif s.kind == "com":
                task.set_target(p[:2], v[:2])
        return self.ctrl.step(q, DT)[0]


class Mink:
    """The weighted problem of the same stack in mink."""

    name = "mink + daqp"

    def __init__(self, robot: cq.Robot, specs: list[Spec], weights, damping: float) -> None:
        model = robot.mj_model
        self.specs, self.damping = specs, damping
        self.configuration = mink.Configuration(model)
        self.tasks: list[mink.Task] = []
        for s in specs:
            w = float(weights[s.level])
            if s.kind in ("point", "frame"):
                kind = "site" if s.frame in _sites(model) else "body"
                rot = w if s.kind == "frame" else 0.0
                task = mink.FrameTask(s.frame, kind, w, rot, gain=s.gain * DT)
            elif s.kind == "com":
                task = mink.ComTask(cost=[w, w, 0.0], gain=s.gain * DT)
            else:
                task = mink.PostureTask(model, cost=w * 1e-2, gain=s.gain * DT)
                task.set_target(s.q0)
            self.tasks.append(task)
        self.limits = [mink.ConfigurationLimit(model, gain=1.0)]

    def step(self, q: np.ndarray, goals: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        conf = self.configuration
        conf.update(q)
        for s, task, (goal, velocity) in zip(self.specs, self.tasks, goals):
            if s.kind in ("point", "frame"):
                p = goal + velocity / s.gain
                if s.kind == "point":
                    rotation = conf.get_transform_frame_to_world(s.frame, task.frame_type)
                    wxyz = rotation.rotation().wxyz
                else:
                    wxyz = mink.SO3.from_matrix(s.rotation).wxyz
                task.set_target(mink.SE3(np.concatenate([wxyz, p])))
            elif s.kind == "com":
                task.set_target(goal + velocity / s.gain)
        v = mink.solve_ik(conf, self.tasks, DT, "daqp", damping=self.damping, limits=self.limits)
        return conf.integrate(v, DT)


def _sites(model) -> set[str]:
    import mujoco

    return {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, i) for i in range(model.nsite)}


@dataclass
class Result:
    samples: list[np.ndarray] = field(default_factory=list)
    error: float = 0.0
    violations: int = 0
    excess: float = 0.0


def goal_plan(specs: list[Spec], steps: int) -> list[list[tuple[np.ndarray, np.ndarray]]]:
    """Every step's goals, worked out before the clock runs (the same for every
    contender): per spec, the goal's position at the step's start and its velocity at
    its end (zeros for a posture, which keeps its target)."""
    none = (np.zeros(3), np.zeros(3))
    plan = []
    for k in range(1, steps + 1):
        t_prev, t = (k - 1) * DT, k * DT
        plan.append([
            none if s.goal is None else (s.goal(t_prev)[0], s.goal(t)[1]) for s in specs
        ])  # fmt: skip
    return plan


def rollout(contender, robot: cq.Robot, q0: np.ndarray, specs: list[Spec], steps: int, res: Result):
    """One closed loop of ``steps`` steps; times each step, then measures every step's
    errors and limits from the configurations it kept (measuring between the steps
    would leave the next step a cache the measurement used: a cost of this script,
    not of the contender, and a larger share of a short step than of a long one)."""
    level0 = [s for s in specs if s.level == 0 and s.kind in ("point", "frame")]
    plan = goal_plan(specs, steps)
    q = q0.copy()
    contender.step(q, plan[0])  # warm-up (compiled kernels, workspaces), not kept
    out = np.empty(steps)
    configurations = np.empty((steps, q.size))
    clock = CLOCK[0]
    for k in range(1, steps + 1):
        start = clock()
        q = contender.step(q, plan[k - 1])
        out[k - 1] = clock() - start
        configurations[k - 1] = q
    for k, q in enumerate(configurations, start=1):
        for s in level0:
            e = np.linalg.norm(robot.frame_position(q, s.frame) - s.goal(k * DT)[0])
            res.error = max(res.error, float(e))
        excess = float(np.max(np.maximum(robot.lower - q, q - robot.upper)))
        res.violations += excess > 1e-9
        res.excess = max(res.excess, excess)
    res.samples.append(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200, help="steps per repeat (200)")
    parser.add_argument("--repeats", type=int, default=5, help="repeats (5)")
    parser.add_argument("--output", type=Path, default=default_output(SCRIPT))
    parser.add_argument(
        "--clock", choices=list(CLOCKS), default="wall", help="what a step is timed by (wall)"
    )
    parser.add_argument("--only", nargs="*", default=None, help="robots to run (Go1 G1 arm)")
    args = parser.parse_args()
    CLOCK[0] = CLOCKS[args.clock]

    models = []
    for name, urdf, mjcf, floating, build in CASES:
        if args.only and name not in args.only:
            continue
        root = _robots.registry_robots()
        if root is not None and (root / urdf).is_file():
            models.append((name, "URDF", root / urdf, floating, build))
        if (SHARED / mjcf).is_file():
            models.append((name, "MJCF", SHARED / mjcf, floating, build))
    if not models:
        sys.exit("no model found: pip install example-robot-data")

    rows, verdicts = [], []
    for name, source, path, floating, build in models:
        robot = _robots.load_robot(path, floating)
        q0, specs = build(robot)
        # hqp as it is, and as the examples run it (each row's time with its error).
        hqp = [Chester(robot, specs, "hqp")]
        if TOP_LEVEL_CORRECTIONS[name]:
            hqp.append(Chester(robot, specs, "hqp", TOP_LEVEL_CORRECTIONS[name]))
            hqp.append(Chester(robot, specs, "hqp", feedforward=True))
        weighted = Chester(robot, specs, "weighted")
        peer = Mink(robot, specs, weighted.ctrl.level_weights, float(weighted.ctrl.damping[0]))
        contenders = [*hqp, weighted, peer]
        results = {c.name: Result() for c in contenders}
        with quiet_backends(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for _ in range(args.repeats):
                for c in contenders:  # taking turns within every repeat
                    rollout(c, robot, q0, specs, args.steps, results[c.name])
        mink_repeats = [float(np.median(s)) for s in results[peer.name].samples]
        for c in contenders:
            r, st = results[c.name], stats(results[c.name].samples)
            # The ratio repeat by repeat (the contender's median over mink's in the
            # same repeat), then the median of those: a change of the machine's speed
            # from one repeat to the next touches both sides of each ratio.
            ratios = [float(np.median(s)) / m for s, m in zip(r.samples, mink_repeats)]
            ratio = float(np.median(ratios))
            rows.append([
                name, f"{source} ({path.name})", robot.nv, c.name, f"{st.median:.0f}",
                f"{st.p10:.0f}–{st.p90:.0f}", f"{st.spread:.0f}", f"{ratio:.2f}",
                f"{min(ratios):.2f}–{max(ratios):.2f}", f"{r.error:.1e}", r.violations,
                f"{r.excess:.0e}" if r.violations else "0",
            ])  # fmt: skip
            mode = c.name.split()[0]
            if mode in GOALS:
                ok = ratio <= GOALS[mode]
                better = r.error <= results[peer.name].error * 1.01 + 1e-9
                verdicts.append(
                    f"{name} {source}, {c.name}: {ratio:.2f} × mink "
                    f"({'meets' if ok else 'misses'} ≤ {GOALS[mode]}), level-0 error "
                    f"{r.error:.1e} m vs mink's {results[peer.name].error:.1e} m "
                    f"({'no worse' if better else 'worse'}), {r.violations} limit violations"
                )

    headers = ["robot", "model", "nv", "contender", "median µs", "p10–p90 µs", "spread %",
               "× mink", "× mink by repeat", "level-0 error max (m)", "limit violations",
               "largest excess"]  # fmt: skip
    notes = [
        f"{args.repeats} repeats × {args.steps} steps of {DT} s per contender, taking turns, "
        f"timed by {'wall time' if args.clock == 'wall' else 'the process CPU time'}; "
        "spread: range of the per-repeat medians over the median; × mink: the median over "
        "the repeats of the contender's median over mink's in the same repeat (by repeat: "
        "their range)",
        "goals: hqp + daqp ≤ 0.5 × mink, weighted + daqp ≤ 0.3 × mink, level-0 error no "
        "worse than mink's, 0 limit violations",
        *verdicts,
        machine_line(),
    ]
    write_table("Real robots: chester_qp against mink", headers, rows, args.output, notes)


if __name__ == "__main__":
    main()
