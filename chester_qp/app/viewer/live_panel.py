"""The live session's panel: run controls, the controller's settings, every point
goal as three numbers, and readouts of the last steps.

The goal fields and the gizmos are two ways to place a goal: typing a position moves
the gizmo there (through the session, which holds the goal and draws it), dragging a
gizmo writes its position into the field. While a goal is the scenario's (not held),
its gizmo and its field follow it as the scenario's motion moves it; a held goal's
field keeps what the user typed or dragged, and a gizmo being dragged is not moved.
Readouts (step time, real-time factor, the levels' residuals, the tasks out of
reach) and the followed fields are rewritten a few times a second.

A typed or dragged goal is handed to the session on viser's event loop, as it arrives (the
session only queues it and wakes its control thread), rather than through viser's
thread pool: one hand-over fewer between the page and the step that uses it.
"""

from __future__ import annotations

import time
from collections.abc import Collection, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ...control.controller import MODES
from ...errors import ChesterError
from .follow import ROOT

if TYPE_CHECKING:
    from .live import LiveSession

__all__ = ["READOUT_PERIOD", "LivePanel"]

#: Seconds between two rewrites of the readouts.
READOUT_PERIOD = 0.25
#: Gizmo size (m).
_GIZMO = 0.09
#: Seconds after the user's last edit of a field during which it is not followed: the
#: edit reaches the session's held goals only at the control thread's next step.
_EDIT_GRACE = 1.0
#: A followed field is rewritten when its goal moved by more than this (m): half the
#: fields' step, so that the field shows the goal to the digits it displays.
_FIELD_TOLERANCE = 5e-4


class LivePanel:
    """The GUI of a :class:`~chester_qp.app.viewer.live.LiveSession`.

    Parameters
    ----------
    server
        The viser server.
    session
        The session the controls act on.
    """

    def __init__(self, server: Any, session: LiveSession) -> None:
        self.server = server
        self.session = session
        gui = server.gui
        scenario = session.scenario
        gui.add_markdown(f"### {scenario.name} (live)\n{scenario.description}")
        with gui.add_folder("Run"):
            self.pause = gui.add_button("Pause")
            self.resume = gui.add_button("Resume", visible=False)
            self.reset = gui.add_button("Reset")
            self.motion = gui.add_checkbox("scenario motion", initial_value=True)
            self.release = gui.add_button("Release goals")
        with gui.add_folder("Controller"):
            self.mode = gui.add_dropdown("mode", MODES, initial_value=session.mode)
            first = next(iter(scenario.task(n) for n in session.goals.names), None)
            self.gain = gui.add_slider(
                "point gain (1/s)", min=0.0, max=100.0, step=0.5,
                initial_value=float(first.gain) if first is not None else 1.0,
            )  # fmt: skip
            self.damping = gui.add_number(
                "damping ε (level 0)", initial_value=float(session.damping[0]), min=0.0,
                step=1e-6,
            )  # fmt: skip
            self.dls_damping = gui.add_slider(
                "dls damping γ", min=0.0, max=1.0, step=0.01, initial_value=session.dls_damping
            )
        self.fields: dict[str, Any] = {}
        self.gizmos: dict[str, Any] = {}
        self.dragging: set[str] = set()
        self._edited: dict[str, float] = {}  # field: when the user last changed it
        start = session.goal_positions()
        with gui.add_folder("Goals (world, m)"):
            for name in session.goals.names:
                field = gui.add_vector3(name, tuple(float(v) for v in start[name]), step=0.001)
                field.on_update(self._typed(name))
                self.fields[name] = field
        for name in session.goals.names:
            gizmo = server.scene.add_transform_controls(
                f"{ROOT}/gizmos/{name}", scale=_GIZMO, disable_rotations=True, depth_test=False,
                position=tuple(start[name]),
            )  # fmt: skip
            gizmo.on_update(self._dragged(name))
            self.gizmos[name] = gizmo
        with gui.add_folder("Readouts"):
            self.readout = gui.add_markdown("")
        self._last_readout = 0.0
        self.pause.on_click(lambda _: self._set_paused(True))
        self.resume.on_click(lambda _: self._set_paused(False))
        self.reset.on_click(lambda _: session.reset())
        self.release.on_click(lambda _: session.release_goals())
        self.motion.on_update(lambda _: session.set_motion(bool(self.motion.value)))
        self.mode.on_update(self._from_client(lambda: session.set_mode(str(self.mode.value))))
        self.gain.on_update(self._from_client(lambda: session.set_gain(float(self.gain.value))))
        self.damping.on_update(
            self._from_client(lambda: session.set_damping(damping=float(self.damping.value)))
        )
        self.dls_damping.on_update(
            self._from_client(
                lambda: session.set_damping(dls_damping=float(self.dls_damping.value))
            )
        )

    @staticmethod
    def _from_client(action: Any) -> Any:
        def callback(event: Any) -> None:
            if event.client is not None:  # the server's own writes are not requests
                action()

        return callback

    def _set_paused(self, paused: bool) -> None:
        if paused:
            self.session.pause()
        else:
            self.session.resume()
        self.pause.visible, self.resume.visible = not paused, paused

    def _typed(self, name: str) -> Any:
        async def callback(event: Any) -> None:
            # A coroutine: viser awaits it on its event loop, at once (see the module).
            if event.client is None:  # the server's own write (a followed goal)
                return
            self._edited[name] = time.perf_counter()
            try:
                self.session.set_goal(name, np.asarray(self.fields[name].value, dtype=float))
            except ChesterError as error:  # a value the session refuses: shown, not raised
                self.session.state.error = str(error)

        return callback

    def _dragged(self, name: str) -> Any:
        async def callback(event: Any) -> None:  # on the event loop, as :meth:`_typed`
            phase = getattr(event, "phase", "update")
            if phase == "start":
                self.dragging.add(name)
            self._edited[name] = time.perf_counter()
            position = np.asarray(event.target.position, dtype=float)
            self.session.set_goal(name, position)
            self.fields[name].value = tuple(float(v) for v in position)
            if phase == "end":
                self.dragging.discard(name)

        return callback

    def show(self, goals: Mapping[str, np.ndarray], held: Collection[str] = ()) -> None:
        """Move the gizmos to the goals (but not one being dragged) and, every
        :data:`READOUT_PERIOD`, rewrite the readouts and the fields of the goals not
        ``held`` (the scenario's, which its motion moves)."""
        for name, position in goals.items():
            if name not in self.dragging:
                self.gizmos[name].position = position
        now = time.perf_counter()
        if now - self._last_readout >= READOUT_PERIOD:
            self._last_readout = now
            self.follow_fields(goals, held)
            self.readout.content = self.readouts()
            paused = self.session.paused
            if self.pause.visible == paused:
                self.pause.visible, self.resume.visible = not paused, paused

    def follow_fields(self, goals: Mapping[str, np.ndarray], held: Collection[str]) -> None:
        """Write into each field the goal it shows, unless the user holds that goal
        (typed or dragged: the field is the user's), drags its gizmo, or has just
        changed it (:data:`_EDIT_GRACE`: the change may not be held yet)."""
        now = time.perf_counter()
        for name, position in goals.items():
            if name in held or name in self.dragging:
                continue
            if now - self._edited.get(name, -np.inf) < _EDIT_GRACE:
                continue
            field = self.fields[name]
            if np.max(np.abs(np.asarray(field.value, dtype=float) - position)) > _FIELD_TOLERANCE:
                field.value = tuple(round(float(v), 4) for v in position)

    def readouts(self) -> str:
        """The readouts as Markdown."""
        session, state = self.session, self.session.state
        lines = [f"t = {state.t:.2f} s, {state.steps} steps, mode **{session.mode}**"]
        if state.step_times:
            median = float(np.median(state.step_times))
            lines.append(
                f"step time: median {median * 1e6:.0f} µs, {session.dt / median:.0f}× real time"
            )
        info = state.info
        if info is not None:
            residuals = ", ".join(f"{r:.2e}" for r in info.level_residuals)
            lines.append(f"level residuals: {residuals}")
            out = info.out_of_reach
            lines.append("out of reach: " + (", ".join(f"**{n}**" for n in out) if out else "none"))
        held = list(session.held_goals())
        lines.append("held goals: " + (", ".join(held) if held else "none (scenario goals)"))
        if state.error:
            lines.append(f"**stopped:** {state.error}")
        return "\n\n".join(lines)
