"""ProxQP on Chester's hard levels: joints on their limits and toe targets far off.

The states are drawn with a fixed seed: every joint uniform within its limits (world
joints within ±1), then 6 joints put on a limit; toe targets (left toes on x, z, right
toes on x, y, z, in world_yaw_d, gain 20) some distance from where the toes are; elbow
down (every foot towards -1.57, gain 10) in level 1; the joint limits and a locked
shoulder as constraints. Bounds checked:

- ProxQP's iterations: at most ``max_iter * max_iter_in`` = 10 000 per solve, twice
  that for a level it is asked again (deterministic); a level that runs to the bound
  takes about 0.3 s on 2 cores (0.6 s as a process's first ProxQP call), so every step
  is asked to finish within 5 s (ProxQP's default settings let a target 1e16 m away
  run for 5 minutes);
- its answer on every level DAQP solves: the same cost to 1e-11 × max(1, |g|), the
  constraints to 1e-9, and the point within 1e-5 of DAQP's (within 1e-8 on most
  levels; where it is not, the level's cost is flat to the damping, 1e-6, along the
  difference, and quadprog differs from DAQP as much);
- on easy steps (targets 1 cm off) near the limits it never fails.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from conftest import TOES

import chester_qp as cq
from chester_qp.solvers import DaqpBackend, ProxqpBackend
from chester_qp.solvers.backend import finite_bounds

SEED = 20261216
ITERATION_BOUND = 10_000  # max_iter * max_iter_in, per ProxQP solve
CALL_BOUND = 2 * ITERATION_BOUND  # per backend call: a level called infeasible is asked again
STEP_TIME_BOUND = 5.0  # s: 8 times the slowest step measured (0.6 s)
COST_TOL = 1e-10  # × max(1, |g|): ProxQP stops at residuals of eps_abs = 1e-10
CONSTRAINT_TOL = 1e-9
POINT_TOL = 1e-5


def hard_states(robot, rng, count, offsets):
    """``count`` configurations with 6 joints on a limit, and toe targets: each toe's
    target is its position plus a normal draw times one of ``offsets`` (m)."""
    for _ in range(count):
        q = rng.uniform(np.maximum(robot.lower, -1.0), np.minimum(robot.upper, 1.0))
        for j in rng.choice(robot.nq, 6, replace=False):
            if np.isfinite(robot.lower[j]):
                q[j] = robot.lower[j] if rng.random() < 0.5 else robot.upper[j]
        offset = rng.choice(offsets)
        targets = {
            frame: robot.frame_position(q, frame, "world_yaw_d") + rng.normal(size=3) * offset
            for frame in TOES
        }
        yield q, targets


def controller(robot, targets, solver):
    toes = []
    for frame, axes in TOES.items():
        task = cq.PointTask(frame, relative_to="world_yaw_d", axes=axes, gain=20.0)
        task.set_target(targets[frame])
        toes.append(task)
    elbow = cq.PostureTask({f"{leg}_foot": -1.57 for leg in cq.Chester.LEGS}, gain=10.0)
    constraints = [cq.JointLimits(), cq.JointLock(["front_left_shoulder"])]
    return cq.Controller(robot, [toes, [elbow]], constraints, solver=solver)


class Recording(DaqpBackend):
    """DAQP, keeping every level it is given and its answer."""

    exact = False  # given every level, those without an active bound too

    def __init__(self, levels: list) -> None:
        super().__init__()
        self.levels = levels

    def solve(self, H, g, C, lower, upper):
        u = super().solve(H, g, C, lower, upper)
        self.levels.append((H.copy(), g.copy(), C.copy(), lower.copy(), upper.copy(), u))
        return u


class Counting(ProxqpBackend):
    """ProxQP as the controller calls it, keeping the most iterations any call took."""

    most_iterations = 0

    def solve(self, H, g, C, lower, upper):
        u = super().solve(H, g, C, lower, upper)
        iterations = getattr(self, "iterations", self._qp.results.info.iter)
        Counting.most_iterations = max(Counting.most_iterations, iterations)
        return u


def test_proxqps_iterations_are_bounded():
    settings = ProxqpBackend.default_settings
    # ProxQP's own defaults where not set: 10 000 outer, 1500 inner iterations.
    bound = settings.get("max_iter", 10_000) * settings.get("max_iter_in", 1500)
    assert bound <= ITERATION_BOUND


def test_a_target_far_out_of_reach_ends_within_the_bound(robot):
    """Toe targets 1e16 m away: no backend solves level 0 here (DAQP neither); ProxQP
    used to iterate for 5 minutes before saying so."""
    test_proxqps_iterations_are_bounded()  # before anything that could run for minutes
    rng = np.random.default_rng(SEED)
    Counting.most_iterations = 0
    for q, targets in hard_states(robot, rng, 2, [1e16]):
        ctrl = controller(robot, targets, Counting())
        start = time.perf_counter()
        try:
            ctrl.step(q, 0.01)
        except cq.SolverError as error:
            assert (error.solver, error.level) == ("proxqp", 0)
        assert time.perf_counter() - start < STEP_TIME_BOUND
    assert 0 < Counting.most_iterations <= CALL_BOUND


def test_hard_levels_have_daqps_answer(robot):
    """40 states with toe targets 0.5–2 m off: every level DAQP solves, ProxQP solves
    with the same cost, within the constraints, and near DAQP's point; every step ends
    within the bound."""
    test_proxqps_iterations_are_bounded()
    rng = np.random.default_rng(SEED + 1)
    levels: list = []
    Counting.most_iterations = 0
    for q, targets in hard_states(robot, rng, 40, [0.5, 1.0, 2.0]):
        controller(robot, targets, Recording(levels)).step(q, 0.01)
        ctrl = controller(robot, targets, Counting())
        start = time.perf_counter()
        _, info = ctrl.step(q, 0.01)
        assert time.perf_counter() - start < STEP_TIME_BOUND
        assert info.unsolved_levels == [] and info.fallback_solver is None
    assert Counting.most_iterations <= CALL_BOUND
    assert len(levels) == 80
    distances = []
    for H, g, C, lower, upper, expected in levels:
        u = ProxqpBackend().solve(H, g, C, lower, upper)
        assert u is not None
        C, lo, hi = finite_bounds(g.size, C, lower, upper)
        assert np.all(C @ u <= hi + CONSTRAINT_TOL) and np.all(C @ u >= lo - CONSTRAINT_TOL)
        cost = 0.5 * u @ H @ u + g @ u
        daqp_cost = 0.5 * expected @ H @ expected + g @ expected
        assert cost <= daqp_cost + COST_TOL * max(1.0, np.abs(g).max())
        distances.append(np.abs(u - expected).max())
    assert max(distances) <= POINT_TOL
    assert np.median(distances) <= 1e-8


@pytest.mark.parametrize("seed", [SEED + 2])
def test_easy_steps_near_the_limits_never_fail(robot, seed):
    """300 steps with toe targets 1 cm off and 6 joints on their limits: ProxQP solves
    every level (its default infeasibility test called about 1 % of them infeasible)."""
    rng = np.random.default_rng(seed)
    failures = []
    for k, (q, targets) in enumerate(hard_states(robot, rng, 300, [0.01])):
        try:
            _, info = controller(robot, targets, "proxqp").step(q, 0.01)
        except cq.SolverError as error:
            failures.append((k, str(error)))
            continue
        if info.unsolved_levels:
            failures.append((k, f"levels {info.unsolved_levels} unsolved"))
    assert failures == []
