r"""Goal trajectories with exact time derivatives.

Two families:

- **joint motions** (scalars, for prescribed joints): :class:`Constant`,
  :class:`Sine` (:math:`a \sin(\omega t + \varphi) + c`), :class:`SineSquared`
  (:math:`a \sin^2(\omega t) + c`), :class:`Ramp` (:math:`v_0 + \rho t`, optionally
  clamped);
- **point goals** (3-vectors in a task's reference frame): :class:`Hold`,
  :class:`Ellipse`, :class:`FigureEight` and :class:`Relative`, each optionally
  rotated by a prescribed joint's value about an axis, :math:`p(t) = b(t) + R_a(\theta(t))\,e(t)`.

Every trajectory returns ``(value, velocity)`` at a time, the velocity being the exact
derivative, so that a point task's feedforward is exact; ``over(times)`` gives them at
many times at once (a run's whole time grid before it starts), each element the number
the call at that time gives, bit for bit: the same operations in the same order, on
arrays. A subclass that defines only ``__call__`` (or ``_base`` and ``_shape``) gets an
``over`` that calls it at every time.
"""

from __future__ import annotations

import numpy as np

from ...errors import InvalidInputError

__all__ = [
    "MEMO_TIMES",
    "Constant",
    "Ellipse",
    "FigureEight",
    "Hold",
    "JointMotion",
    "PointGoal",
    "Ramp",
    "Relative",
    "Rotation",
    "Sine",
    "SineSquared",
]


#: The longest time grid whose goal tables :meth:`PointGoal.over` remembers (about
#: 10 MB of them per goal).
MEMO_TIMES = 200_000


def _matvec(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R[k] @ v[k]`` for every k: one matrix product per time, as the call's."""
    return np.matmul(R, v[..., None])[..., 0]


class JointMotion:
    """A scalar function of time with its derivative."""

    def __call__(self, t: float) -> tuple[float, float]:
        """``(value, rate)`` at time ``t``."""
        raise NotImplementedError

    def over(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(values, rates)``, each ``(len(times),)``, at every time."""
        pairs = [self(float(t)) for t in times]
        return (
            np.array([v for v, _ in pairs], dtype=float).reshape(len(pairs)),
            np.array([r for _, r in pairs], dtype=float).reshape(len(pairs)),
        )


class Constant(JointMotion):
    """:math:`q(t) = c`."""

    def __init__(self, value: float) -> None:
        self.value = float(value)

    def __call__(self, t: float) -> tuple[float, float]:
        return self.value, 0.0

    def over(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """See :meth:`JointMotion.over`."""
        return np.full(len(times), self.value), np.zeros(len(times))


class Sine(JointMotion):
    r""":math:`q(t) = a \sin(\omega t + \varphi) + c`."""

    def __init__(
        self, amplitude: float, omega: float, phase: float = 0.0, offset: float = 0.0
    ) -> None:
        self.amplitude, self.omega = float(amplitude), float(omega)
        self.phase, self.offset = float(phase), float(offset)

    def __call__(self, t: float) -> tuple[float, float]:
        angle = self.omega * t + self.phase
        return (
            self.amplitude * np.sin(angle) + self.offset,
            self.amplitude * self.omega * np.cos(angle),
        )

    def over(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """See :meth:`JointMotion.over`."""
        angle = self.omega * np.asarray(times, dtype=float) + self.phase
        return (
            self.amplitude * np.sin(angle) + self.offset,
            self.amplitude * self.omega * np.cos(angle),
        )


class SineSquared(JointMotion):
    r""":math:`q(t) = a \sin^2(\omega t) + c`, rate :math:`a\,\omega \sin(2\omega t)`."""

    def __init__(self, amplitude: float, omega: float, offset: float = 0.0) -> None:
        self.amplitude, self.omega, self.offset = float(amplitude), float(omega), float(offset)

    def __call__(self, t: float) -> tuple[float, float]:
        s = np.sin(self.omega * t)
        return (
            self.amplitude * s * s + self.offset,
            self.amplitude * self.omega * np.sin(2.0 * self.omega * t),
        )

    def over(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """See :meth:`JointMotion.over`."""
        t = np.asarray(times, dtype=float)
        s = np.sin(self.omega * t)
        return (
            self.amplitude * s * s + self.offset,
            self.amplitude * self.omega * np.sin(2.0 * self.omega * t),
        )


class Ramp(JointMotion):
    r""":math:`q(t) = \mathrm{clip}(v_0 + \rho t,\ lo,\ hi)`."""

    def __init__(
        self, start: float, rate: float, minimum: float = -np.inf, maximum: float = np.inf
    ) -> None:
        self.start, self.rate = float(start), float(rate)
        self.minimum, self.maximum = float(minimum), float(maximum)

    def __call__(self, t: float) -> tuple[float, float]:
        value = self.start + self.rate * t
        if value < self.minimum:
            return self.minimum, 0.0
        if value > self.maximum:
            return self.maximum, 0.0
        return value, self.rate

    def over(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """See :meth:`JointMotion.over`."""
        value = self.start + self.rate * np.asarray(times, dtype=float)
        low, high = value < self.minimum, value > self.maximum
        rate = np.where(low | high, 0.0, self.rate)
        return np.where(low, self.minimum, np.where(high, self.maximum, value)), rate


def _axis_rotation(axis: str, angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Rotation matrix about a coordinate axis and its derivative by the angle."""
    c, s = np.cos(angle), np.sin(angle)
    if axis == "x":
        R = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
        dR = np.array([[0, 0, 0], [0, -s, -c], [0, c, -s]])
    elif axis == "y":
        R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        dR = np.array([[-s, 0, c], [0, 0, 0], [-c, 0, -s]])
    elif axis == "z":
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        dR = np.array([[-s, -c, 0], [c, -s, 0], [0, 0, 0]])
    else:
        raise InvalidInputError(f"rotation axis must be 'x', 'y' or 'z', got {axis!r}")
    return R, dR


class Rotation:
    r"""A rotation about a coordinate axis by the value of a joint motion,
    :math:`R_a(\theta(t))`, with :math:`\dot R = R'_a(\theta)\,\dot\theta`."""

    def __init__(self, motion: JointMotion, axis: str) -> None:
        _axis_rotation(axis, 0.0)  # checks the axis
        self.motion, self.axis = motion, axis

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        angle, rate = self.motion(t)
        R, dR = _axis_rotation(self.axis, angle)
        return R, dR * rate

    def over(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(R, dR/dt)``, each ``(len(times), 3, 3)``, at every time."""
        angle, rate = self.motion.over(times)
        c, s = np.cos(angle), np.sin(angle)
        one, zero = np.ones_like(c), np.zeros_like(c)
        # The entries of _axis_rotation, time by time.
        if self.axis == "x":
            R = [[one, zero, zero], [zero, c, -s], [zero, s, c]]
            dR = [[zero, zero, zero], [zero, -s, -c], [zero, c, -s]]
        elif self.axis == "y":
            R = [[c, zero, s], [zero, one, zero], [-s, zero, c]]
            dR = [[-s, zero, c], [zero, zero, zero], [-c, zero, -s]]
        else:
            R = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
            dR = [[-s, -c, zero], [c, -s, zero], [zero, zero, zero]]
        R_t = np.moveaxis(np.array(R, dtype=float), 2, 0)
        dR_t = np.moveaxis(np.array(dR, dtype=float), 2, 0)
        return np.ascontiguousarray(R_t), np.ascontiguousarray(dR_t * rate[:, None, None])


class PointGoal:
    r"""A point goal :math:`p(t) = b(t) + R(t)\,e(t)`; subclasses give :math:`b` and
    :math:`e`, and an optional :class:`Rotation` gives :math:`R` (else the identity)."""

    def __init__(self, rotation: Rotation | None = None) -> None:
        self.rotation = rotation
        self._memo: tuple[float, tuple[np.ndarray, np.ndarray]] | None = None
        self._memo_over: tuple[np.ndarray, tuple[np.ndarray, np.ndarray]] | None = None

    def _base(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _shape(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(3), np.zeros(3)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(position, velocity)``, both ``(3,)`` and read-only, at time ``t``.

        The last evaluation is remembered: a run asks for each time several times (the
        target of one step, the velocity of the next, the error, a relative goal's
        base).
        """
        memo = self._memo  # read once: another thread may replace it meanwhile
        if memo is not None and memo[0] == t:
            return memo[1]
        b, db = self._base(t)
        e, de = self._shape(t)
        if self.rotation is None:
            position, velocity = b + e, db + de
        else:
            R, dR = self.rotation(t)
            position, velocity = b + R @ e, db + dR @ e + R @ de
        position.setflags(write=False)
        velocity.setflags(write=False)
        self._memo = (t, (position, velocity))
        return position, velocity

    def over(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(positions, velocities)``, each ``(len(times), 3)`` and read-only, at
        every time: what the call gives at each, bit for bit.

        The last times asked for are remembered, as the call remembers its last time:
        a run asks for its goals over its time grid, and a relative goal for the goal
        it follows over the same grid. A grid longer than :data:`MEMO_TIMES` is not
        remembered (its tables would outlive the run)."""
        times = np.asarray(times, dtype=float)
        memo = self._memo_over  # read once: another thread may replace it meanwhile
        if memo is not None and memo[0].shape == times.shape and np.array_equal(memo[0], times):
            return memo[1]
        if type(self).__call__ is not PointGoal.__call__:  # a goal of its own call
            position, velocity = _stacked([self(float(t)) for t in times], len(times))
        else:
            b, db = self._base_over(times)
            e, de = self._shape_over(times)
            if self.rotation is None:
                position, velocity = b + e, db + de
            else:
                R, dR = self.rotation.over(times)
                position = b + _matvec(R, e)
                velocity = db + _matvec(dR, e) + _matvec(R, de)
        position.setflags(write=False)
        velocity.setflags(write=False)
        if times.size <= MEMO_TIMES:
            kept = times.copy()  # the caller's array may change
            kept.setflags(write=False)
            self._memo_over = (kept, (position, velocity))
        return position, velocity

    def _base_over(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_base` at every time, ``(len(times), 3)`` each."""
        return _stacked([self._base(float(t)) for t in times], len(times))

    def _shape_over(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_shape` at every time, ``(len(times), 3)`` each."""
        if type(self)._shape is PointGoal._shape:
            # No shape (a held point): zeros at every time, without a call per time.
            return np.zeros((len(times), 3)), np.zeros((len(times), 3))
        return _stacked([self._shape(float(t)) for t in times], len(times))


def _stacked(
    pairs: list[tuple[np.ndarray, np.ndarray]], count: int
) -> tuple[np.ndarray, np.ndarray]:
    """The positions and the velocities of ``pairs``, each as one ``(count, 3)`` array."""
    positions = np.array([p for p, _ in pairs], dtype=float).reshape(count, 3)
    velocities = np.array([v for _, v in pairs], dtype=float).reshape(count, 3)
    return positions, velocities


class Hold(PointGoal):
    """A fixed point: :math:`p(t) = p_0`."""

    def __init__(self, position: np.ndarray) -> None:
        super().__init__()
        self.position = np.asarray(position, dtype=float)

    def _base(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self.position, np.zeros(3)

    def _base_over(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.broadcast_to(self.position, (len(times), 3)), np.zeros((len(times), 3))


class Ellipse(PointGoal):
    r"""An ellipse about a centre, rotated by a joint:
    :math:`p(t) = c + R(t)\,\big(s \sin(\omega t) + k \cos(\omega t) + o\big)`.

    Parameters
    ----------
    center
        :math:`c`, the point the ellipse is drawn around (before the offset).
    sin, cos
        The vectors :math:`s` and :math:`k` (the semi-axes, with their signs).
    omega
        Angular rate :math:`\omega` in rad/s.
    offset
        Constant shift :math:`o` inside the rotation.
    rotation
        :math:`R(t)`, or ``None`` for none.
    """

    def __init__(
        self,
        center: np.ndarray,
        sin: np.ndarray,
        cos: np.ndarray,
        omega: float,
        offset: np.ndarray | None = None,
        rotation: Rotation | None = None,
    ) -> None:
        super().__init__(rotation)
        self.center = np.asarray(center, dtype=float)
        self.sin, self.cos = np.asarray(sin, dtype=float), np.asarray(cos, dtype=float)
        self.omega = float(omega)
        self.offset = np.zeros(3) if offset is None else np.asarray(offset, dtype=float)

    def _base(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self.center, np.zeros(3)

    def _base_over(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.broadcast_to(self.center, (len(times), 3)), np.zeros((len(times), 3))

    def _shape(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        s, c = np.sin(self.omega * t), np.cos(self.omega * t)
        return (
            self.sin * s + self.cos * c + self.offset,
            self.omega * (self.sin * c - self.cos * s),
        )

    def _shape_over(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s, c = np.sin(self.omega * times)[:, None], np.cos(self.omega * times)[:, None]
        return (
            self.sin * s + self.cos * c + self.offset,
            self.omega * (self.sin * c - self.cos * s),
        )


class FigureEight(PointGoal):
    r"""A figure eight about a centre:
    :math:`p(t) = c + R(t)\,\big(a \sin(\omega t) + b \sin(2 \omega t)\big)`
    (a Lissajous curve of ratio 1:2; :math:`a` and :math:`b` its half-width and
    half-height vectors).

    Parameters
    ----------
    center
        :math:`c`, the crossing point of the eight.
    width, height
        :math:`a` and :math:`b`.
    omega
        Angular rate :math:`\omega` in rad/s (one eight every :math:`2\pi/\omega` s).
    rotation
        :math:`R(t)`, or ``None`` for none.
    """

    def __init__(
        self,
        center: np.ndarray,
        width: np.ndarray,
        height: np.ndarray,
        omega: float,
        rotation: Rotation | None = None,
    ) -> None:
        super().__init__(rotation)
        self.center = np.asarray(center, dtype=float)
        self.width, self.height = np.asarray(width, dtype=float), np.asarray(height, dtype=float)
        self.omega = float(omega)

    def _base(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self.center, np.zeros(3)

    def _base_over(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.broadcast_to(self.center, (len(times), 3)), np.zeros((len(times), 3))

    def _shape(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        w = self.omega
        s, c, s2, c2 = np.sin(w * t), np.cos(w * t), np.sin(2 * w * t), np.cos(2 * w * t)
        return self.width * s + self.height * s2, w * (self.width * c + 2 * self.height * c2)

    def _shape_over(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w = self.omega
        s, c = np.sin(w * times)[:, None], np.cos(w * times)[:, None]
        s2, c2 = np.sin(2 * w * times)[:, None], np.cos(2 * w * times)[:, None]
        return self.width * s + self.height * s2, w * (self.width * c + 2 * self.height * c2)


class Relative(PointGoal):
    r"""A point kept at a fixed vector from another goal, the vector rotated by a joint:
    :math:`p(t) = p_{other}(t) + R(t)\,d`."""

    def __init__(self, other: PointGoal, vector: np.ndarray, rotation: Rotation | None = None):
        super().__init__(rotation)
        self.other = other
        self.vector = np.asarray(vector, dtype=float)

    def _base(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self.other(t)

    def _base_over(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.other.over(times)

    def _shape(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self.vector, np.zeros(3)

    def _shape_over(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.broadcast_to(self.vector, (len(times), 3)), np.zeros((len(times), 3))
