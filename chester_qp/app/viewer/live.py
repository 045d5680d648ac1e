"""Live control in the browser: a scenario's controller stepped in real time, its goals
taken from the user.

:class:`LiveSession` runs the controller one ``dt`` at a time, at the scenario's rate,
in a thread of its own, and shows the robot in the page at most ``fps`` times a second.
Each point task follows its scenario goal until the user places it (dragging its
gizmo, typing its position in the panel, or :meth:`LiveSession.set_goal` from a
script); from then it holds that goal, in its task's frame (so that a toe target moves
with the body, as the scenario's goals do), until :meth:`LiveSession.release_goals`.

Everything that changes the controller (goals, mode, gains, damping, reset) is queued
and applied by the control thread between two steps: a controller steps one call at a
time, and a step never sees a half-made change. A change wakes the control thread at
once, and the frame showing the step that used it is sent right after that step
(:mod:`.live_loop`): the page sees the robot respond within a step and a frame. The
same methods serve a script or a notebook, which may also drive the loop itself with
:meth:`LiveSession.step` instead of :meth:`LiveSession.start`.

Without ``scenario motion`` the scenario's clock stops: the prescribed joints keep
their values and the goals stand still (zero feed-forward velocity).
"""

from __future__ import annotations

import queue
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ...control.controller import Controller
from ...control.records import StepInfo
from ...errors import ChesterError, InvalidInputError, as_number, as_numbers, check_name
from ..choices import check_run_choices
from .goals import PointGoals
from .held_goals import HeldGoals
from .live_loop import RealTimeLoop
from .server import DEFAULT_HOST, DEFAULT_PORT, page_address, start_server

__all__ = ["LiveSession", "LiveState"]

#: Steps whose times the readout's median covers.
_TIMES = 200


class LiveState:
    """What the session last did: read by the panel and by scripts.

    Attributes
    ----------
    steps
        Control steps taken since the start (or the last reset).
    t
        The scenario's clock (s); it stands while the motion is off.
    q
        The configuration after the last step.
    info
        The last step's :class:`~chester_qp.control.records.StepInfo`, or None.
    step_times
        The last steps' controller times (s).
    frames
        Frames sent to the page.
    error
        The last error a step raised (the session then pauses), or None.
    """

    def __init__(self, q: np.ndarray) -> None:
        self.steps = 0
        self.t = 0.0
        self.q = q.copy()
        self.info: StepInfo | None = None
        self.step_times: deque[float] = deque(maxlen=_TIMES)
        self.frames = 0
        self.error: str | None = None


class LiveSession:
    """A scenario's controller running live, shown and steered in the browser.

    Parameters
    ----------
    scenario
        The :class:`~chester_qp.Scenario` (its own tasks are copied: the session's
        changes stay in the session).
    host, port
        Where the page is served.
    mode, solver
        Controller mode and QP backend; default the scenario's.
    fps
        Frames per second sent to the page, at most.
    start
        Start the real-time loop at once (else call :meth:`start`, or :meth:`step`
        by hand).
    lighting
        ``"full"`` or ``"plain"`` (for a browser without a GPU; see
        :func:`~chester_qp.app.viewer.server.start_server`).

    Attributes
    ----------
    server, url
        The viser server and the address to open.
    state
        The :class:`LiveState`.
    goals
        The point tasks between their frames and the world
        (:class:`~chester_qp.app.viewer.goals.PointGoals`), for the caller's thread.
    held
        The goals the user holds (:class:`~chester_qp.app.viewer.held_goals.HeldGoals`).
    view, panel
        The page's scene and panel (:class:`~chester_qp.app.viewer.live_view.LiveView`).
    loop
        The threads that step and send in real time
        (:class:`~chester_qp.app.viewer.live_loop.RealTimeLoop`).
    """

    def __init__(
        self,
        scenario: Any,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        mode: str | None = None,
        solver: str | None = None,
        fps: float = 50.0,
        start: bool = True,
        lighting: str = "full",
    ) -> None:
        from .live_view import LiveView

        self.scenario = scenario.copy()
        self.robot = self.scenario.robot
        self.dt = float(self.scenario.dt)
        self.fps = as_number(fps, "fps", minimum=1.0)
        settings = self.scenario.controller_settings
        self.mode = mode or settings.get("mode", "hqp")
        check_run_choices([self.mode], solver)
        self.solver = solver
        # ε per level as the file gives it (one number for every level, or one each).
        self.damping = np.atleast_1d(np.asarray(settings.get("damping", 1e-6), dtype=float))
        self.dls_damping = float(settings.get("dls_damping", 0.1))
        self.motion = True
        # Views of the point goals, one per thread (each has its own kinematics): the
        # caller's, the control thread's, and the page's (in :class:`LiveView`).
        self.goals = PointGoals(self.scenario)
        self._control_goals = PointGoals(self.scenario)
        self.held = HeldGoals(self.scenario)
        self._commands: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()
        self._paused = threading.Event()
        self.loop = RealTimeLoop(self.dt, self.fps, self._tick, self.publish)
        self.on_frame: list[Callable[[LiveState], None]] = []
        self.controller, self.prescribed = self._build()
        self.state = LiveState(self.scenario.q_start)
        self.server = start_server(
            host, port, label=f"chester_qp live · {self.scenario.name}", lighting=lighting
        )
        self.url = page_address(self.server)
        self.view = LiveView(self.server, self)
        self.panel = self.view.panel
        self.publish()
        if start:
            self.start()

    # -- building --------------------------------------------------------------------

    def _build(self) -> tuple[Controller, Any]:
        overrides: dict[str, Any] = {"mode": self.mode, "dls_damping": self.dls_damping}
        overrides["damping"] = (
            self.damping.tolist() if self.damping.size > 1 else float(self.damping[0])
        )
        if self.solver is not None:
            overrides["solver"] = self.solver
        return self.scenario.build_controller(**overrides)

    # -- commands, applied by the control thread between steps -------------------------

    def _queue(self, command: Callable[[], None]) -> None:
        self._commands.put(command)
        if self.loop.running:
            self.loop.wake()  # applied now, not at the next tick
        else:  # stepped by hand: apply now
            self._apply_commands()

    def _apply_commands(self) -> bool:
        """Run the queued changes; whether there were any."""
        applied = False
        while True:
            try:
                command = self._commands.get_nowait()
            except queue.Empty:
                return applied
            applied = True
            try:
                command()
            except ChesterError as error:
                self.state.error = str(error)

    def set_goal(self, name: str, world: Sequence[float] | np.ndarray) -> None:
        """Hold point task ``name``'s goal at a world position (taken into the task's
        frame at the configuration of the next step)."""
        check_name("point task", name, self.goals.names, show_all=True)
        position = as_numbers(world, 3, f"goal of {name!r}")

        self._queue(
            lambda: self.held.hold(
                name, self._control_goals.from_world(self.state.q, name, position)
            )
        )

    def release_goals(self) -> None:
        """Let every point task follow its scenario goal again."""
        self._queue(self.held.release)

    def held_goals(self) -> dict[str, np.ndarray]:
        """The goals the user holds, in their tasks' frames."""
        return self.held.copy()

    def set_mode(self, mode: str) -> None:
        """Switch the controller to ``mode`` (``"hqp"``, ``"weighted"`` or ``"dls"``)."""
        check_run_choices([mode])

        def switch() -> None:
            self.mode = mode
            self.controller, self.prescribed = self._build()

        self._queue(switch)

    def set_gain(self, gain: float, task: str | None = None) -> None:
        """Set the gain (1/s) of one point task, or of every point task."""
        value = as_number(gain, "gain", minimum=0.0)
        names = (
            self.goals.names
            if task is None
            else [check_name("point task", task, self.goals.names, show_all=True)]
        )

        def apply() -> None:
            for name in names:
                self.scenario.task(name).gain = value

        self._queue(apply)

    def set_damping(
        self, damping: float | None = None, dls_damping: float | None = None, level: int = 0
    ) -> None:
        """Set the damping ε of one priority level (the first by default) and/or the
        ``dls`` mode's γ; the controller is rebuilt with them."""
        eps = None if damping is None else as_number(damping, "damping", minimum=0.0)
        gamma = None if dls_damping is None else as_number(dls_damping, "dls_damping", minimum=0.0)
        levels = len(self.controller.levels)
        if isinstance(level, bool) or not isinstance(level, int) or not 0 <= level < levels:
            raise InvalidInputError(
                f"level must be a priority level 0 to {levels - 1}, got {level!r}"
            )

        def apply() -> None:
            if eps is not None:
                damping = np.resize(self.damping, levels)
                damping[level] = eps
                self.damping = damping
            if gamma is not None:
                self.dls_damping = gamma
            self.controller, self.prescribed = self._build()

        self._queue(apply)

    def set_motion(self, on: bool) -> None:
        """Run (True) or stop (False) the scenario's clock: prescribed joints and goals."""
        self._queue(lambda: setattr(self, "motion", bool(on)))

    def reset(self) -> None:
        """Back to the start configuration and time, every goal released."""

        def apply() -> None:
            self.held.release()
            self.state = LiveState(self.scenario.q_start)
            self.controller, self.prescribed = self._build()

        self._queue(apply)

    def pause(self) -> None:
        """Stop stepping (the page stays served)."""
        self._paused.set()

    def resume(self) -> None:
        """Step again."""
        self.state.error = None
        self._paused.clear()

    @property
    def paused(self) -> bool:
        """Whether the loop is paused."""
        return self._paused.is_set()

    # -- one step --------------------------------------------------------------------

    def step(self, show: bool = True) -> StepInfo:
        """Apply the queued changes and take one control step.

        Parameters
        ----------
        show
            Send the result to the page (:meth:`publish`) too, unless the session's
            own threads run (:meth:`start`), which send at ``fps``.

        Returns
        -------
        StepInfo
            The step's record.
        """
        self._apply_commands()
        state = self.state
        q = state.q
        t_previous = state.t
        t = t_previous + self.dt if self.motion else t_previous
        if self.prescribed is not None:
            if self.motion:
                values = self.scenario.prescribed_values(t, q)
            else:
                values = np.array(
                    [q[self.robot.joint_index(j)] for j in self.scenario.prescribed_joints]
                )
            self.prescribed.set_values(values)
        self.held.set_targets(self.goals.names, self.motion, t_previous, t)
        start = time.perf_counter()
        q_next, info = self.controller.step(q, self.dt)
        state.step_times.append(time.perf_counter() - start)
        state.q, state.t, state.info = q_next, t, info
        state.steps += 1
        if show and not self.loop.running:
            self.publish()
        return info

    # -- the page ----------------------------------------------------------------------

    def goal_positions(self) -> dict[str, np.ndarray]:
        """Every point task's goal in the world, at the last configuration."""
        return self.held.world(self.goals, self.state.q, self.state.t)

    def publish(self) -> None:
        """Send the robot, its goals and the readouts to the page (one frame)."""
        state = self.state
        self.view.show(state.q, state.t, self.held)
        state.frames += 1
        for callback in self.on_frame:
            callback(state)

    # -- the loop ----------------------------------------------------------------------

    def start(self) -> None:
        """Run the controller in real time, and send frames at ``fps``, in two
        background threads (:class:`~chester_qp.app.viewer.live_loop.RealTimeLoop`)."""
        self.loop.start()

    def _tick(self) -> bool:
        """One tick of the control thread: the queued changes, then a step unless
        paused; whether there were changes (the page is then sent the result)."""
        changed = self._apply_commands()
        if not self._paused.is_set():
            try:
                self.step()
            except ChesterError as error:
                self.state.error = f"{type(error).__name__}: {error}"
                self._paused.set()
        return changed

    def close(self) -> None:
        """Stop the loop and the server."""
        self.loop.stop()
        self.server.stop()

    def __enter__(self) -> LiveSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
