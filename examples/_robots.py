"""What the robot examples share: finding a model, a start, a run's figures.

The examples run by default on the URDFs of ``example-robot-data`` (``pip install
example-robot-data``), which installs them under
``site-packages/cmeel.prefix/share/example-robot-data/robots/``; ``--model PATH``
takes any other URDF or MJCF file (robot or scene) of the same robot, e.g. a MuJoCo
Menagerie copy. Frames are looked up by the names either source uses.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

import chester_qp as cq
from chester_qp.model.resources import registry_robots

__all__ = [
    "Run",
    "first_frame",
    "level0_options",
    "load_robot",
    "parser",
    "registry_model",
    "registry_robots",
    "start_configuration",
]


def registry_model(relative: str) -> Path:
    """Path of ``relative`` inside example-robot-data's robots; exits (2) if absent."""
    root = registry_robots()
    path = root / relative if root is not None else None
    if path is None or not path.is_file():
        sys.exit(
            f"{relative} of example-robot-data not found: `pip install example-robot-data`, "
            "or give --model PATH (a URDF or MJCF file)"
        )
    return path


def load_robot(path: Path | str, floating: bool) -> cq.Robot:
    """The robot of ``path``; a URDF of a legged robot gets a free joint
    (``floating=True``), an MJCF file keeps the joints it declares. The loader's
    notes on meshes MuJoCo cannot decode and on repaired inertias are silenced
    (kinematics are unchanged by either)."""
    path = Path(path)
    urdf = path.suffix.lower() == ".urdf"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return cq.Robot(path, floating_base=floating and urdf)


def first_frame(robot: cq.Robot, candidates: Sequence[str]) -> str:
    """The first of ``candidates`` that is a frame (site or body) of ``robot``."""
    for name in candidates:
        if name in robot.frame_names or name in robot.body_names:
            return name
    raise cq.UnknownNameError(
        f"none of the frames {list(candidates)} is in {Path(str(robot.path)).name}"
    )


def start_configuration(
    robot: cq.Robot,
    keyframes: Sequence[str],
    joints: Mapping[str, float],
    height: float | None = None,
) -> np.ndarray:
    """A start within the limits: the first of ``keyframes`` the model has, else its
    neutral configuration with every joint whose name ends with a key of ``joints``
    at that value (clipped into its limits), and a free base at ``height``."""
    for name in keyframes:
        if name in robot.keyframe_names:
            return robot.q_keyframe(name)
    q = robot.q_neutral()
    for joint in robot.joint_names:
        if robot.joint_type(joint) == "free":
            if height is not None:
                q[robot.joint_qpos(joint)[2]] = height
            continue
        i = robot.joint_index(joint)
        for suffix, value in joints.items():
            if joint.endswith(suffix):
                q[i] = np.clip(value, robot.lower[i], robot.upper[i])
    return q


def hinge_targets(robot: cq.Robot, q: np.ndarray) -> dict[str, float]:
    """``{joint: value}`` of every one-coordinate joint of ``robot`` at ``q``."""
    return {
        j: float(q[robot.joint_index(j)])
        for j in robot.joint_names
        if robot.joint_type(j) not in ("free", "ball")
    }


def limit_excess(robot: cq.Robot, q: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether ``q`` is outside a joint limit by more than ``tol``."""
    return bool(np.any(q < robot.lower - tol) or np.any(q > robot.upper + tol))


#: How a floating-base example holds its level 0 (its feet) to second order, by name:
#: the Controller options of each.
LEVEL0 = {
    # One Gauss–Newton correction of level 0 after every step: the step's curvature
    # error taken off (the feet within about 1e-11 m), for about half again the time
    # of a step.
    "corrected": {"top_level_corrections": 1},
    # The last step's curvature error taken off in advance, for a few percent more
    # time than a linear step: as good as the correction while the motion is smooth,
    # not where it turns sharply (a level below going out of reach).
    "feedforward": {"curvature_feedforward": True},
    # The linear step alone: µm of curvature error, growing with the step.
    "linear": {},
}


def level0_options(args: argparse.Namespace) -> dict[str, object]:
    """The Controller options of ``--level0`` (:data:`LEVEL0`)."""
    return dict(LEVEL0[args.level0])


def parser(doc: str, duration: float, level0: bool = False) -> argparse.ArgumentParser:
    """The examples' common options (and ``--level0`` for the floating-base ones)."""
    p = argparse.ArgumentParser(description=doc.splitlines()[0])
    if level0:
        p.add_argument(
            "--level0",
            choices=list(LEVEL0),
            default="corrected",
            help="how the feet are held to second order (default corrected)",
        )
    p.add_argument("--model", type=Path, help="URDF or MJCF file (default: example-robot-data)")
    p.add_argument("--mode", default="hqp", help="hqp or weighted (default hqp)")
    p.add_argument("--solver", default="daqp", help="QP backend (default daqp)")
    p.add_argument("--duration", type=float, default=duration, help=f"s (default {duration})")
    p.add_argument("--dt", type=float, default=0.01, help="control step, s (default 0.01)")
    p.add_argument("--out", type=Path, help="write log.npz, summary.json, errors.png here")
    return p


class Run:
    """Steps a controller for a duration and records what the summary needs.

    Parameters
    ----------
    robot, controller
        The robot and its controller.
    errors
        ``{name: f(q, t) -> error in m or rad}``: the tracking errors recorded after
        each step (``t`` the step's end time).
    """

    def __init__(
        self,
        robot: cq.Robot,
        controller: cq.Controller,
        errors: Mapping[str, Callable[[np.ndarray, float], float]],
    ) -> None:
        self.robot = robot
        self.controller = controller
        self.error_fns = dict(errors)
        self.t: list[float] = []
        self.q: list[np.ndarray] = []
        self.errors: dict[str, list[float]] = {name: [] for name in errors}
        self.out_of_reach: dict[str, int] = {}
        self.reach_lost: list[set[str]] = []  # the tasks out of reach, per step
        self.step_us: list[float] = []
        self.outside_limits = 0

    def run(
        self,
        q: np.ndarray,
        duration: float,
        dt: float,
        set_targets: Callable[[float, float], None],
    ) -> np.ndarray:
        """Step from ``q``; ``set_targets(t_prev, t)`` is called before every step."""
        set_targets(0.0, dt)
        self.controller.step(q, dt)  # loads the compiled kernels; not timed, not kept
        clock = time.perf_counter_ns
        for k in range(1, round(duration / dt) + 1):
            t_prev, t = (k - 1) * dt, k * dt
            set_targets(t_prev, t)
            start = clock()
            q, info = self.controller.step(q, dt)
            self.step_us.append((clock() - start) / 1e3)
            self.t.append(t)
            self.q.append(q.copy())
            self.reach_lost.append(set(info.out_of_reach))
            for name in info.out_of_reach:
                self.out_of_reach[name] = self.out_of_reach.get(name, 0) + 1
            self.outside_limits += limit_excess(self.robot, q)
            for name, fn in self.error_fns.items():
                self.errors[name].append(float(fn(q, t)))
        return q

    def summary(self, extra: Mapping[str, object] = ()) -> dict[str, object]:
        """The headline figures (JSON-ready)."""
        steps = len(self.t)
        out: dict[str, object] = {
            "model": str(self.robot.path),
            "mode": self.controller.mode,
            "steps": steps,
        }
        for name, values in self.errors.items():
            v = np.asarray(values)
            out[f"{name} max"] = float(v.max()) if v.size else float("nan")
            out[f"{name} RMS"] = float(np.sqrt(np.mean(v**2))) if v.size else float("nan")
        out["steps out of reach"] = dict(self.out_of_reach)
        out["steps outside the joint limits"] = int(self.outside_limits)
        out["µs per step (median)"] = float(np.median(self.step_us))
        out.update(dict(extra))
        return out

    def print_summary(self, title: str, extra: Mapping[str, object] = ()) -> dict[str, object]:
        """Print the summary as aligned lines; returns it."""
        summary = self.summary(extra)
        print(title)
        width = max(len(k) for k in summary)
        for key, value in summary.items():
            if isinstance(value, float):
                value = f"{value:.3g}"
            print(f"  {key:<{width}}  {value}")
        return summary

    def save(self, out: Path, summary: Mapping[str, object]) -> None:
        """``log.npz`` (t, q, errors), ``summary.json`` and ``errors.png`` in ``out``."""
        out.mkdir(parents=True, exist_ok=True)
        arrays = {f"error_{n}": np.asarray(v) for n, v in self.errors.items()}
        np.savez(out / "log.npz", t=np.asarray(self.t), q=np.asarray(self.q), **arrays)
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
        try:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
        except ImportError:  # pragma: no cover - matplotlib is a dependency of the app
            return
        fig, ax = plt.subplots(figsize=(7, 3.5))
        for name, values in self.errors.items():
            ax.semilogy(self.t, np.maximum(values, 1e-12), label=name)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("tracking error")
        ax.set_title(f"{Path(str(self.robot.path)).name}, {self.controller.mode}")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "errors.png", dpi=100)
        plt.close(fig)
        print(f"wrote log.npz, summary.json and errors.png into {out}/")
