"""Replay of saved runs in the browser: the robot, its floor and goals, a timeline, and
the run's errors and condition numbers synchronised with it.

:class:`ReplayViewer` serves one or more :class:`~chester_qp.Rollout` of the same
scenario: the first drawn solid with its goal markers and traces, the others as
see-through ghosts (for instance ``dls`` beside ``hqp``). Every time shown picks, in
each run, the logged step nearest to it.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import InvalidInputError
from ..camera import CameraSettings
from ..rollout import Rollout
from .follow import ROOT, Follower
from .goals import GoalTracks, goal_tracks
from .markers import GoalMarkers
from .plots import RunPlots
from .scene import Floor, RobotScene
from .server import DEFAULT_HOST, DEFAULT_PORT, page_address, start_server
from .timeline import Timeline

__all__ = ["GHOST_OPACITY", "ReplayViewer", "nearest_rows", "view_rollouts"]

#: Opacity of the runs drawn after the first.
GHOST_OPACITY = 0.3
_GHOST_TINTS = ((90, 140, 230), (230, 140, 60), (120, 200, 120))


def nearest_rows(t: np.ndarray, time: float) -> int:
    """The row of ``t`` (increasing times) nearest to ``time``."""
    t = np.asarray(t, dtype=float)
    i = int(np.clip(np.searchsorted(t, time), 1, t.size - 1)) if t.size > 1 else 0
    if t.size > 1 and abs(time - t[i - 1]) <= abs(t[i] - time):
        i -= 1
    return i


def _as_rollout(item: Rollout | str | Path) -> Rollout:
    return item if isinstance(item, Rollout) else Rollout.load(item)


def _labels(rollouts: Sequence[Rollout]) -> list[str]:
    from ..summary import run_labels

    return list(run_labels(list(rollouts)))


class ReplayViewer:
    """A browser page replaying runs of one scenario.

    Parameters
    ----------
    rollouts
        One or more runs (:class:`~chester_qp.Rollout` or paths of saved logs), of the
        same scenario's robot; the first is drawn solid, the others ghosted.
    scenario
        The :class:`~chester_qp.Scenario` (or its name or ``.toml`` path) they ran;
        default the one named in the first log.
    host, port
        Where the page is served (see
        :func:`~chester_qp.app.viewer.server.start_server`).
    floor
        ``"fixed"`` or ``"follow"``; default the scenario's ``[render] floor``.
    labels
        Legend names; default the runs' modes (and solvers where they differ).
    lighting
        ``"full"`` or ``"plain"`` (for a browser without a GPU; see
        :func:`~chester_qp.app.viewer.server.start_server`).

    Attributes
    ----------
    server
        The ``viser.ViserServer``.
    url
        The address to open.
    tracks
        The first run's goals and points in the world (:func:`~.goals.goal_tracks`).
    """

    def __init__(
        self,
        rollouts: Rollout | str | Path | Sequence[Rollout | str | Path],
        scenario: Any = None,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        floor: str | None = None,
        labels: Sequence[str] | None = None,
        lighting: str = "full",
    ) -> None:
        from ..scenario import Scenario, load_scenario

        items = [rollouts] if isinstance(rollouts, (Rollout, str, Path)) else list(rollouts)
        if not items:
            raise InvalidInputError("a replay needs at least one run")
        self.rollouts = [_as_rollout(r) for r in items]
        empty = [i for i, r in enumerate(self.rollouts) if r.steps == 0]
        if empty:
            raise InvalidInputError(f"run {empty[0]} has no steps to replay")
        if not isinstance(scenario, Scenario):
            scenario = load_scenario(self.rollouts[0].scenario if scenario is None else scenario)
        self.scenario = scenario
        robot = scenario.robot
        for i, rollout in enumerate(self.rollouts):
            if list(rollout.joint_names) != list(robot.joint_names):
                raise InvalidInputError(
                    f"run {i} ({rollout.scenario}, {rollout.mode}) does not fit scenario "
                    f"{scenario.name!r}'s robot: its joints are {rollout.joint_names}"
                )
        self.labels = list(labels) if labels is not None else _labels(self.rollouts)
        if len(self.labels) != len(self.rollouts):
            raise InvalidInputError(
                f"{len(self.labels)} labels for {len(self.rollouts)} runs: give one per run"
            )
        first = self.rollouts[0]
        self.tracks: GoalTracks = goal_tracks(scenario, first.q, first.t)
        self.server = server = start_server(
            host, port, label=f"chester_qp · {scenario.name}", lighting=lighting
        )
        self.url = page_address(server)
        settings = CameraSettings.from_mapping(scenario.render.get("camera"))
        self._body = settings.body
        start = robot.frame_pose(first.q[0], self._body)[0]
        self.follower = Follower(server, settings, start)  # first: the root of the rest
        self.scenes = [RobotScene(server, robot, f"{ROOT}/robot")]
        for i in range(1, len(self.rollouts)):
            self.scenes.append(
                RobotScene(
                    server, robot, f"{ROOT}/ghost{i}", opacity=GHOST_OPACITY,
                    tint=_GHOST_TINTS[(i - 1) % len(_GHOST_TINTS)], groups=self.scenes[0].groups,
                )
            )  # fmt: skip
        floor = floor if floor is not None else scenario.render.get("floor", "fixed")
        self.floor = Floor(server, self.scenes[0].shapes.floor_height, floor, name=f"{ROOT}/floor")
        self.markers = GoalMarkers(server, self.tracks.names, f"{ROOT}/goals")
        self.markers.add_traces(self.tracks.goal, self.tracks.point)
        self._info = server.gui.add_markdown(self._describe())
        self.row = 0
        self.shown = threading.Event()  # set after every frame (for scripts waiting)
        self.plots: RunPlots | None = None
        duration = float(max(r.t[-1] for r in self.rollouts))
        self.timeline = Timeline(server, duration, first.dt, self.show)
        with server.gui.add_folder("View"):
            follow = server.gui.add_checkbox("follow robot", initial_value=True)
            traces = server.gui.add_checkbox("traces", initial_value=True)
        follow.on_update(lambda _: setattr(self.follower, "enabled", bool(follow.value)))
        traces.on_update(lambda _: self.markers.set_traces_visible(bool(traces.value)))
        self.plots = RunPlots(server, self.rollouts, self.labels)
        self.timeline.seek(float(first.t[0]))

    def _describe(self) -> str:
        runs = ", ".join(
            f"**{label}**" + (" (solid)" if i == 0 else " (ghost)")
            for i, label in enumerate(self.labels)
        )
        return f"### {self.scenario.name}\n{self.scenario.description}\n\nRuns: {runs}"

    def show(self, time: float) -> None:
        """Draw every run at the logged step nearest to ``time`` (s)."""
        first = self.rollouts[0]
        self.row = row = nearest_rows(first.t, time)
        for scene, rollout in zip(self.scenes, self.rollouts):
            scene.show(rollout.q[nearest_rows(rollout.t, time)])
        self.floor.place(self.scenes[0], self._body)
        names = self.tracks.names
        self.markers.show(
            {n: self.tracks.goal[n][row] for n in names},
            {n: self.tracks.point[n][row] for n in names},
        )
        self.follower.move(self.scenes[0].body_position(self._body))
        if self.plots is not None:
            self.plots.mark(row)
        self.shown.set()

    def close(self) -> None:
        """Stop the timeline and the server."""
        self.timeline.close()
        self.server.stop()

    def __enter__(self) -> ReplayViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def view_rollouts(
    rollouts: Rollout | str | Path | Sequence[Rollout | str | Path],
    scenario: Any = None,
    host: str = DEFAULT_HOST,
    port: int = DEFAULT_PORT,
    floor: str | None = None,
    labels: Sequence[str] | None = None,
    lighting: str = "full",
) -> ReplayViewer:
    """Open a replay of runs in the browser and return at once (the page is served
    in the background until :meth:`ReplayViewer.close`); see :class:`ReplayViewer`.

    Examples
    --------
    >>> run = cq.load_scenario("skate").run(duration=5)  # doctest: +SKIP
    >>> viewer = view_rollouts(run)  # doctest: +SKIP
    >>> print(viewer.url)  # doctest: +SKIP
    """
    return ReplayViewer(rollouts, scenario, host, port, floor, labels, lighting)
