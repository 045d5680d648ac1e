"""Scenarios: a whole task stack, its constraints and its motion, from a TOML file.

:func:`load_scenario` reads a scenario file into a :class:`Scenario`;
:meth:`Scenario.run` runs it and returns a :class:`~chester_qp.Rollout`.

The parts, one job each:

- :mod:`.tables`: typed look-ups in the file's tables, with errors naming file and key;
- :mod:`.loader`: the file as a whole and its small tables;
- :mod:`.task_specs`, :mod:`.goals`, :mod:`.motions`, :mod:`.travel`: the tasks, their
  goals, the prescribed joint motions and the travel, each read from its tables;
- :mod:`.trajectories`: the goals' and motions' functions of time;
- :mod:`.scenario`: the loaded scenario, which builds controllers and runs;
- :mod:`.recorder`: a run's record, step by step.
"""

from .loader import list_scenarios, load_scenario
from .scenario import Scenario

__all__ = ["Scenario", "list_scenarios", "load_scenario"]
