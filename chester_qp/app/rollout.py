"""A run's record: what happened at every step, its headline figures, and its log."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["TASK_GROUPS", "Rollout"]

#: The groups of point tasks a summary shows, and the ``[summary]`` key naming each.
TASK_GROUPS = {"left": "left_toes", "right": "right_toes"}


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


@dataclass
class Rollout:
    """Everything a run recorded, one row per control step.

    Attributes
    ----------
    t
        ``(N,)`` time at the end of each step, :math:`t_k = k\\,\\Delta t`.
    q, qdot
        ``(N, nq)`` configuration after each step and its rate over the step.
    task_error
        ``{task: (N,)}`` norm of :math:`p_d(t_k) - p(q_k)` on the task's axes (m), or of
        :math:`q_d - q_S` for postures (rad).
    task_residual
        ``{task: (N,)}`` the part of each task's wanted change the step could not give.
    out_of_reach
        ``{task: (N,) bool}`` steps at which the task was out of reach.
    condition
        ``{point task: (N,)}`` condition number of its Jacobian over its free joints.
    step_time
        ``(N,)`` controller time per step in seconds.
    coupling_error
        ``(N,)`` largest coupling error ``|C q − v|`` after each step.
    limit_excess
        ``(N,)`` largest distance of any joint beyond its limits (0 inside).
    infeasible
        ``(N,)`` True where the controller held its configuration on an infeasible step.
    clearance
        ``{"legs": (M,), "board": (M,)}`` smallest distances (m) between legs and
        from the board legs to the board, at ``clearance_steps`` (see
        :class:`~chester_qp.app.clearance.Clearance`).
    summary_settings
        The scenario's ``[summary]`` table: what :meth:`summary` groups and checks.
    """

    scenario: str
    mode: str
    solver: str
    dt: float
    joint_names: list[str]
    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    task_error: dict[str, np.ndarray]
    task_residual: dict[str, np.ndarray]
    out_of_reach: dict[str, np.ndarray]
    condition: dict[str, np.ndarray]
    step_time: np.ndarray
    coupling_error: np.ndarray
    limit_excess: np.ndarray
    infeasible: np.ndarray
    clearance_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    clearance: dict[str, np.ndarray] = field(default_factory=dict)
    summary_settings: dict = field(default_factory=dict)

    @property
    def steps(self) -> int:
        """Number of steps recorded."""
        return int(self.t.size)

    def joint(self, name: str) -> np.ndarray:
        """``(N,)`` trajectory of one joint."""
        return self.q[:, self.joint_names.index(name)]

    def window_rms(self, names: Sequence[str], start: float, stop: float) -> float:
        """RMS (mm) of the tasks' errors over the steps with ``start < t <= stop``,
        all of the tasks' errors together; NaN when no step is in the window."""
        mask = (self.t > start + 1e-9) & (self.t <= stop + 1e-9)
        return _rms(np.concatenate([np.asarray(self.task_error[n])[mask] for n in names])) * 1e3

    def task_groups(self) -> dict[str, list[str]]:
        """The groups of point tasks the summary and the figures show.

        Returns
        -------
        dict
            ``{group: [task, …]}`` for every group of :data:`TASK_GROUPS` the
            scenario's ``[summary]`` names tasks of this run for; or ``{"all": every
            point task}`` when it names none.
        """
        settings = self.summary_settings
        groups = {
            group: [n for n in settings.get(key, []) if n in self.condition]
            for group, key in TASK_GROUPS.items()
        }
        return {g: names for g, names in groups.items() if names} or {"all": list(self.condition)}

    def _point_figures(self) -> dict:
        """Per point task: RMS and largest error (mm), steps out of reach, worst residual."""
        return {
            name: {
                "rms_mm": _rms(self.task_error[name]) * 1e3,
                "max_mm": float(np.max(self.task_error[name])) * 1e3,
                "out_of_reach_steps": int(np.count_nonzero(self.out_of_reach[name])),
                "worst_residual_mm": float(np.max(self.task_residual[name])) * 1e3,
            }
            for name in self.condition
        }

    def _tracking(self) -> dict:
        """Per task group: RMS error over the run and per summary window, and the
        condition numbers of its Jacobians."""
        tracking = {}
        for group, names in self.task_groups().items():
            windows = {"all": self.window_rms(names, 0.0, float(self.t[-1]))}
            for start, stop in self.summary_settings.get("windows", []):
                if start < self.t[-1]:  # windows the run did not reach are left out
                    windows[f"{start:g}-{stop:g}s"] = self.window_rms(names, start, stop)
            cond = np.concatenate([self.condition[n] for n in names])
            finite = cond[np.isfinite(cond)]
            tracking[group] = {
                "rms_mm": windows,
                "condition_median": float(np.median(finite)) if finite.size else float("inf"),
                "condition_max": float(np.max(cond)),
            }
        return tracking

    def _elbow_down(self) -> dict:
        """Whether the ``elbow_joints`` stayed below 0 after ``elbow_after``, and how
        often one changed sign; empty when the scenario names none."""
        settings = self.summary_settings
        joints = [j for j in settings.get("elbow_joints", []) if j in self.joint_names]
        if not joints:
            return {}
        after = self.t > settings.get("elbow_after", 0.0) + 1e-9
        feet = np.stack([self.joint(j) for j in joints], axis=1)[after]
        # A foot joint changing sign is the leg flipping between elbow down and up.
        flips = int(np.count_nonzero(np.diff(np.sign(feet), axis=0) != 0))
        return {
            "held": bool(np.all(feet < 0.0)) if feet.size else None,
            "max_foot_rad": float(np.max(feet)) if feet.size else None,
            "flips": flips,
        }

    def summary(self) -> dict:
        """The headline figures of the run, as plain numbers (JSON-ready).

        Tracking errors are in mm, distances in m, times in µs.
        """
        times = self.step_time * 1e6
        summary = {
            "scenario": self.scenario,
            "mode": self.mode,
            "solver": self.solver,
            "steps": self.steps,
            "duration_s": float(self.t[-1]) if self.steps else 0.0,
            "toes": self._point_figures(),
            "tracking": self._tracking(),
            "joint_limits": {
                "max_excess": float(np.max(self.limit_excess)),
                "steps_outside": int(np.count_nonzero(self.limit_excess > 1e-9)),
            },
            "elbow_down": self._elbow_down(),
            "board": {"max_coupling_error": float(np.max(self.coupling_error))},
            "clearance": {k: float(np.min(v)) for k, v in self.clearance.items() if v.size},
            "timing": {
                "median_us": float(np.median(times)),
                "p99_us": float(np.percentile(times, 99)),
                "real_time_factor": float(self.dt / np.median(self.step_time)),
            },
            "infeasible_steps": int(np.count_nonzero(self.infeasible)),
        }
        return summary

    # -- files -----------------------------------------------------------------------

    def save(self, path: str | Path) -> Path:
        """Write the log as ``.npz`` (arrays) with the metadata inside."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, Any] = {
            "t": self.t,
            "q": self.q,
            "qdot": self.qdot,
            "step_time": self.step_time,
            "coupling_error": self.coupling_error,
            "limit_excess": self.limit_excess,
            "infeasible": self.infeasible,
            "clearance_steps": self.clearance_steps,
        }
        for prefix, table in (
            ("task_error", self.task_error),
            ("task_residual", self.task_residual),
            ("out_of_reach", self.out_of_reach),
            ("condition", self.condition),
            ("clearance", self.clearance),
        ):
            for name, values in table.items():
                arrays[f"{prefix}/{name}"] = values
        meta = {
            "scenario": self.scenario,
            "mode": self.mode,
            "solver": self.solver,
            "dt": self.dt,
            "joint_names": self.joint_names,
            "summary_settings": self.summary_settings,
        }
        np.savez_compressed(path, meta=np.array(json.dumps(meta)), **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Rollout:
        """Read a log written by :meth:`save`; :class:`InvalidInputError` for anything
        else."""
        from ..errors import InvalidInputError

        def refuse(why: str) -> InvalidInputError:
            return InvalidInputError(f"{path}: not a chester_qp log ({why})")

        try:
            data = np.load(Path(path), allow_pickle=False)
            meta = json.loads(str(data["meta"]))
        except (OSError, KeyError, ValueError, TypeError) as error:
            raise refuse(str(error)) from None
        if isinstance(meta, dict) and "report" in meta and "summary_settings" not in meta:
            meta["summary_settings"] = meta.pop("report")  # a log written before the rename
        keys = ("scenario", "mode", "solver", "dt", "joint_names", "summary_settings")
        if not isinstance(meta, dict) or any(key not in meta for key in keys):
            raise refuse(f"its metadata lacks some of {list(keys)}")
        arrays = ("t", "q", "qdot", "step_time", "coupling_error", "limit_excess", "infeasible")
        missing = [name for name in (*arrays, "clearance_steps") if name not in data.files]
        if missing:
            raise refuse(f"missing arrays {missing}")
        tables: dict[str, Any] = {
            k: {} for k in ("task_error", "task_residual", "out_of_reach", "condition", "clearance")
        }
        for key in data.files:
            if "/" in key:
                prefix, name = key.split("/", 1)
                if prefix not in tables:
                    raise refuse(f"unknown table {prefix!r}")
                tables[prefix][name] = data[key]
        try:
            return cls(
                scenario=str(meta["scenario"]),
                mode=str(meta["mode"]),
                solver=str(meta["solver"]),
                dt=float(meta["dt"]),
                joint_names=list(meta["joint_names"]),
                clearance_steps=data["clearance_steps"],
                summary_settings=dict(meta["summary_settings"]),
                **{name: data[name] for name in arrays},
                **tables,
            )
        except (TypeError, ValueError) as error:
            raise refuse(str(error)) from None
