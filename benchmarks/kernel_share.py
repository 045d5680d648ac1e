"""How much of a controller step is its compiled kernels, and how much the Python
between them.

A step calls a handful of numba kernels (frames, task rows, reduction, the solve,
the finish) and MuJoCo's ``mj_kinematics``, with Python in between: argument checks,
method calls, new arrays, the record. This measures, on the skate and on the real
robots of ``robots.py``, from one configuration reached after 100 steps of each one's
loop:

- **step**: ``Controller.step`` from that configuration;
- **kernels from Python**: the kernels that step called (captured with their
  arguments while it ran), called again one after the other from Python, plus
  ``mj_kinematics``: what the step would cost with no Python of its own;
- **kernels in one call**: the same kernels called back to back from one compiled
  function with the same arguments (MuJoCo's call left out): what a step fused into
  one kernel would cost, if it still took every array as an argument;
- **arguments alone**: that compiled function's cost with nothing in its body, the
  price of handing it every array (numba checks each array argument at every call);
- **kernels' own work**: kernels in one call less the arguments alone.

Every figure is the median, over ``--repeats`` rounds taken in turns, of the round's
fastest of ``--calls`` calls (the fastest is the one the machine's load touched least).
Before every call, each array the kernels were handed is put back as the step handed
it over (untimed): some kernels keep state in theirs (the cascade's stores and
working sets), and every replay does the step's own work.

    python benchmarks/kernel_share.py                 # skate, Go1, G1, arm
    python benchmarks/kernel_share.py --only skate arm
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import mujoco
import numba
import numpy as np
from numba.core.registry import CPUDispatcher

import chester_qp as cq

try:
    from ._common import default_output, machine_line, write_table
except ImportError:  # run as a script: python benchmarks/kernel_share.py
    from _common import default_output, machine_line, write_table

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))
import robots  # noqa: E402  (the robots' stacks and loops)

SCRIPT = "kernel_share"
WARM_STEPS = 100

Kernel = tuple[str, Callable[..., object], tuple[object, ...]]


def captured_kernels(step: Callable[[], object]) -> tuple[list[Kernel], Callable[[], None]]:
    """The kernels one call of ``step`` calls from Python, in order, with their
    arguments (every numba dispatcher a chester_qp module holds is wrapped for the
    call, then put back), and what puts every array they were handed back as it was
    when handed over: a kernel writes into some of them (its outputs, and state it
    keeps from call to call, as the cascade's stores and working sets), and a replay
    must start from the step's own inputs to do the step's work."""
    calls: list[Kernel] = []
    states: list[list[object]] = []
    wrapped = []
    for name, module in list(sys.modules.items()):
        if not name.startswith("chester_qp") or module is None:
            continue
        for attr, value in list(vars(module).items()):
            if isinstance(value, CPUDispatcher):

                def spy(*args, _kernel=value, _name=attr):
                    # The arrays as the kernel is handed them (it may write into them).
                    calls.append((_name, _kernel, args))
                    states.append([x.copy() if isinstance(x, np.ndarray) else x for x in args])
                    return _kernel(*args)

                wrapped.append((module, attr, value))
                setattr(module, attr, spy)
    try:
        step()
    finally:
        for module, attr, value in wrapped:
            setattr(module, attr, value)
    # An array handed to several kernels is put back as the first one was handed it.
    first: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for (_, _, args), state in zip(calls, states):
        for x, kept in zip(args, state):
            # A read-only array (a task's kept target) no kernel can write into.
            if isinstance(x, np.ndarray) and x.flags.writeable and id(x) not in first:
                first[id(x)] = (x, kept)

    def restore() -> None:
        for array, kept in first.values():
            np.copyto(array, kept)

    return calls, restore


def chained(kernels: list[Kernel]) -> tuple[Callable[..., object], Callable[..., object]]:
    """A compiled function calling every kernel with its arguments (one tuple per
    kernel), and one with the same arguments that does nothing."""
    names = [f"k{i}" for i in range(len(kernels))]
    body = "".join(f"    {n}(*args[{i}])\n" for i, n in enumerate(names))
    namespace = {n: kernel for n, (_, kernel, _) in zip(names, kernels)}
    exec(f"def chain(args):\n{body}", namespace)  # the kernels are known only here
    exec("def nothing(args):\n    return 0\n", namespace)
    return numba.njit(namespace["chain"]), numba.njit(namespace["nothing"])


def fastest(call: Callable[[], object], calls: int, reset: Callable[[], None]) -> float:
    """The fastest of ``calls`` calls, in µs, each after ``reset()`` (not timed)."""
    clock, best = time.perf_counter_ns, np.inf
    for _ in range(calls):
        reset()
        start = clock()
        call()
        best = min(best, clock() - start)
    return best / 1e3


def measure(controller: cq.Controller, q: np.ndarray, dt: float, repeats: int, calls: int):
    """Medians over ``repeats`` rounds of the figures of the module's docstring, and
    the names of the kernels a step calls."""
    kernels, restore = captured_kernels(lambda: controller.step(q, dt))
    args = tuple(a for _, _, a in kernels)
    chain, nothing = chained(kernels)
    chain(args)
    nothing(args)
    restore()
    model, data = controller.configuration.model, controller.configuration.data

    def from_python() -> None:
        mujoco.mj_kinematics(model, data)
        for _, kernel, a in kernels:
            kernel(*a)

    parts = {
        "step": lambda: controller.step(q, dt),
        "kernels from Python": from_python,
        "kernels in one call": lambda: chain(args),
        "arguments alone": lambda: nothing(args),
        "mj_kinematics": lambda: mujoco.mj_kinematics(model, data),
    }
    rounds: dict[str, list[float]] = {name: [] for name in parts}
    for _ in range(repeats):
        for name, call in parts.items():
            rounds[name].append(fastest(call, calls, restore))
    medians = {name: float(np.median(v)) for name, v in rounds.items()}
    arrays = sum(isinstance(x, np.ndarray) for a in args for x in a)
    return medians, [n for n, _, _ in kernels], arrays


def skate_case(mode: str) -> tuple[cq.Controller, np.ndarray, float]:
    """The skate's controller in ``mode`` and its configuration after the warm steps."""
    skate = cq.load_scenario("skate")
    controller, prescribed = skate.build_controller(mode=mode, solver="daqp")
    q = skate.q_start.copy()
    for k in range(1, WARM_STEPS + 1):
        if prescribed is not None:
            prescribed.set_values(skate.prescribed_values(k * skate.dt, q))
        skate.set_targets((k - 1) * skate.dt, k * skate.dt)
        q, _ = controller.step(q, skate.dt)
    return controller, q, skate.dt


def robot_case(name: str, model: str, mode: str) -> tuple[cq.Controller, np.ndarray, float]:
    """A robot of ``robots.py`` in ``mode`` and its configuration after the warm steps."""
    import _robots

    case = next(c for c in robots.CASES if c[0] == name)
    path = robots.SHARED / case[2] if model == "mjcf" else _robots.registry_model(case[1])
    robot = _robots.load_robot(path, case[3])
    q0, specs = case[4](robot)
    contender = robots.Chester(robot, specs, mode)
    plan = robots.goal_plan(specs, WARM_STEPS + 1)
    q = q0.copy()
    for k in range(WARM_STEPS):
        q = contender.step(q, plan[k])
    # One more step sets its targets, which stay set: every timed step is that one,
    # from the configuration before it.
    contender.step(q, plan[WARM_STEPS])
    return contender.ctrl, q, robots.DT


def cases(only: list[str] | None) -> list[tuple[str, str, Callable[[], tuple]]]:
    """``(name, mode, build)`` of every case to measure."""
    out: list[tuple[str, str, Callable[[], tuple]]] = []
    if only is None or "skate" in only:
        for mode in ("hqp", "weighted", "dls"):
            out.append(("skate", mode, lambda mode=mode: skate_case(mode)))
    for name, _, mjcf, _, _ in robots.CASES:
        if only is not None and name not in only:
            continue
        models = ["urdf"] + (["mjcf"] if (robots.SHARED / mjcf).exists() else [])
        for model in models:
            for mode in ("hqp", "weighted"):
                out.append((f"{name} {model.upper()}", mode,
                            lambda n=name, m=model, mode=mode: robot_case(n, m, mode)))  # fmt: skip
    return out


def main(argv: list[str] | None = None) -> list[list[object]]:
    """Measure every case and print (and write) the table; returns its rows."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", nargs="*", default=None, help="skate, Go1, G1, arm")
    parser.add_argument("--repeats", type=int, default=5, help="rounds, taken in turns")
    parser.add_argument("--calls", type=int, default=200, help="calls per round and figure")
    parser.add_argument("--output", help=f"table file; default {default_output(SCRIPT)}")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    rows: list[list[object]] = []
    for name, mode, build in cases(args.only):
        controller, q, dt = build()
        m, kernels, arrays = measure(controller, q, dt, args.repeats, args.calls)
        python = m["step"] - m["kernels from Python"]
        own = m["kernels in one call"] - m["arguments alone"]
        rows.append([
            name, mode, len(kernels), arrays, f"{m['step']:.1f}",
            f"{m['kernels from Python']:.1f}", f"{m['mj_kinematics']:.1f}",
            f"{m['kernels in one call']:.1f}", f"{m['arguments alone']:.1f}",
            f"{own:.1f}", f"{python:.1f} ({100 * python / m['step']:.0f} %)",
        ])  # fmt: skip
        print(f"{name} {mode}: {' '.join(kernels)}", flush=True)
    headers = [
        "robot", "mode", "kernels", "arrays", "step µs", "kernels from Python µs",
        "of which mj_kinematics µs", "kernels in one call µs", "arguments alone µs",
        "kernels' own work µs", "Python between them µs",
    ]  # fmt: skip
    notes = [
        f"median over {args.repeats} rounds (taken in turns) of the fastest of "
        f"{args.calls} calls, each from the configuration after {WARM_STEPS} steps of "
        "the case's loop, its targets set",
        "kernels: the compiled calls a step makes from Python; arrays: the arrays they are "
        "handed; kernels in one call leaves out mj_kinematics",
        "Python between them: step − kernels from Python (with mj_kinematics)",
        machine_line(),
    ]
    write_table(
        "A controller step: its kernels and the Python between them",
        headers,
        rows,
        args.output or default_output(SCRIPT),
        notes,
    )
    return rows


if __name__ == "__main__":
    main()
