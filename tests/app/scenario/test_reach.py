"""The ``reach`` scenario once the toes are out of reach: the body rises 10 cm past the
height at which the legs are straight. Both QP modes, with every installed backend, must
settle smoothly at the toes' least-squares best: no joint faster than 10 rad/s, no joint
reversing on 10 % of the last 2 s of steps."""

import numpy as np
import pytest

import chester_qp as cq

MAX_SPEED = 10.0  # rad/s, every joint, the whole run
MAX_TURNS = 0.10  # share of the last 2 s of steps on which any one joint reverses
AT_REST = 1e-6  # rad/s: below it a joint's rate is round-off, and its sign means nothing
RISE = 0.02  # m/s: the body's rate past the straight-leg height (reach.toml), at 5 s


def cases():
    for mode in ("hqp", "weighted"):
        for solver in cq.installed_solvers():
            # DAQP in the default run; the other backends are slow runs of 10 s each.
            marks = () if solver == "daqp" else (pytest.mark.slow,)
            yield pytest.param(mode, solver, marks=marks, id=f"{mode}-{solver}")


@pytest.fixture(scope="module")
def reach():
    return cq.load_scenario("reach")


@pytest.mark.parametrize(("mode", "solver"), list(cases()))
def test_reach_settles_out_of_reach_without_chatter(reach, mode, solver):
    rollout = reach.run(mode=mode, solver=solver, clearance=False)
    rates = rollout.qdot
    fastest = np.abs(rates).max(axis=0)
    assert fastest.max() <= MAX_SPEED, rollout.joint_names[int(fastest.argmax())]
    last = rates[rollout.t > rollout.t[-1] - 2.0 + 1e-9]
    moving = np.abs(last) > AT_REST
    turns = ((last[1:] * last[:-1] < 0) & moving[1:] & moving[:-1]).sum(axis=0)
    worst = int(turns.argmax())
    assert turns[worst] < MAX_TURNS * (last.shape[0] - 1), rollout.joint_names[worst]
    # The least-squares best: every leg straight toward its toe's goal, which is then
    # about as far off as the body has risen past the straight-leg height (10 cm at
    # 10 s). A right toe, its shoulder free, gets up to 2.4 mm closer than that; 3 mm
    # either way is allowed.
    rise = RISE * (rollout.t[-1] - 5.0)
    for name in rollout.condition:
        miss = rollout.task_error[name][-1]
        assert miss == pytest.approx(rise, abs=3e-3), name
