"""chester_qp: QP-based task-priority control of legged robots, built around Chester."""

from .errors import (
    ChesterError,
    ConstraintConflictError,
    InfeasibleStep,
    InvalidInputError,
    ScenarioError,
    SolverError,
    TaskDefinitionError,
    UnknownNameError,
)
from .robot import Chester, Robot

__version__ = "0.1.0"

__all__ = [
    "Chester",
    "ChesterError",
    "ConstraintConflictError",
    "InfeasibleStep",
    "InvalidInputError",
    "Robot",
    "ScenarioError",
    "SolverError",
    "TaskDefinitionError",
    "UnknownNameError",
]
