"""The ``view`` and ``live`` sub-commands of ``chester-qp``.

::

    chester-qp view LOG.npz [LOG.npz …] [--scenario NAME] [--floor fixed|follow]
                    [--host H] [--port P] [--lighting full|plain]
    chester-qp live [SCENARIO] [--mode hqp|weighted|dls] [--solver NAME] [--fps N]
                    [--robot FILE --frames A,B] [--host H] [--port P]
                    [--lighting full|plain]

Both print the address to open and serve the page until Ctrl-C. ``view`` replays
saved runs, the first drawn solid, the others ghosted; ``live`` runs a scenario's
controller in real time (or, with ``--robot``, any robot chester_qp loads, its
``--frames`` following goals placed in the page).
"""

from __future__ import annotations

import argparse
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .server import DEFAULT_HOST, DEFAULT_PORT, LIGHTING

__all__ = ["add_commands", "open_live", "serve_until_interrupted"]


def serve_until_interrupted(url: str, what: str, close: Callable[[], None]) -> int:
    """Print where to open the page, wait for Ctrl-C, then stop the server."""
    print(f"chester-qp: {what}: open {url} in a browser (Ctrl-C to stop)", flush=True)
    try:
        threading.Event().wait()
    except KeyboardInterrupt:
        pass
    finally:
        close()
    return 0


def _view(args: argparse.Namespace) -> int:
    from .replay import ReplayViewer

    viewer = ReplayViewer(
        [Path(p) for p in args.logs],
        args.scenario,
        args.host,
        args.port,
        args.floor,
        lighting=args.lighting,
    )
    return serve_until_interrupted(viewer.url, f"replay of {viewer.scenario.name}", viewer.close)


def _live_scenario(args: argparse.Namespace) -> Any:
    from ...errors import InvalidInputError
    from ...model.robot import Robot
    from ..scenario import load_scenario
    from .frame_goals import frame_scenario

    if args.robot is None:
        if args.frames:
            raise InvalidInputError("--frames goes with --robot")
        return load_scenario(args.scenario)
    frames = [f.strip() for f in (args.frames or "").split(",") if f.strip()]
    if not frames:
        raise InvalidInputError("--robot needs --frames: the frames whose goals to drag")
    return frame_scenario(Robot(args.robot), frames)


def open_live(args: argparse.Namespace) -> Any:
    """The :class:`~chester_qp.app.viewer.live.LiveSession` that ``chester-qp live``
    serves for its parsed ``args`` (started, serving its page)."""
    from ..choices import check_run_choices
    from .live import LiveSession

    # The run choices as ``chester-qp run`` checks them, before a scenario loads.
    check_run_choices([args.mode] if args.mode else [], args.solver)
    scenario = _live_scenario(args)
    return LiveSession(
        scenario, args.host, args.port, args.mode, args.solver, args.fps, lighting=args.lighting
    )


def _live(args: argparse.Namespace) -> int:
    session = open_live(args)
    return serve_until_interrupted(session.url, f"live {session.scenario.name}", session.close)


def _add_server_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--host",
        default=DEFAULT_HOST,
        help=f"address to listen on; default {DEFAULT_HOST} (this machine only); "
        "0.0.0.0 for every interface",
    )
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"default {DEFAULT_PORT}")
    parser.add_argument(
        "--lighting",
        choices=LIGHTING,
        default="full",
        help="plain: no environment light or shadows, for a browser without a GPU "
        "(drawing on the CPU), where it answers many times faster; default full",
    )


def add_commands(commands: Any, default_scenario: str) -> None:
    """Register ``view`` and ``live`` on ``chester-qp``'s sub-command parsers."""
    view = commands.add_parser(
        "view",
        help="replay saved logs in the browser",
        description="Replay logs written by 'chester-qp run' or 'compare' (log.npz) in the "
        "browser: the robot, its floor and goals, a timeline, and the tracking errors "
        "and condition numbers. Further logs are drawn as ghosts.",
    )
    view.add_argument("logs", nargs="+", metavar="LOG", help="the logs (.npz) to replay")
    view.add_argument(
        "--scenario", help="scenario name or .toml path; default: the one named in the log"
    )
    view.add_argument(
        "--floor", choices=("fixed", "follow"), help="default: the scenario's [render] floor"
    )
    _add_server_options(view)
    view.set_defaults(handler=_view)

    live = commands.add_parser(
        "live",
        help="run a scenario live in the browser, with draggable goals",
        description="Run a scenario's controller in real time and show it in the browser; "
        "drag a goal's gizmo (or type its position) and the controller follows. With "
        "--robot, any robot file chester_qp loads, its --frames following the goals.",
    )
    live.add_argument(
        "scenario",
        nargs="?",
        default=default_scenario,
        help=f"a scenario name or .toml path; default {default_scenario}",
    )
    live.add_argument("--mode", help="hqp, weighted or dls; default: the scenario's")
    live.add_argument("--solver", help="QP backend; default: the scenario's")
    live.add_argument("--fps", type=float, default=50.0, help="frames sent per second; default 50")
    live.add_argument("--robot", help="a URDF or MJCF file to steer instead of a scenario")
    live.add_argument("--frames", help="with --robot: comma-separated frames to steer")
    _add_server_options(live)
    live.set_defaults(handler=_live)
