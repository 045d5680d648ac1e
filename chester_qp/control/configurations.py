"""Each thread's configuration of its last controller, for its next controller of the
same model.

A controller evaluates its kinematics on a :class:`mink.Configuration` of its own,
whose MuJoCo data a new one allocates and clears (about 0.6 ms for Chester's, a third
of a µs per step of a 20 s run). A run builds a controller, steps it, and is done
with it: :func:`release` leaves its configuration to the next controller built in the
same thread for the same model, which :func:`configuration_for` gives it set back to
where a new one starts: its data reset to the model's defaults, then its kinematics
at ``qpos0``.
"""

from __future__ import annotations

import mink
import mujoco

from ..model.spares import ThreadSpare

__all__ = ["configuration_for", "release"]

_SPARE: ThreadSpare[mink.Configuration] = ThreadSpare()


def configuration_for(model: mujoco.MjModel) -> mink.Configuration:
    """A configuration of ``model`` at its ``qpos0``: this thread's last one released
    (:func:`release`) if it is of ``model``, else a new one."""
    spare = _SPARE.take(model)  # its new controller's alone until released again
    if spare is None:
        return mink.Configuration(model)
    # As a new one starts: every state of the data at the model's defaults (mocap
    # poses, active equalities, no contacts, zero velocities; mj_resetData, a few µs
    # where a new MjData's allocation is about 1 ms), then the kinematics at qpos0.
    mujoco.mj_resetData(model, spare.data)
    spare.update(model.qpos0)
    return spare


def release(configuration: mink.Configuration) -> None:
    """Leave ``configuration`` to this thread's next :func:`configuration_for` of its
    model; its controller must not step again."""
    _SPARE.leave(configuration.model, configuration)
