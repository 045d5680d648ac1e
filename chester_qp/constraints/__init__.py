"""Hard constraints, one type per module; any :class:`mink.Limit` may stand beside them
(:mod:`.mink_limit`)."""

from .base import Constraint, JointSet
from .collision_avoidance import CollisionAvoidance
from .coupling import Coupling
from .joint_limits import JointLimits
from .joint_lock import JointLock
from .mink_limit import MinkLimit
from .prescribed import Prescribed
from .velocity_limits import VelocityLimits

__all__ = [
    "CollisionAvoidance",
    "Constraint",
    "Coupling",
    "JointLimits",
    "JointLock",
    "JointSet",
    "MinkLimit",
    "Prescribed",
    "VelocityLimits",
]
