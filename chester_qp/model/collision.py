r"""Collision shapes of a model: which ones, which pairs, their distances and the
distances' Jacobians.

A model's collision shapes are its geoms that take part in contacts (``contype`` or
``conaffinity`` non-zero). They are selected by name (:func:`select_geoms`): a geom's
name, a body's name (all its collision shapes), a prefix ending in ``*`` (the shapes of
every body whose name starts with it, as the legs ``front_left_*`` of a quadruped), or
``*`` for all of them.

The distance :math:`d` between two shapes and its witness points :math:`p_a, p_b` (the
closest points, on either shape) come from MuJoCo's ``mj_geomDistance`` (negative when
the shapes overlap, then the depth). With :math:`n = (p_b - p_a)/d` the unit normal
from :math:`a` to :math:`b` (its direction for :math:`d < 0` too),

.. math:: \dot d = n^T \big(J_b(p_b) - J_a(p_a)\big)\,\dot q,

:math:`J_x(p)` the Jacobian of the point :math:`p` fixed on shape :math:`x`'s body
(``mj_jac``): the witness points slide on the shapes, but their sliding is tangent
to both surfaces and does not change :math:`d` to first order.

A broad phase (:class:`ShapePairs`, :func:`broad_phase`) skips the pairs whose
bounding capsules lie farther apart than a detection distance: every shape lies
within a radius of a segment (a box within :math:`\sqrt{a^2 + b^2}` of its longest
axis, a capsule or cylinder within its radius of its axis, a sphere within its
radius of its centre, any other shape within ``geom_rbound`` of its centre), and two
shapes are at least the distance between their segments less both radii apart
(:func:`capsule_gap`). Two boxes or spheres are also at least the separation of
their projections on a unit axis apart, taken on the axes of both frames and the line
of their centres (:func:`box_gap`): parallel boxes side by side, whose capsules come
near, are then known to be apart without ``mj_geomDistance``.

On robots of hinges and slides, the Jacobians of all the pairs found are computed in
one compiled pass from the joints' axes and anchors (:func:`distance_rows`,
:math:`\partial p/\partial q_j = a_j \times (p - o_j)` for a hinge, :math:`a_j` for a
slide); otherwise by ``mj_jac`` (:func:`distance_jacobian`).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from ..errors import InvalidInputError, UnknownNameError
from ..jit import kernel
from .frames import moving_dofs

__all__ = [
    "ShapePairs",
    "box_gap",
    "broad_phase",
    "capsule_gap",
    "collision_geoms",
    "distance_jacobian",
    "distance_rows",
    "geom_label",
    "geom_pairs",
    "select_geoms",
]

_TOUCHING = 1e-10  # below this |d| the witness points give no normal: the centres do
_HINGE, _SLIDE = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)
_BOX = int(mujoco.mjtGeom.mjGEOM_BOX)
_ELLIPSOID = int(mujoco.mjtGeom.mjGEOM_ELLIPSOID)
_ALONG_Z = (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_CYLINDER))
_SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)


def collision_geoms(model: mujoco.MjModel) -> list[int]:
    """The geoms that take part in contacts (``contype`` or ``conaffinity`` non-zero)."""
    return [
        int(g) for g in np.flatnonzero((model.geom_contype != 0) | (model.geom_conaffinity != 0))
    ]


def _names(model: mujoco.MjModel, kind: mujoco.mjtObj, count: int) -> list[str]:
    return [mujoco.mj_id2name(model, kind, i) or "" for i in range(count)]


def select_geoms(model: mujoco.MjModel, selector: str | Sequence[str]) -> list[int]:
    """The collision shapes a selector names, in model order.

    Parameters
    ----------
    model
        The MuJoCo model.
    selector
        A geom's name, a body's name (its collision shapes), ``"prefix*"`` (the
        shapes of the bodies whose names start with ``prefix``), ``"*"`` (every
        collision shape), or a list of those.

    Raises
    ------
    UnknownNameError
        A name that is no geom or body (the message suggests close ones).
    InvalidInputError
        A selector that is not text, or that selects no collision shape.
    """
    if isinstance(selector, str):
        selectors: list[str] = [selector]
    elif isinstance(selector, Sequence) and all(isinstance(s, str) for s in selector):
        selectors = list(selector)
    else:
        raise InvalidInputError(
            f"a collision shape selector is a geom or body name, 'prefix*', '*', or a "
            f"list of those; got {selector!r}"
        )
    colliding = collision_geoms(model)
    bodies = _names(model, mujoco.mjtObj.mjOBJ_BODY, model.nbody)
    geoms = _names(model, mujoco.mjtObj.mjOBJ_GEOM, model.ngeom)
    chosen: set[int] = set()
    for s in selectors:
        if s.endswith("*"):
            prefix = s[:-1]
            found = [g for g in colliding if bodies[model.geom_bodyid[g]].startswith(prefix)]
        elif s in geoms and s:
            g = geoms.index(s)
            if g not in colliding:
                raise InvalidInputError(f"geom {s!r} is no collision shape (contype 0)")
            found = [g]
        elif s in bodies:
            body = bodies.index(s)
            found = [g for g in colliding if model.geom_bodyid[g] == body]
        else:
            raise UnknownNameError("geom or body", s, [n for n in geoms + bodies if n])
        if not found:
            raise InvalidInputError(f"{s!r} selects no collision shape of the model")
        chosen.update(found)
    return sorted(chosen)


def geom_pairs(
    model: mujoco.MjModel,
    first: Sequence[int],
    second: Sequence[int],
    exclude_adjacent: bool = True,
) -> list[tuple[int, int]]:
    """Every pair ``(a, b)``, ``a < b``, of a shape of ``first`` and one of ``second``
    that a motion can bring together: not on one body, not on bodies no joint moves
    apart (welded), nor, with ``exclude_adjacent``, on a body and its parent (their
    shapes usually overlap at the joint by design). Each pair once, in order."""
    pairs: set[tuple[int, int]] = set()
    for a in first:
        for b in second:
            if a == b:
                continue
            ba, bb = int(model.geom_bodyid[a]), int(model.geom_bodyid[b])
            if ba == bb or not moving_dofs(model, ba, bb):
                continue
            if exclude_adjacent and (
                model.body_parentid[ba] == bb or model.body_parentid[bb] == ba
            ):
                continue
            pairs.add((min(a, b), max(a, b)))
    return sorted(pairs)


def geom_label(model: mujoco.MjModel, geom: int) -> str:
    """A geom's name, or ``body#k`` (its ``k``-th collision shape) for an unnamed one."""
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom)
    if name:
        return name
    body = int(model.geom_bodyid[geom])
    same = [g for g in collision_geoms(model) if model.geom_bodyid[g] == body]
    k = same.index(geom) if geom in same else geom
    return f"{model.body(body).name}#{k}"


def distance_jacobian(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    a: int,
    b: int,
    distmax: float,
    jac_a: np.ndarray | None = None,
    jac_b: np.ndarray | None = None,
) -> tuple[float, np.ndarray | None]:
    r"""The signed distance between shapes ``a`` and ``b`` and its Jacobian
    :math:`\partial d/\partial q` (``(nv,)``; see the module docstring), or
    ``(distmax, None)`` when they are at least ``distmax`` apart.

    ``data`` holds the kinematics (``mj_kinematics`` and ``mj_comPos``); ``jac_a`` and
    ``jac_b`` are ``(3, nv)`` scratch arrays (new ones if not given).
    """
    fromto = np.empty(6)
    d = mujoco.mj_geomDistance(model, data, a, b, distmax, fromto)
    if d >= distmax:
        return float(distmax), None
    pa, pb = fromto[:3], fromto[3:]
    if abs(d) > _TOUCHING:
        normal = (pb - pa) / d
    else:  # touching: no witness direction; the centres' is the best there is
        normal = data.geom_xpos[b] - data.geom_xpos[a]
        normal = normal / max(np.linalg.norm(normal), _TOUCHING)
    nv = model.nv
    jac_a = np.empty((3, nv)) if jac_a is None else jac_a
    jac_b = np.empty((3, nv)) if jac_b is None else jac_b
    mujoco.mj_jac(model, data, jac_a, None, pa, int(model.geom_bodyid[a]))
    mujoco.mj_jac(model, data, jac_b, None, pb, int(model.geom_bodyid[b]))
    return float(d), normal @ (jac_b - jac_a)


@kernel
def capsule_gap(a, b, xpos, xmat, axis, half, radius):
    r"""A lower bound on the distance between shapes ``a`` and ``b`` from their
    bounding capsules: shape :math:`g` lies within ``radius[g]`` of the segment
    through its centre ``xpos[g]`` along its frame's axis ``axis[g]`` (column of
    ``xmat[g]``, row-major 3×3) of half-length ``half[g]``; two segments' distance is
    found by clamping each one's parameter in turn (exact for segments)."""
    ka, kb = axis[a], axis[b]
    hp, hq = half[a], half[b]
    u0, u1, u2 = xmat[a, ka], xmat[a, 3 + ka], xmat[a, 6 + ka]
    v0, v1, v2 = xmat[b, kb], xmat[b, 3 + kb], xmat[b, 6 + kb]
    w0, w1, w2 = xpos[a, 0] - xpos[b, 0], xpos[a, 1] - xpos[b, 1], xpos[a, 2] - xpos[b, 2]
    c = u0 * v0 + u1 * v1 + u2 * v2
    d = u0 * w0 + u1 * w1 + u2 * w2
    e = v0 * w0 + v1 * w1 + v2 * w2
    denom = 1.0 - c * c
    s = (c * e - d) / denom if denom > 1e-12 else 0.0
    s = min(hp, max(-hp, s))
    t = min(hq, max(-hq, c * s + e))
    s = min(hp, max(-hp, c * t - d))
    x = w0 + s * u0 - t * v0
    y = w1 + s * u1 - t * v1
    z = w2 + s * u2 - t * v2
    return np.sqrt(x * x + y * y + z * z) - radius[a] - radius[b]


@kernel
def box_gap(a, b, xpos, xmat, box, ball):
    r"""A lower bound on the distance between shapes ``a`` and ``b`` that are each a
    box of half-sizes ``box[g]`` in its frame ``xmat[g]`` (row-major 3×3) grown by a
    ball of radius ``ball[g]`` (a box: ``ball`` 0; a sphere: ``box`` 0): the largest
    separation of their projections on a unit axis :math:`L`,
    :math:`|w \cdot L| - \sum_k h_k |e_k \cdot L| - r` summed over both shapes, over
    the axes of both frames and the line of the centres (a projection on a unit axis
    never lengthens a distance)."""
    w0, w1, w2 = xpos[a, 0] - xpos[b, 0], xpos[a, 1] - xpos[b, 1], xpos[a, 2] - xpos[b, 2]
    norm = np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    best = norm - ball[a] - ball[b]  # the centres' line, boxes' extents subtracted below
    if norm > 0.0:
        l0, l1, l2 = w0 / norm, w1 / norm, w2 / norm
        for g in (a, b):
            for k in range(3):
                best -= box[g, k] * abs(l0 * xmat[g, k] + l1 * xmat[g, 3 + k] + l2 * xmat[g, 6 + k])
    for owner in (a, b):
        for k in range(3):
            l0, l1, l2 = xmat[owner, k], xmat[owner, 3 + k], xmat[owner, 6 + k]
            gap = abs(l0 * w0 + l1 * w1 + l2 * w2) - ball[a] - ball[b]
            for g in (a, b):
                for m in range(3):
                    gap -= box[g, m] * abs(
                        l0 * xmat[g, m] + l1 * xmat[g, 3 + m] + l2 * xmat[g, 6 + m]
                    )
            best = max(best, gap)
    return best


@kernel
def broad_phase(pairs, xpos, xmat, shape, kind, detection, out):
    r"""The pairs whose shapes may come within ``detection``: their indices into
    ``out``, and how many. Per geom, ``shape`` holds its bounding sphere's radius, its
    capsule's half-length and radius, its box's three half-sizes and its ball's radius,
    and ``kind`` its capsule's axis and whether it is a box or a sphere. A pair is
    dropped when its bounding spheres, its bounding capsules (:func:`capsule_gap`) or,
    for two boxes or spheres, the separation of their projections (:func:`box_gap`)
    lie at least ``detection`` apart.
    """
    rbound, half, radius, box, ball = (
        shape[:, 0],
        shape[:, 1],
        shape[:, 2],
        shape[:, 3:6],
        shape[:, 6],
    )
    axis, boxlike = kind[:, 0], kind[:, 1]
    count = 0
    for i in range(pairs.shape[0]):
        a, b = pairs[i, 0], pairs[i, 1]
        reach = detection + rbound[a] + rbound[b]  # the spheres first: cheapest
        w0, w1, w2 = xpos[a, 0] - xpos[b, 0], xpos[a, 1] - xpos[b, 1], xpos[a, 2] - xpos[b, 2]
        if reach <= 0.0 or w0 * w0 + w1 * w1 + w2 * w2 >= reach * reach:
            continue
        if capsule_gap(a, b, xpos, xmat, axis, half, radius) >= detection:
            continue
        if boxlike[a] and boxlike[b] and box_gap(a, b, xpos, xmat, box, ball) >= detection:
            continue
        out[count] = i
        count += 1
    return count


@kernel
def distance_rows(sides, index, fromto, distances, dofs, xaxis, xanchor, out):
    r"""Rows :math:`\partial d/\partial q = n^T (J_b(p_b) - J_a(p_a))` of pairs of
    shapes on a robot of hinges and slides: row ``i`` of the pair ``index[i]``, from
    the witness points ``fromto[i] = (p_a, p_b)`` and the distance ``distances[i]``
    (normal :math:`n = (p_b - p_a)/d`; the caller gives ``fromto`` with
    :math:`p_b - p_a = n` when the shapes touch). ``sides[p, j]``: 1 when dof :math:`j`
    moves pair ``p``'s body :math:`b` and not :math:`a`, -1 for :math:`a` and not
    :math:`b`, 0 otherwise; ``dofs[j]``: its joint and whether that is a hinge. A
    hinge's column at :math:`p` is :math:`a_j \times (p - o_j)`, a slide's
    :math:`a_j`."""
    for i in range(out.shape[0]):
        pair = index[i]
        d = distances[i]
        n0 = (fromto[i, 3] - fromto[i, 0]) / d
        n1 = (fromto[i, 4] - fromto[i, 1]) / d
        n2 = (fromto[i, 5] - fromto[i, 2]) / d
        for j in range(out.shape[1]):
            side = sides[pair, j]
            if side == 0:
                out[i, j] = 0.0
                continue
            jnt = dofs[j, 0]
            x0, x1, x2 = xaxis[jnt, 0], xaxis[jnt, 1], xaxis[jnt, 2]
            if not dofs[j, 1]:  # a slide moves every point alike
                value = n0 * x0 + n1 * x1 + n2 * x2
                out[i, j] = value if side > 0 else -value
                continue
            k = 3 if side > 0 else 0  # the witness point on the moved body
            r0 = fromto[i, k] - xanchor[jnt, 0]
            r1 = fromto[i, k + 1] - xanchor[jnt, 1]
            r2 = fromto[i, k + 2] - xanchor[jnt, 2]
            # n · (axis × r)
            value = n0 * (x1 * r2 - x2 * r1) + n1 * (x2 * r0 - x0 * r2) + n2 * (x0 * r1 - x1 * r0)
            out[i, j] = value if side > 0 else -value


def _capsules(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every geom's bounding capsule: the axis (0, 1, 2 of its frame), half-length
    and radius of a segment through its centre that it lies within."""
    n = model.ngeom
    axis, half, radius = np.zeros(n, dtype=np.int64), np.zeros(n), model.geom_rbound.copy()
    for g in range(n):
        kind, size = int(model.geom_type[g]), model.geom_size[g]
        if kind in (_BOX, _ELLIPSOID):  # within the box of its half-sizes
            k = int(np.argmax(size))
            others = np.delete(size, k)
            axis[g], half[g], radius[g] = k, size[k], float(np.hypot(*others))
        elif kind in _ALONG_Z:
            axis[g], half[g], radius[g] = 2, size[1], size[0]
        elif kind == _SPHERE:
            radius[g] = size[0]
    return axis, half, radius


def _boxes(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every geom as a box grown by a ball (see :func:`box_gap`): the half-sizes, the
    ball's radius, and whether the geom is one (a box or a sphere)."""
    n = model.ngeom
    box, ball, boxlike = np.zeros((n, 3)), np.zeros(n), np.zeros(n, dtype=np.bool_)
    for g in range(n):
        kind = int(model.geom_type[g])
        if kind == _BOX:
            box[g], boxlike[g] = model.geom_size[g], True
        elif kind == _SPHERE:
            ball[g], boxlike[g] = model.geom_size[g, 0], True
    return box, ball, boxlike


def _spheres(model: mujoco.MjModel) -> np.ndarray:
    """Every geom's bounding sphere's radius (``geom_rbound``; infinite for planes and
    height fields, whose ``geom_rbound`` 0 stands for no bound)."""
    return np.where(model.geom_rbound > 0, model.geom_rbound, np.inf)


def _dof_moves(model: mujoco.MjModel) -> np.ndarray:
    """``(nbody, nv)``: whether dof ``j`` is on body ``x``'s chain (moves it)."""
    moves = np.zeros((model.nbody, model.nv), dtype=np.bool_)
    for body in range(model.nbody):
        x = body
        while x > 0:
            start, count = model.body_dofadr[x], model.body_dofnum[x]
            if count:
                moves[body, start : start + count] = True
            x = model.body_parentid[x]
    return moves


class ShapePairs:
    """Pairs of collision shapes, with a broad phase, measured at a configuration.

    Parameters
    ----------
    model
        The MuJoCo model.
    pairs
        ``(a, b)`` geom ids.
    """

    def __init__(self, model: mujoco.MjModel, pairs: Sequence[tuple[int, int]]) -> None:
        self.model = model
        self.pairs = np.array(pairs, dtype=np.int64).reshape(-1, 2)
        self.bodies = model.geom_bodyid[self.pairs].astype(np.int64)
        self._pair_list = [(int(a), int(b)) for a, b in self.pairs]
        #: Every geom's bounding capsule ``(axis, half, radius)`` (:func:`capsule_gap`)
        #: and its box and ball ``(box, ball, boxlike)`` (:func:`box_gap`).
        self.capsules = _capsules(model)
        self.boxes = _boxes(model)
        # The same, packed for the broad phase (fewer arguments to pass at every step).
        self._shape = np.column_stack(
            [_spheres(model), *self.capsules[1:], self.boxes[0], self.boxes[1]]
        )
        self._kind = np.column_stack([self.capsules[0], self.boxes[2]]).astype(np.int64)
        # Scratch of a step, reused: the broad phase's finds, then the rows' pairs,
        # witness points, distances and normals' scales.
        self._found = np.empty(len(self), dtype=np.int64)
        self._index = np.empty(len(self), dtype=np.int64)
        self._fromto = np.empty((len(self), 6))
        self._values = np.empty(len(self))
        self._scales = np.empty(len(self))
        self._none = (np.empty(0, dtype=np.int64), np.empty(0), np.empty((0, model.nv)))
        #: Whether the compiled Jacobians serve (hinges and slides only); otherwise
        #: ``mj_jac``, which reads ``mj_comPos``'s quantities.
        self.compiled = bool(np.isin(model.jnt_type, (_HINGE, _SLIDE)).all())
        moves = _dof_moves(model).astype(np.int8)
        self._sides = moves[self.bodies[:, 1]] - moves[self.bodies[:, 0]]
        self._dofs = np.column_stack(
            [model.dof_jntid, model.jnt_type[model.dof_jntid] == _HINGE]
        ).astype(np.int64)
        self._jac = (np.empty((3, model.nv)), np.empty((3, model.nv)))
        self._data: mujoco.MjData | None = None
        self._views: tuple[np.ndarray, ...] = ()

    def __len__(self) -> int:
        return int(self.pairs.shape[0])

    def _arrays(self, data: mujoco.MjData) -> tuple[np.ndarray, ...]:
        # ``data``'s arrays are views of its buffers, fixed for its lifetime: taken
        # once per data rather than made anew at every step.
        if data is not self._data:
            self._data = data
            self._views = (data.geom_xpos, data.geom_xmat, data.xaxis, data.xanchor)
        return self._views

    def _near(self, data: mujoco.MjData, detection: float) -> int:
        xpos, xmat = self._arrays(data)[:2]
        return int(
            broad_phase(
                self.pairs,
                xpos,
                xmat,
                self._shape,
                self._kind,
                float(detection),
                self._found,
            )
        )

    def near(self, data: mujoco.MjData, detection: float) -> np.ndarray:
        """Indices of the pairs that the broad phase finds within ``detection`` (the
        others are at least that far apart)."""
        return self._found[: self._near(data, detection)].copy()

    def distances(self, data: mujoco.MjData, cap: float) -> np.ndarray:
        """Every pair's distance, those of at least ``cap`` given as ``cap``."""
        out = np.full(len(self), float(cap))
        for i in self._found[: self._near(data, cap)].tolist():
            a, b = self._pair_list[i]
            out[i] = min(cap, mujoco.mj_geomDistance(self.model, data, a, b, cap, None))
        return out

    def rows(
        self, data: mujoco.MjData, detection: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The pairs within ``detection``: their indices, distances and Jacobians
        ``(k, nv)``."""
        if not self.compiled:
            return self._rows_by_mj_jac(data, detection)
        count = self._near(data, detection)
        if count == 0:
            return self._none
        model, pairs, xpos = self.model, self._pair_list, self._views[0]
        fromto, values, scales, index = self._fromto, self._values, self._scales, self._index
        k = 0
        for i in self._found[:count].tolist():
            a, b = pairs[i]
            row = fromto[k]
            d = mujoco.mj_geomDistance(model, data, a, b, detection, row)
            if d >= detection:
                continue
            if abs(d) <= _TOUCHING:  # no witness direction: the centres' (unit)
                gap = xpos[b] - xpos[a]
                row[3:] = row[:3] + gap / max(float(np.linalg.norm(gap)), _TOUCHING)
                scales[k] = 1.0
            else:
                scales[k] = d  # what p_b - p_a is divided by for the unit normal
            values[k] = d
            index[k] = i
            k += 1
        if k == 0:
            return self._none
        out = np.empty((k, model.nv))
        distance_rows(
            self._sides,
            index[:k],
            fromto[:k],
            scales[:k],
            self._dofs,
            self._views[2],
            self._views[3],
            out,
        )
        return index[:k].copy(), values[:k].copy(), out

    def _rows_by_mj_jac(
        self, data: mujoco.MjData, detection: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        found: list[int] = []
        values: list[float] = []
        rows: list[np.ndarray] = []
        for i in self._found[: self._near(data, detection)].tolist():
            a, b = self._pair_list[i]
            d, jac = distance_jacobian(
                self.model, data, a, b, detection, self._jac[0], self._jac[1]
            )
            if jac is None:
                continue
            found.append(i)
            values.append(d)
            rows.append(jac)
        jacobians = np.array(rows).reshape(len(found), self.model.nv)
        return np.array(found, dtype=np.int64), np.array(values, dtype=float), jacobians
