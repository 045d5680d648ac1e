"""Backends by name: the installed ones, an unknown name, and which class serves a name."""

import pytest

import chester_qp as cq
from chester_qp.solvers import (
    DaqpBackend,
    OsqpBackend,
    ProxqpBackend,
    QPBackend,
    QpsolversBackend,
    installed_solvers,
    make_backend,
)

SOLVERS = installed_solvers()
OTHERS = [s for s in SOLVERS if s != "daqp"]
# Called directly, keeping a workspace between calls; the others go through qpsolvers.
NATIVE = {"daqp": DaqpBackend, "osqp": OsqpBackend, "proxqp": ProxqpBackend}


def test_daqp_is_installed_and_listed():
    assert "daqp" in SOLVERS
    assert SOLVERS == sorted(SOLVERS)
    assert isinstance(make_backend("daqp"), DaqpBackend)


def test_unknown_solver_lists_the_installed_ones():
    with pytest.raises(cq.UnknownNameError) as info:
        make_backend("gurobi_free")
    message = str(info.value)
    assert "'gurobi_free'" in message
    assert ", ".join(SOLVERS) in message


@pytest.mark.parametrize("name", OTHERS)
def test_other_backends_are_native_or_go_through_qpsolvers(name):
    backend = make_backend(name)
    assert isinstance(backend, NATIVE.get(name, QpsolversBackend)) and backend.name == name


def test_a_backend_instance_is_returned_as_it_is():
    class Own(QPBackend):
        name = "own"

    own = Own()
    assert make_backend(own) is own
