"""Offscreen pictures and videos of Chester with MuJoCo's renderer.

:func:`render_frame` draws one configuration; :func:`render_rollout` turns a run's
record (a :class:`~chester_qp.Rollout` or its saved ``.npz`` log) into an MP4,
resampling the control-rate log to the video's frame rate. The camera follows a body
of the robot at a fixed distance, azimuth and elevation, as the scenario's
``[render]`` table sets::

    [render]
    floor_height = -0.2
    fps = 30
    width = 640
    height = 480
    camera = { body = "base_link", distance = 1.1, azimuth = 135.0, elevation = -20.0 }

The floor
---------
``floor="fixed"`` draws the model's floor where it is (the scenario's
``floor_height``). ``floor="follow"`` moves it, every frame, to just under the
robot's lowest visible point, so that Chester always rides on it: the skate's path
goes up and down a slope whose angle changes, which no fixed horizontal floor can
show, while a floor under the board shows the toes reaching the ground. The
renderer works on its own copy of the MuJoCo model, so moving the floor never
changes the robot's model. :func:`render_rollout` takes the choice from the
scenario's ``render["floor"]`` when it has one, else ``"fixed"``.

Lighting
--------
The model lights the scene with its own lights; MuJoCo adds a headlight at the
camera. The model's headlight is bright enough to wash the pale floor out to white,
so the renderer dims it by default (``headlight=HEADLIGHT``); ``headlight=None``
keeps the model's.

Headless machines
-----------------
MuJoCo needs an OpenGL context to render. Without a display, GLFW (MuJoCo's default
on Linux) cannot make one, and EGL must be used instead. MuJoCo picks its OpenGL
backend from the environment variable ``MUJOCO_GL`` **once, when** ``mujoco`` **is
first imported** (``import chester_qp`` already imports it). :func:`use_headless_gl`,
called on importing this module and before every renderer is made, therefore does two
things on Linux: when neither ``DISPLAY`` nor ``MUJOCO_GL`` is set it sets
``MUJOCO_GL=egl`` (for anything imported or started later); and when ``MUJOCO_GL``
asks for ``egl`` or ``osmesa`` but mujoco, imported earlier, took another backend, it
points mujoco's renderer at the asked backend's context class. Setting
``MUJOCO_GL=egl`` (or ``osmesa``) in the environment before starting Python is the
plainest way; setting it in ``os.environ`` any time before the first frame works too.
"""

from __future__ import annotations

import copy
import importlib
import os
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from ..errors import ChesterError, InvalidInputError
from ..model.robot import Robot
from .camera import FLOORS, FPS_RANGE, CameraSettings, check_fps
from .files import atomic_path
from .rollout import Rollout

__all__ = [
    "FLOORS",
    "FPS_RANGE",
    "HEADLIGHT",
    "SHADOW_SIZE",
    "VISIBLE_GROUPS",
    "CameraSettings",
    "RenderError",
    "SceneRenderer",
    "frame_indices",
    "lowest_point",
    "render_frame",
    "render_rollout",
    "use_headless_gl",
    "visible_robot_geoms",
]

_HEADLESS = ("egl", "osmesa")

#: Geom groups drawn: 0 holds the floor, 1 the robot's visuals. The collision
#: shapes (group 3) overlap the visuals and are hidden.
VISIBLE_GROUPS = (0, 1)
#: Ambient, diffuse and specular intensity of the camera's headlight.
HEADLIGHT = (0.1, 0.1, 0.05)
#: Side of the shadow map (pixels), at most. The model asks for 4096; on a software
#: OpenGL (a machine without a GPU) shadows are then most of a frame's time, and at
#: video sizes 1024 looks the same.
SHADOW_SIZE = 1024


class RenderError(ChesterError):
    """Rendering is not possible here (no OpenGL context) or was asked the impossible."""


def _gl_context_module() -> Any:
    """The module from which ``mujoco.Renderer`` takes its ``GLContext`` class, if found."""
    renderer_module = sys.modules.get(getattr(mujoco.Renderer, "__module__", ""))
    return getattr(renderer_module, "gl_context", None)


def use_headless_gl() -> str | None:
    """Make MuJoCo render offscreen without a display: EGL unless told otherwise.

    On Linux: when neither ``DISPLAY`` nor ``MUJOCO_GL`` is set, set
    ``MUJOCO_GL=egl``. Then, when ``MUJOCO_GL`` names a headless backend (``egl`` or
    ``osmesa``) that an already imported mujoco did not take (it reads the variable
    only when it is imported), switch mujoco's renderer to that backend's context.
    Elsewhere nothing changes.

    Returns
    -------
    str or None
        The value of ``MUJOCO_GL`` in effect afterwards.
    """
    if not sys.platform.startswith("linux"):
        return os.environ.get("MUJOCO_GL")
    if not os.environ.get("MUJOCO_GL") and not os.environ.get("DISPLAY"):
        os.environ["MUJOCO_GL"] = "egl"
    chosen = os.environ.get("MUJOCO_GL", "").lower().strip()
    module = _gl_context_module()
    if chosen in _HEADLESS and module is not None:
        current = getattr(getattr(module, "GLContext", None), "__module__", "")
        if current != f"mujoco.{chosen}":
            try:
                backend = importlib.import_module(f"mujoco.{chosen}")
            except ImportError as error:
                raise RenderError(
                    f"MuJoCo's {chosen} backend cannot load ({error}); install "
                    f"{'EGL (e.g. libegl1)' if chosen == 'egl' else 'OSMesa'} or choose "
                    "another MUJOCO_GL before starting Python"
                ) from None
            module.GLContext = backend.GLContext
    return os.environ.get("MUJOCO_GL")


use_headless_gl()


def visible_robot_geoms(model: mujoco.MjModel) -> np.ndarray:
    """Ids of the geoms drawn (:data:`VISIBLE_GROUPS`) that belong to the robot, not
    to the world body (the floor)."""
    return np.flatnonzero((model.geom_bodyid != 0) & np.isin(model.geom_group, VISIBLE_GROUPS))


def lowest_point(
    model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray, floor: int = -1
) -> float:
    """Height (world z, m) of the lowest point of ``geoms`` as ``data`` poses them
    (their bounding boxes, turned with them); without geoms, the ``floor`` geom's
    height (0 without a floor)."""
    g = np.asarray(geoms, dtype=int)
    if g.size == 0:
        return float(data.geom_xpos[floor, 2]) if floor >= 0 else 0.0
    z_row = data.geom_xmat[g].reshape(-1, 3, 3)[:, 2, :]
    centre, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
    low = data.geom_xpos[g, 2] + np.sum(z_row * centre, axis=1)
    return float(np.min(low - np.sum(np.abs(z_row) * half, axis=1)))


class SceneRenderer:
    """An offscreen renderer of a robot: one OpenGL context, reused for every frame.

    Parameters
    ----------
    robot
        The robot; its MuJoCo model (with floor and lights) is drawn.
    width, height
        Image size in pixels (at most the model's offscreen buffer, 1280 × 720 for
        Chester).
    camera
        :class:`CameraSettings` or a mapping of them.
    floor
        ``"fixed"`` (where the model has it) or ``"follow"`` (just under the robot,
        every frame); see the module's notes.
    headlight
        ``(ambient, diffuse, specular)`` of the camera's headlight, or None for the
        model's own.
    Examples
    --------
    >>> with SceneRenderer(robot, 640, 480) as renderer:  # doctest: +SKIP
    ...     image = renderer.render(q)
    """

    def __init__(
        self,
        robot: Robot,
        width: int = 640,
        height: int = 480,
        camera: CameraSettings | Mapping[str, Any] | None = None,
        floor: str = "fixed",
        headlight: tuple[float, float, float] | None = HEADLIGHT,
    ) -> None:
        self.robot = robot
        self.camera_settings = CameraSettings.from_mapping(camera)
        self._body = robot.body_id(self.camera_settings.body)
        if floor not in FLOORS:
            raise InvalidInputError(f"unknown floor {floor!r}; valid choices: {', '.join(FLOORS)}")
        self.floor = floor
        # A private copy: the follow floor moves a geom of it, and the robot's own
        # model (shared with controllers) must not change.
        self.model = model = copy.deepcopy(robot.mj_model)
        model.vis.quality.shadowsize = min(int(model.vis.quality.shadowsize), SHADOW_SIZE)
        width, height = int(width), int(height)
        max_w, max_h = model.vis.global_.offwidth, model.vis.global_.offheight
        if not (0 < width <= max_w and 0 < height <= max_h):
            raise RenderError(
                f"image size {width}x{height} is outside the model's offscreen buffer "
                f"(at most {max_w}x{max_h})"
            )
        self.width, self.height = width, height
        self._floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        if floor == "follow" and self._floor < 0:
            raise RenderError("floor='follow' needs a geom named 'floor' in the model")
        # The robot's visible geoms, whose lowest point the follow floor goes under.
        self._visible = visible_robot_geoms(model)
        self.headlight = None if headlight is None else tuple(float(v) for v in headlight)
        use_headless_gl()
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as error:  # GL failures come as several exception types
            raise RenderError(
                f"cannot create an offscreen OpenGL context (MUJOCO_GL="
                f"{os.environ.get('MUJOCO_GL', 'unset')!r}, DISPLAY="
                f"{os.environ.get('DISPLAY', 'unset')!r}): {error}. Without a display, "
                "install EGL or OSMesa and set MUJOCO_GL=egl or MUJOCO_GL=osmesa"
            ) from None
        self._data = mujoco.MjData(model)
        self.option = mujoco.MjvOption()
        self.option.geomgroup[:] = 0
        for group in VISIBLE_GROUPS:
            self.option.geomgroup[group] = 1
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = self.camera_settings.distance
        self.camera.azimuth = self.camera_settings.azimuth
        self.camera.elevation = self.camera_settings.elevation

    def lowest_point(self) -> float:
        """Height (world z, m) of the lowest point of the robot's visible geoms, as
        last posed (their bounding boxes, turned with them)."""
        return lowest_point(self.model, self._data, self._visible, self._floor)

    def _update(self, q: np.ndarray) -> None:
        model, data = self.model, self._data
        data.qpos[:] = self.robot.check_configuration(q)
        mujoco.mj_kinematics(model, data)
        if self.floor == "follow":
            # 1 mm below, so that the board's face does not flicker through the floor.
            model.geom_pos[self._floor, 2] = self.lowest_point() - 1e-3
            mujoco.mj_kinematics(model, data)
        # Lights and cameras are placed by their own pass, after the bodies.
        mujoco.mj_camlight(model, data)
        self.camera.lookat[:] = data.xpos[self._body]
        self._renderer.update_scene(data, camera=self.camera, scene_option=self.option)
        if self.headlight is not None:
            scene = self._renderer.scene
            for k in range(scene.nlight):
                light = scene.lights[k]
                if light.headlight:
                    light.ambient[:], light.diffuse[:], light.specular[:] = self.headlight

    def render(self, q: np.ndarray) -> np.ndarray:
        """The picture of configuration ``q``: ``(height, width, 3)`` uint8 RGB."""
        self._update(q)
        return self._renderer.render().copy()

    def segmentation(self, q: np.ndarray) -> np.ndarray:
        """Which geom each pixel shows: ``(height, width)`` geom ids, -1 for background.

        The same scene as :meth:`render`; useful to check what is in view.
        """
        self._update(q)
        self._renderer.enable_segmentation_rendering()
        try:
            seg = self._renderer.render()
        finally:
            self._renderer.disable_segmentation_rendering()
        ids = seg[..., 0].astype(int)
        is_geom = seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)
        return np.where(is_geom & (ids >= 0), ids, -1)

    def close(self) -> None:
        """Free the OpenGL context."""
        renderer = getattr(self, "_renderer", None)
        if renderer is not None:
            renderer.close()
            self._renderer = None

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def render_frame(
    robot: Robot,
    q: np.ndarray,
    camera: CameraSettings | Mapping[str, Any] | None = None,
    width: int = 640,
    height: int = 480,
    floor: str = "fixed",
    headlight: tuple[float, float, float] | None = HEADLIGHT,
) -> np.ndarray:
    """One picture of the robot at configuration ``q``.

    Parameters
    ----------
    robot
        The robot (its MuJoCo model, with the floor and lights it was loaded with).
    q
        Configuration, one value per joint.
    camera
        :class:`CameraSettings` or a mapping ``{body, distance, azimuth, elevation}``
        (a scenario's ``render["camera"]``); default: :class:`CameraSettings()`.
    width, height
        Image size in pixels.
    floor, headlight
        See :class:`SceneRenderer`.

    Returns
    -------
    numpy.ndarray
        ``(height, width, 3)`` uint8 RGB image. For many frames use a
        :class:`SceneRenderer`, which keeps its OpenGL context.
    """
    with SceneRenderer(robot, width, height, camera, floor, headlight) as renderer:
        return renderer.render(q)


def frame_indices(t: np.ndarray, fps: float) -> np.ndarray:
    """Rows of a log (times ``t``) shown by the frames of a video at ``fps``.

    Frame ``i`` shows the logged step nearest to ``t[0] + i / fps``, for every such
    time up to ``t[-1]``; so the video lasts as long as the run. Nearest samples,
    not interpolation: a joint that jumps (the travel's wrap-around) must not be drawn
    half-way.

    Returns
    -------
    numpy.ndarray
        ``(frames,)`` integer indices into ``t``.
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise InvalidInputError(f"t must be a non-empty 1-D array of times, got shape {t.shape}")
    if not np.isfinite(fps) or fps <= 0:
        raise InvalidInputError(f"fps must be a finite number > 0, got {fps!r}")
    count = int(np.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    times = t[0] + np.arange(count) / fps
    index = np.clip(np.searchsorted(t, times), 1, t.size - 1) if t.size > 1 else np.zeros(count)
    if t.size > 1:
        earlier = np.abs(times - t[index - 1]) <= np.abs(t[index] - times)
        index = np.where(earlier, index - 1, index)
    return index.astype(int)


def render_rollout(
    rollout_or_npz: Rollout | str | Path,
    scenario: Any = None,
    path: str | Path | None = None,
    fps: float | None = None,
    width: int | None = None,
    height: int | None = None,
    camera: CameraSettings | Mapping[str, Any] | None = None,
    floor: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Render a run to an MP4 video (H.264, through imageio-ffmpeg).

    Parameters
    ----------
    rollout_or_npz
        The run's :class:`~chester_qp.Rollout`, or the path of its saved log.
    scenario
        The :class:`~chester_qp.Scenario` it ran (for the robot, floor and
        ``[render]`` settings), a scenario name or ``.toml`` path, or None for the
        scenario named in the log.
    path
        The video file to write; default ``SCENARIO.mp4`` in the working directory.
        It is whole or absent: the frames go to a temporary file beside it, which
        takes its name once the video is complete (an error or Ctrl-C while
        rendering leaves the previous file of that name, if any, as it was).
    fps, width, height, camera, floor
        Override the scenario's ``[render]`` settings (``fps`` within
        :data:`~chester_qp.app.camera.FPS_RANGE`; ``floor``: ``"fixed"`` or
        ``"follow"``, see :class:`SceneRenderer`; default ``"fixed"``).
    progress
        Called as ``progress(frame, frames)`` after every frame.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    RenderError
        No OpenGL context can be made, or the size is not possible.
    InvalidInputError
        The log does not fit the scenario's robot, or ``fps`` is outside
        :data:`~chester_qp.app.camera.FPS_RANGE`.
    """
    import imageio.v2 as imageio

    from .scenario import Scenario, load_scenario

    rollout = (
        rollout_or_npz if isinstance(rollout_or_npz, Rollout) else Rollout.load(rollout_or_npz)
    )
    if rollout.steps == 0:
        raise InvalidInputError("the rollout has no steps to render")
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(rollout.scenario if scenario is None else scenario)
    robot = scenario.robot
    if list(rollout.joint_names) != list(robot.joint_names):
        raise InvalidInputError(
            f"the log's joints do not match scenario {scenario.name!r}'s robot: "
            f"{rollout.joint_names} vs {robot.joint_names}"
        )
    settings = scenario.render
    fps = check_fps(fps if fps is not None else settings.get("fps", 30))
    width = int(width if width is not None else settings.get("width", 640))
    height = int(height if height is not None else settings.get("height", 480))
    if width % 2 or height % 2:
        # H.264 in the yuv420p pixel format that players expect needs even sizes.
        raise RenderError(f"video width and height must be even, got {width}x{height}")
    camera = CameraSettings.from_mapping(camera if camera is not None else settings.get("camera"))
    floor = floor if floor is not None else settings.get("floor", "fixed")
    path = Path(path) if path is not None else Path(f"{scenario.name}.mp4")
    rows = frame_indices(rollout.t, fps)
    with SceneRenderer(robot, width, height, camera, floor) as renderer, atomic_path(path) as tmp:
        writer = imageio.get_writer(
            tmp,
            format="FFMPEG",
            mode="I",
            fps=fps,
            codec="libx264",
            pixelformat="yuv420p",
            quality=8,
            macro_block_size=1,
        )
        try:
            for i, row in enumerate(rows):
                writer.append_data(renderer.render(rollout.q[row]))
                if progress is not None:
                    progress(i + 1, rows.size)
        finally:
            writer.close()
    return path
