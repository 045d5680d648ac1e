"""The benchmark scripts run with tiny settings and print their tables.

These tests check that the scripts work (tables with the expected columns, finite
times for the peers), not how fast anything is: there are no timing assertions.
"""

from __future__ import annotations

import importlib
import math
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _module(name: str):
    """``benchmarks.<name>``, imported from the repository."""
    if not (ROOT / "benchmarks" / f"{name}.py").is_file():
        pytest.skip(f"benchmarks/{name}.py is not in this checkout")
    return importlib.import_module(f"benchmarks.{name}")


def _tables(text: str) -> list[list[list[str]]]:
    """Every markdown table in ``text``, as rows of cells (rule lines dropped)."""
    tables: list[list[list[str]]] = []
    current: list[list[str]] = []
    for line in text.splitlines():
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if not all(set(c) <= set("-:") for c in cells):
                current.append(cells)
        elif current:
            tables.append(current)
            current = []
    if current:
        tables.append(current)
    return tables


def test_step_time_prints_every_contender_and_finite_peer_times(tmp_path, capsys):
    step_time = _module("step_time")
    output = tmp_path / "step_time.md"
    measured = step_time.main(
        ["--steps", "20", "--repeats", "1", "--warmup", "2", "--check-steps", "4"]
        + ["--solvers", "daqp", "quadprog", "--output", str(output)]
    )
    out = capsys.readouterr().out
    header, *rows = _tables(out)[0]
    assert header == step_time.HEADERS
    names = [row[0] for row in rows]
    for name in ("hqp + daqp", "hqp + quadprog", "weighted + daqp", "dls"):
        assert name in names
    for name in ("hqp + daqp, skate_clearance", "weighted + daqp, skate_clearance"):
        assert name in names  # the skate with collision avoidance, beside the plain one
    assert any("≤ 1.5 × hqp + daqp" in line for line in out.splitlines())
    for peer in ("mink + daqp", "pink + daqp"):
        assert peer in names
        stats = measured[peer].full_stats
        assert stats.n == 20
        assert math.isfinite(stats.median) and stats.median > 0
        assert math.isfinite(stats.p10) and math.isfinite(stats.p90)
        row = rows[names.index(peer)]
        assert math.isfinite(float(row[1])) and math.isfinite(float(row[5]))
    assert "goal hqp + daqp" in out and "goal dls" in out
    assert "Equivalence" in out
    assert output.read_text(encoding="utf-8").startswith("## Controller time per step")


def test_step_time_equivalence_check_agrees_with_mink_on_chester_tasks():
    step_time = _module("step_time")
    common = _module("_common")
    replay = common.SkateReplay.record(30)
    _, diff = step_time.equivalence(replay, samples=5)
    # mink solving chester_qp's own point tasks is the weighted problem term for term
    # (a weight or damping that differs shows at 1e-5 and above).
    assert diff["mink + cq.PointTask"] < 1e-7
    assert math.isfinite(diff["mink"]) and math.isfinite(diff["pink"])


def test_step_time_profile_prints_both_rankings(tmp_path, capsys):
    step_time = _module("step_time")
    step_time.main(["--profile", "20", "--output", str(tmp_path / "profile.txt")])
    out = capsys.readouterr().out
    assert "by cumulative time" in out and "by total (own) time" in out
    assert "step" in out


def test_scaling_prints_a_cell_per_task_count_and_level(tmp_path, capsys):
    scaling = _module("scaling")
    cells = scaling.main(
        ["--steps", "3", "--repeats", "1", "--warmup", "1", "--output", str(tmp_path / "s.md")]
    )
    tables = _tables(capsys.readouterr().out)
    assert len(tables) == 2  # hqp, weighted
    for header, *rows in tables:
        assert header == ["point tasks (rows)", "1 level", "2 levels", "3 levels", "4 levels"]
        assert len(rows) == len(scaling.FRAMES)
        assert rows[0][2] == "–"  # one task cannot fill two levels
        assert rows[-1][4] not in ("–", "failed")
    assert all(c.failure is None for c in cells.values())


def test_long_run_checks_constraints_and_memory(tmp_path, capsys):
    long_run = _module("long_run")
    result = long_run.main(
        ["--steps", "40", "--every", "20", "--output", str(tmp_path / "long.md")]
    )
    out = capsys.readouterr().out
    header, *rows = _tables(out)[-1]
    assert header == long_run.HEADERS
    assert [row[0] for row in rows] == ["20", "40"]
    assert out.rstrip().splitlines()[-1].startswith("VERDICT")
    assert result.failure is None
    assert result.checkpoints[-1].coupling_error < 1e-9
    assert math.isfinite(result.checkpoints[-1].traced)


def test_sweep_benchmark_prints_its_measures_and_draws_the_grids_figures(tmp_path, capsys):
    sweep = _module("sweep")
    out = tmp_path / "grid"
    rows = sweep.main(
        ["--grid", "4", "--duration", "0.2", "--repeats", "1", "--skip", "scaling",
         "--out", str(out), "--output", str(tmp_path / "sweep.md")]
    )  # fmt: skip
    header, *printed = _tables(capsys.readouterr().out)[0]
    assert header == sweep.HEADERS
    measures = [row[0] for row in printed]
    assert any(m.startswith("hqp: ") and "rollouts" in m for m in measures)
    assert any(m.startswith("Scenario.run / controller step, dls") for m in measures)
    assert any(m.startswith("1000 rollouts at that rate") for m in measures)
    assert len(rows) == len(printed)
    lines = sweep.main(["--out", str(out), "--figures", str(tmp_path / "figures")])
    assert lines == []
    for name in ("heatmap_hqp.png", "heatmap_dls.png", "pareto_condition.png"):
        assert (tmp_path / "figures" / name).stat().st_size > 1000


def test_sweep_benchmark_measures_the_machines_own_speed_up():
    speedup = _module("sweep")._machine_speedup(loops=2, size=200_000)
    assert math.isfinite(speedup) and speedup > 0.0


def test_interleaved_takes_turns_and_gives_each_revision_its_ratio(capsys):
    interleaved = _module("interleaved")
    medians = interleaved.measure([ROOT, ROOT], "dls", turns=2, steps=20)
    assert medians.shape == (2, 2) and (medians > 0).all()
    header, first, second = _tables(interleaved.table(["a", "b"], medians, "dls"))[0]
    assert header[0] == "revision" and first[0] == "a" and second[0] == "b"
    assert first[3] == "1.00"  # the first revision against itself
    assert math.isfinite(float(second[3]))


def test_interleaved_robots_prints_every_contender_and_mink(capsys):
    from chester_qp.model.resources import registry_robots

    if registry_robots() is None:
        pytest.skip("the arm's URDF comes from example-robot-data, which is not installed")
    interleaved = _module("interleaved_robots")
    medians = interleaved.main(
        ["arm", "urdf", "weighted", str(ROOT), "--turns", "2", "--steps", "5"]
    )
    header, *rows = _tables(capsys.readouterr().out)[0]
    assert header[0] == "arm urdf" and "× mink" in header
    assert [row[0] for row in rows] == [f"{ROOT.name} weighted", "mink + daqp"]
    assert medians.shape == (2, 2) and all(math.isfinite(v) and v > 0 for v in medians.ravel())
