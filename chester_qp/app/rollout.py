"""A run's record: what happened at every step, its headline figures, and its log."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib.npyio import NpzFile

from ..errors import InvalidInputError
from .clearance import GUARD_PREFIX, guard_figures
from .files import atomic_path, is_plain_name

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
        from the board legs to the board, and ``"guarded:{name}"`` of every collision
        avoidance's pairs, at ``clearance_steps`` (see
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
            point task}`` when it names none (``{}`` for a run without point tasks).
        """
        settings = self.summary_settings
        groups = {
            group: [n for n in settings.get(key, []) if n in self.condition]
            for group, key in TASK_GROUPS.items()
        }
        named = {g: names for g, names in groups.items() if names}
        # No group for a run without point tasks (a scenario of frame tasks).
        return named or ({"all": list(self.condition)} if self.condition else {})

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

        Tracking errors are in mm, distances in m, times in µs. ``"guarded"`` gives,
        per collision avoidance, its smallest measured distance and the measured steps
        closer than its ``min_distance``
        (:func:`~chester_qp.app.clearance.guard_figures`).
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
            "clearance": {
                k: float(np.min(v))
                for k, v in self.clearance.items()
                if v.size and not k.startswith(GUARD_PREFIX)
            },
            "guarded": guard_figures(self.clearance, self.summary_settings.get("guards", {})),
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
        """Write the log as ``.npz`` (arrays) with the metadata inside.

        The file is whole or absent: it is written beside ``path`` and takes its name
        only when complete (see :mod:`chester_qp.app.files`), so an interrupted save
        leaves the previous log of that name as it was.

        Parameters
        ----------
        path
            Where to write; ``.npz`` is appended when the name does not end with it.

        Returns
        -------
        Path
            The file written (with its ``.npz``).
        """
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        arrays: dict[str, Any] = {name: getattr(self, name) for name in _STEP_ARRAYS}
        arrays["clearance_steps"] = self.clearance_steps
        tables = {prefix: list(getattr(self, prefix)) for prefix in _TABLES}
        for prefix in _TABLES:
            for name, values in getattr(self, prefix).items():
                arrays[f"{prefix}/{name}"] = values
        meta = {
            "scenario": self.scenario,
            "mode": self.mode,
            "solver": self.solver,
            "dt": self.dt,
            "joint_names": self.joint_names,
            "summary_settings": self.summary_settings,
            "tables": tables,
        }
        with atomic_path(path) as tmp:
            # The metadata last: an archive cut short has none, and is refused.
            np.savez_compressed(tmp, **arrays, meta=np.array(json.dumps(meta)))
        return path

    @classmethod
    def load(cls, path: str | Path) -> Rollout:
        """Read a log written by :meth:`save`.

        Every array is read and checked against the step count and the joints: a
        damaged file (truncated, with flipped bits, empty, not an ``.npz``) or one
        whose arrays disagree is refused here rather than failing later.

        Raises
        ------
        InvalidInputError
            Anything but a whole log: the message names the file and what is wrong.
        """

        def refuse(why: str) -> InvalidInputError:
            return InvalidInputError(f"{path}: not a chester_qp log ({why})")

        data, meta = _read_log(Path(path), refuse)
        if isinstance(meta, dict) and "report" in meta and "summary_settings" not in meta:
            meta["summary_settings"] = meta.pop("report")  # a log written before the rename
        keys = ("scenario", "mode", "solver", "dt", "joint_names", "summary_settings")
        if not isinstance(meta, dict) or any(key not in meta for key in keys):
            raise refuse(f"its metadata lacks some of {list(keys)}")
        missing = [name for name in (*_STEP_ARRAYS, "clearance_steps") if name not in data]
        if missing:
            raise refuse(f"missing arrays {missing}")
        if not is_plain_name(meta["scenario"]):
            raise refuse(f"its scenario name {meta['scenario']!r} is not a plain name")
        for key in ("mode", "solver"):
            if not isinstance(meta[key], str):
                raise refuse(f"its {key} is not a string: {meta[key]!r}")
        dt, names = meta["dt"], meta["joint_names"]
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not 0 < dt < np.inf:
            raise refuse(f"its dt is not a number of seconds > 0: {dt!r}")
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise refuse(f"its joint_names are not a list of names: {names!r}")
        if not isinstance(meta["summary_settings"], dict):
            raise refuse("its summary_settings are not a table")
        tables: dict[str, Any] = {prefix: {} for prefix in _TABLES}
        for key, values in data.items():
            if "/" in key:
                prefix, name = key.split("/", 1)
                if prefix not in tables:
                    raise refuse(f"unknown table {prefix!r}")
                tables[prefix][name] = values
        _check_tables(tables, meta.get("tables"), refuse)
        _check_shapes(data, tables, len(names), refuse)
        return cls(
            scenario=meta["scenario"],
            mode=meta["mode"],
            solver=meta["solver"],
            dt=float(dt),
            joint_names=list(names),
            clearance_steps=data["clearance_steps"],
            summary_settings=dict(meta["summary_settings"]),
            **{name: data[name] for name in _STEP_ARRAYS},
            **tables,
        )


# The arrays of a log with one row per step, and the tables of per-task arrays.
_STEP_ARRAYS = ("t", "q", "qdot", "step_time", "coupling_error", "limit_excess", "infeasible")
_TABLES = ("task_error", "task_residual", "out_of_reach", "condition", "clearance")
_BOOLEAN = ("infeasible", "out_of_reach")


def _read_log(path: Path, refuse: Callable[[str], Exception]) -> tuple[dict[str, Any], Any]:
    """Every array of the ``.npz`` at ``path`` and its metadata, read in full."""
    try:
        size = path.stat().st_size
    except OSError as error:
        raise refuse(f"cannot be read: {error.strerror or error}") from None
    if size == 0:
        raise refuse("the file is empty")
    try:
        with open(path, "rb") as file:
            loaded = np.load(file, allow_pickle=False)
            if not isinstance(loaded, NpzFile):
                raise refuse(f"a single {type(loaded).__name__}, not an .npz archive of arrays")
            with loaded:
                data = {key: loaded[key] for key in loaded.files}
    except InvalidInputError:
        raise
    except Exception as error:
        # A truncated or corrupted zip, a member whose compressed data or header is
        # damaged: zipfile, zlib and NumPy's format reader each raise their own.
        raise refuse(f"damaged or truncated: {type(error).__name__}: {error}") from None
    meta = data.pop("meta", None)
    if meta is None:
        raise refuse("no metadata ('meta')")
    if meta.shape != () or meta.dtype.kind != "U":
        raise refuse("its metadata is not one string")
    try:
        return data, json.loads(str(meta))
    except ValueError as error:
        raise refuse(f"its metadata is not JSON: {error}") from None


def _check_tables(
    tables: dict[str, dict[str, np.ndarray]], listed: Any, refuse: Callable[[str], Exception]
) -> None:
    """The per-task tables are those the metadata lists (logs written since it does)
    and agree with each other: every task in each of ``task_error``,
    ``task_residual`` and ``out_of_reach``, every point task also in ``condition``."""
    if listed is not None:
        if not isinstance(listed, dict):
            raise refuse("its metadata's tables are not a table")
        for prefix in _TABLES:
            names = listed.get(prefix, [])
            if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
                raise refuse(f"its metadata's {prefix} is not a list of names: {names!r}")
            absent = [f"{prefix}/{n}" for n in names if n not in tables[prefix]]
            extra = [f"{prefix}/{n}" for n in tables[prefix] if n not in names]
            if absent:
                raise refuse(f"missing arrays {absent}")
            if extra:
                raise refuse(f"arrays its metadata does not list: {extra}")
    tasks = list(tables["task_error"])
    if not tasks:
        raise refuse("no task_error arrays: a run has one task at least")
    for prefix in ("task_residual", "out_of_reach"):
        if sorted(tables[prefix]) != sorted(tasks):
            raise refuse(f"its {prefix} tasks {list(tables[prefix])} are not its tasks {tasks}")
    strangers = [n for n in tables["condition"] if n not in tasks]
    if strangers:
        raise refuse(f"condition numbers of tasks it does not have: {strangers}")


def _check_shapes(
    data: dict[str, np.ndarray],
    tables: dict[str, dict[str, np.ndarray]],
    nq: int,
    refuse: Callable[[str], Exception],
) -> None:
    """Every array has one row per step (``t``'s length), ``q`` and ``qdot`` one
    column per joint, the clearance one value per ``clearance_steps``; types and
    times as a run writes them."""
    t = data["t"]
    if t.ndim != 1 or t.size == 0:
        raise refuse(f"t must be one time per step, got shape {t.shape}")
    steps = t.size
    expected: list[tuple[str, np.ndarray, tuple[int, ...]]] = []
    for name in _STEP_ARRAYS:
        shape: tuple[int, ...] = (steps, nq) if name in ("q", "qdot") else (steps,)
        expected.append((name, data[name], shape))
    for prefix in ("task_error", "task_residual", "out_of_reach", "condition"):
        expected.extend((f"{prefix}/{n}", v, (steps,)) for n, v in tables[prefix].items())
    clearance_steps = data["clearance_steps"]
    if clearance_steps.ndim != 1:
        raise refuse(f"clearance_steps must be 1-D, got shape {clearance_steps.shape}")
    expected.extend(
        (f"clearance/{n}", v, clearance_steps.shape) for n, v in tables["clearance"].items()
    )
    for name, values, shape in expected:
        boolean = name.split("/")[0] in _BOOLEAN
        if values.shape != shape:
            raise refuse(
                f"{name} has shape {values.shape}, but the log has {steps} steps "
                f"({nq} joints): expected {shape}"
            )
        if (values.dtype.kind == "b") != boolean or (not boolean and values.dtype.kind != "f"):
            kind = "true/false" if boolean else "floating-point"
            raise refuse(f"{name} must be {kind} values, got dtype {values.dtype}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise refuse("its times t are not finite and increasing")
    if not np.all(np.isfinite(data["q"])):
        raise refuse("q has non-finite values")
    if clearance_steps.size and (
        clearance_steps.dtype.kind not in "iu"
        or clearance_steps.min() < 0
        or clearance_steps.max() >= steps
    ):
        raise refuse(f"clearance_steps must be step numbers in 0..{steps - 1}")
