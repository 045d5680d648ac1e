"""The points of a sweep: grids, distributions, seeds, and what is refused."""

import numpy as np
import pytest

import chester_qp as cq
from chester_qp.app.sweep import Choice, LogUniform, Space, Uniform
from chester_qp.app.sweep.space import sample_seed


def test_a_grid_is_the_product_of_its_lists_in_order():
    space = Space({"a.x": [1, 2, 3], "b.y": ["p", "q"]})
    points = [values for _, values in space.points()]
    assert len(space) == 6 == len(points)
    assert points[0] == {"a.x": 1, "b.y": "p"} and points[1] == {"a.x": 1, "b.y": "q"}
    assert points[-1] == {"a.x": 3, "b.y": "q"}
    assert {seed for seed, _ in space.points()} == {0}  # no draws: the sweep's seed


def test_draws_stay_in_their_bounds_and_are_reproducible_from_each_points_seed():
    spec = {
        "g.x": [1.0, 2.0],
        "u.x": Uniform(2.0, 3.0),
        "l.x": LogUniform(1e-6, 1e-2),
        "c.x": Choice(["hqp", "dls"]),
    }
    space = Space(spec, samples=50, seed=7)
    points = space.points()
    assert len(points) == 100
    u = np.array([v["u.x"] for _, v in points])
    lg = np.log10([v["l.x"] for _, v in points])
    assert np.all((u >= 2.0) & (u <= 3.0)) and np.ptp(u) > 0.5
    assert np.all((lg >= -6) & (lg <= -2)) and np.ptp(lg) > 2  # spread over the decades
    assert {v["c.x"] for _, v in points} == {"hqp", "dls"}
    assert len({seed for seed, _ in points}) == 100
    assert points == Space(spec, samples=50, seed=7).points()
    assert points != Space(spec, samples=50, seed=8).points()
    # A point's seed alone gives its draws.
    seed, values = points[37]
    assert seed == sample_seed(7, 37)
    rng = np.random.default_rng(seed)
    assert values["u.x"] == Uniform(2.0, 3.0).draw(rng)


def test_a_space_file_s_tables_stand_for_distributions():
    space = Space({"u.x": {"uniform": [0, 1]}, "c.x": {"choice": [1, 2]}}, samples=3)
    assert space.distributions == {"u.x": Uniform(0, 1), "c.x": Choice([1, 2])}


@pytest.mark.parametrize(
    ("spec", "samples", "names"),
    [
        ({"a.x": Uniform(3.0, 1.0)}, 2, ["a.x", "low < high"]),
        ({"a.x": LogUniform(0.0, 1.0)}, 2, ["a.x", "0 < low"]),
        ({"a.x": Uniform(0.0, float("inf"))}, 2, ["a.x", "finite"]),
        ({"a.x": Uniform("a", 1.0)}, 2, ["a.x", "number"]),
        ({"a.x": Choice([])}, 2, ["a.x", "at least one"]),
        ({"a.x": []}, None, ["a.x", "at least one"]),
        ({"a.x": 3.0}, None, ["a.x", "list of values"]),
        ({"a.x": {"normal": [0, 1]}}, 2, ["a.x", "uniform"]),
        ({"a.x": {"uniform": [0, 1, 2]}}, 2, ["a.x", "[low, high]"]),
        ({"a.x": Uniform(0.0, 1.0)}, None, ["a.x", "samples"]),
        ({"a.x": [1]}, 0, ["samples"]),
        ({"a..x": [1]}, None, ["a..x"]),
        ({}, None, ["space"]),
    ],
)
def test_bad_spaces_are_scenario_errors_naming_the_key(spec, samples, names):
    with pytest.raises(cq.ScenarioError) as error:
        Space(spec, samples=samples)
    for name in names:
        assert name in str(error.value)


def test_a_space_is_checked_on_one_robot_outside_the_tables_it_is_made_of(monkeypatch):
    """Keys outside [scenario] and [render] leave the robot as it is: their values are
    checked on the base scenario's robot; a key in those tables builds one per value,
    and a wrong value there is still refused, naming it."""
    from chester_qp.app.sweep.sweep import check_space, scenario_file

    path, base = scenario_file("skate")
    made = []
    init = cq.Robot.__init__

    def counted(self, *args, **kwargs):
        made.append(1)
        init(self, *args, **kwargs)

    monkeypatch.setattr(cq.Robot, "__init__", counted)
    check_space(path, base, Space({"tasks.*_toe.gain": [10.0, 20.0, 30.0]}))
    assert len(made) == 1  # the base scenario's, shared by the three loads
    with pytest.raises(cq.ScenarioError, match=r"space tasks.\*_toe.gain = -1"):
        check_space(path, base, Space({"tasks.*_toe.gain": [-1.0]}))
    made.clear()
    check_space(path, base, Space({"render.floor_height": [-0.2, -0.1]}))
    assert len(made) == 2  # one per value: the floor is part of the model
    with pytest.raises(cq.ScenarioError, match=r"space scenario.model = 'nothing.urdf'"):
        check_space(path, base, Space({"scenario.model": ["nothing.urdf"]}))


def _counted_loads(monkeypatch):
    """The overrides of every load of a ScenarioSource, and a count of the TOML files
    parsed, from now on."""
    from chester_qp.app.scenario import loader

    loads, parses = [], []
    load, parse = loader.ScenarioSource.load, loader.tomllib.loads

    def counted_load(self, robot=None, overrides=None):
        loads.append(dict(overrides or {}))
        return load(self, robot, overrides)

    def counted_parse(text):
        parses.append(1)
        return parse(text)

    monkeypatch.setattr(loader.ScenarioSource, "load", counted_load)
    monkeypatch.setattr(loader.tomllib, "loads", counted_parse)
    return loads, parses


def test_a_space_is_checked_in_loads_of_its_points_on_the_file_parsed_once(monkeypatch):
    """The keys outside the robot's tables are loaded together: load j takes each key's
    j-th value (its last for a shorter list), so a 3 × 2 × 1 grid is checked in 3
    loads (and the base's), each a point of the grid, on the file parsed once."""
    from chester_qp.app.sweep.sweep import check_space, scenario_file

    path, base = scenario_file("skate")
    loads, parses = _counted_loads(monkeypatch)
    toe, elbow, damping = "tasks.*_toe.gain", "tasks.elbow_down.gain", "controller.damping.0"
    check_space(path, base, Space({toe: [10.0, 20.0, 30.0], elbow: [1.0, 2.0], damping: [1e-4]}))
    assert len(parses) == 1
    assert loads == [
        {},  # the base scenario, whose robot the others share
        {toe: 10.0, elbow: 1.0, damping: 1e-4},
        {toe: 20.0, elbow: 2.0, damping: 1e-4},
        {toe: 30.0, elbow: 2.0, damping: 1e-4},
    ]


def test_a_refused_point_is_taken_apart_to_name_the_value_refused_alone(monkeypatch):
    from chester_qp.app.sweep.sweep import check_space, scenario_file

    path, base = scenario_file("skate")
    loads, _ = _counted_loads(monkeypatch)
    toe, elbow = "tasks.*_toe.gain", "tasks.elbow_down.gain"
    with pytest.raises(cq.ScenarioError, match=r"space tasks.\*_toe.gain = -1.0: .*gain"):
        check_space(path, base, Space({elbow: [1.0, 2.0], toe: [10.0, -1.0]}))
    # The base, both points, then the refused point's values alone, the elbow's first.
    assert loads[3:] == [{elbow: 2.0}, {toe: -1.0}]


def test_values_taken_alone_but_not_together_are_left_to_their_rollout():
    """mode = "dls" and a task cost are each taken by the skate, but the report's
    controller has no task costs: that point is no wrong value of the space, and its
    rollout's row holds the error (as any rollout that raises)."""
    from chester_qp.app.sweep.sweep import check_space, scenario_file

    path, base = scenario_file("skate")
    point = {"controller.mode": "dls", "tasks.front_right_toe.cost": 2.0}
    with pytest.raises(cq.ScenarioError, match="no task costs"):
        cq.load_scenario(path, overrides=point)
    check_space(path, base, Space({key: [value] for key, value in point.items()}))
