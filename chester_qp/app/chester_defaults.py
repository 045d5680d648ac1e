"""Chester's layout of the application's figures.

:func:`~chester_qp.app.plots.plot_joints` draws whatever panels of joints it is given;
these are Chester's, and its default: one panel per leg, then the body's prescribed
angles and its height. What a scenario's summary groups and measures (its toes, its
legs and board) is the scenario file's to say, in its ``[summary]`` table.
"""

from __future__ import annotations

__all__ = ["JOINT_LABELS", "JOINT_PANELS"]

_LEG = "joint value (rad)"

#: ``(title, joints, axis label)`` of each panel, in the order they are drawn. The
#: board joint is drawn with the front-left leg, whose toe the board turns with.
JOINT_PANELS: tuple[tuple[str, tuple[str, ...], str], ...] = (
    (
        "front left leg",
        ("front_left_shoulder", "front_left_leg", "front_left_foot", "attach-board"),
        _LEG,
    ),
    ("front right leg", ("front_right_shoulder", "front_right_leg", "front_right_foot"), _LEG),
    ("rear left leg", ("rear_left_shoulder", "rear_left_leg", "rear_left_foot"), _LEG),
    ("rear right leg", ("rear_right_shoulder", "rear_right_leg", "rear_right_foot"), _LEG),
    ("prescribed body angles", ("world_yaw", "base_roll", "base_pitch"), "angle (rad)"),
    ("prescribed body height", ("base_vert",), "base_vert (m)"),
)

#: Legend labels of joints whose names mislead: the report's base_roll turns about y
#: and its base_pitch about x.
JOINT_LABELS: dict[str, str] = {
    "base_roll": "base_roll (about y)",
    "base_pitch": "base_pitch (about x)",
}
