"""Sweeps on Dask: parsing, cells and tasks, LocalCluster runs, resume and a killed worker."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import pandas as pd
import pytest

from walkqp.studies import sweep_run
from walkqp.studies.sweep import SweepError, load_sweep, parse_budget, parse_sweep

HERE = Path(__file__).resolve().parent

SOLVERS = """
settings = ["high_accuracy"]
[[solver]]
backend = "walkqp"
variants = ["cold", "guess"]
[[solver]]
backend = "quadprog"
variants = ["cold"]
"""

SMALL = """
name = "small"
base = "nominal"
mode = "replay"
solvers = "solvers.toml"
budgets = ["none"]
repeat = 1
[set]
"run.windows" = 8
[axes]
"mpc.alpha" = [1.0, 10.0]
"mpc.beta" = [0.5, 2.0]
"""

#: Columns whose values depend on the machine's speed or the process that ran the task.
TIMING = {"time_median_s", "time_p95_s", "task_wall_s", "worker_pid"}


def write_sweep(tmp_path: Path, text: str = SMALL) -> Path:
    (tmp_path / "solvers.toml").write_text(SOLVERS)
    p = tmp_path / "small.toml"
    p.write_text(text)
    return p


def non_timing(df: pd.DataFrame) -> pd.DataFrame:
    cols = [c for c in df.columns if c not in TIMING]
    keys = ["mpc.alpha", "mpc.beta", "backend", "variant", "settings", "budget"]
    return df[cols].sort_values(keys).reset_index(drop=True)


# ------------------------------------------------------------------ parsing (no cluster)


def test_budgets_parse_and_refuse_malformed():
    assert parse_budget("none").text == "none"
    assert parse_budget("iterations:5").limit == 5
    assert math.isinf(parse_budget("iterations:inf").limit)
    assert parse_budget("time:0.002").limit == pytest.approx(0.002)
    for bad in ("iterations:0", "iterations:2.5", "time:0", "time:-1", "time:x", "fast", 3):
        with pytest.raises(SweepError, match="budget"):
            parse_budget(bad, "f.toml", "budgets[0]")


def test_ranges_cells_and_polar_keys(tmp_path):
    text = SMALL.replace(
        '[axes]\n"mpc.alpha" = [1.0, 10.0]\n"mpc.beta" = [0.5, 2.0]',
        '[axes]\n"pushes.0.window" = { start = 2, stop = 6, step = 2 }\n'
        '"pushes.0.velocity.angle_deg" = { start = 0, stop = 270, num = 4 }\n'
        '"pushes.0.velocity.norm" = [0.2]',
    )
    spec = load_sweep(write_sweep(tmp_path, text))
    cells = spec.cells()
    assert [a.values for a in spec.axes][:2] == [(2, 4, 6), (0.0, 90.0, 180.0, 270.0)]
    assert len(cells) == 3 * 4
    left = next(c for c in cells if dict(c.values)["pushes.0.velocity.angle_deg"] == 90.0)
    vx, vy = left.scenario.pushes[0].velocity
    assert vx == pytest.approx(0.0, abs=1e-12) and vy == pytest.approx(0.2)
    assert left.scenario.pushes[0].window == dict(left.values)["pushes.0.window"]
    quick = spec.quick()
    assert [len(a.values) for a in quick.axes] == [2, 2, 1]
    assert quick.axes[1].values == (0.0, 270.0)


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (("mpc.alpha", "mpc.alfa"), "mpc.alfa"),
        (('mode = "replay"', 'mode = "open-loop"'), "mode"),
        (('budgets = ["none"]', 'budgets = ["iterations:0"]'), "budgets[0]"),
        (("[set]", "colour = 3\n[set]"), "colour"),
        (('"run.windows" = 8', '"run.windows" = -8'), "run.windows"),
        (('"mpc.beta" = [0.5, 2.0]', '"mpc.preview" = [1.5, 1.51]'), "mpc.preview"),
        (('"mpc.beta" = [0.5, 2.0]', '"mpc.beta" = { start = 0, stop = 1 }'), "axes.mpc.beta"),
        (('solvers = "solvers.toml"', 'solvers = "nope"'), "solvers"),
    ],
)
def test_bad_sweep_files_name_the_key_and_exit_2(tmp_path, capsys, edit, key):
    path = write_sweep(tmp_path, SMALL.replace(*edit))
    with pytest.raises(SweepError) as exc:
        load_sweep(path)
    assert exc.value.key == key
    out = tmp_path / "out"
    assert sweep_run.main(str(path), workers=1, out=str(out), progress=False) == 2
    assert key in capsys.readouterr().err
    assert not out.exists()


def test_unsupported_budget_is_refused_before_anything_starts(tmp_path, capsys):
    path = write_sweep(
        tmp_path, SMALL.replace('budgets = ["none"]', 'budgets = ["none", "time:0.002"]')
    )
    spec = load_sweep(path)  # well-formed ...
    assert [b.text for b in spec.budgets] == ["none", "time:0.002"]
    assert len(spec.cells()) == 8  # budgets are an axis of the cells
    out = tmp_path / "out"
    assert sweep_run.main(str(path), workers=1, out=str(out), progress=False) == 2
    # ... but a replay sweep cannot apply them: budgets are the closed loop's
    assert "budgets apply to closed-loop sweeps" in capsys.readouterr().err
    assert not out.exists()


def test_a_closed_loop_sweep_applies_each_budget(tmp_path):
    """Budgets are an axis: one row per budget, and walkqp's applied ZMP stays inside."""
    text = SMALL.replace('mode = "replay"', 'mode = "closed-loop"').replace(
        'budgets = ["none"]', 'budgets = ["iterations:1", "none"]'
    )
    text = text.replace('"mpc.alpha" = [1.0, 10.0]\n"mpc.beta" = [0.5, 2.0]', '"mpc.beta" = [2.0]')
    spec = load_sweep(write_sweep(tmp_path, text))
    table, notes, failed = sweep_run.run_sweep(spec, tmp_path / "out", workers=1, progress=False)
    assert failed == 0, notes
    assert sorted(table["budget"].unique()) == ["iterations:1", "none"]
    assert len(table) == 2 * 3  # 2 budgets x (walkqp cold, guess; quadprog cold)
    wq = table[table["backend"] == "walkqp"]
    assert (wq["max_zmp_violation_m"] <= 1e-9).all()  # primal iterates are feasible (III-D)


def test_task_ids_are_stable_and_distinct(tmp_path):
    from walkqp.studies.sweep import make_tasks

    spec = load_sweep(write_sweep(tmp_path))
    a, _ = make_tasks(spec)
    b, _ = make_tasks(load_sweep(write_sweep(tmp_path)))
    assert [t.task_id for t in a] == [t.task_id for t in b]
    assert len({t.task_id for t in a}) == len(a) == 4 * 2  # 4 cells x 2 backend groups
    c, _ = make_tasks(spec.quick())  # a different sweep (repeat 1 anyway, same cells) ...
    other = parse_sweep(
        {**__import__("tomllib").loads(SMALL), "set": {"run.windows": 9}},
        str(tmp_path / "small.toml"),
    )
    d, _ = make_tasks(other)
    assert not {t.task_id for t in d} & {t.task_id for t in a}  # ... a changed cell is a new task


def test_builtin_sweeps_parse():
    sizes = {}
    for name in ("push-recovery", "gains", "horizon"):
        spec = load_sweep(name)
        sizes[name] = len(spec.cells())
        assert spec.quick().cells()
    assert sizes["gains"] >= 20 and sizes["horizon"] >= 12


# ------------------------------------------------------------------ on a real LocalCluster


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory):
    """The reference: the small sweep on one worker process."""
    tmp = tmp_path_factory.mktemp("one")
    spec = load_sweep(write_sweep(tmp))
    table, notes, failed = sweep_run.run_sweep(spec, tmp / "out", workers=1, progress=False)
    assert failed == 0, notes
    return spec, table


def test_one_row_per_cell_backend_variant_settings_budget(one_worker):
    spec, table = one_worker
    keys = ["mpc.alpha", "mpc.beta", "backend", "variant", "settings", "budget"]
    assert len(table) == 4 * 3  # 4 cells x (walkqp cold, guess; quadprog cold)
    assert not table.duplicated(keys).any()
    assert set(map(tuple, table[["mpc.alpha", "mpc.beta"]].drop_duplicates().to_numpy())) == {
        (1.0, 0.5),
        (1.0, 2.0),
        (10.0, 0.5),
        (10.0, 2.0),
    }
    assert (table["n_windows"] == 8).all()
    assert table["success_rate"].eq(1.0).all()
    assert table["host"].nunique() == 1 and table["env_id"].str.len().eq(12).all()
    # a hot start with the paper's guess changes the active set less often than a cold start
    w = table[table["backend"] == "walkqp"].groupby("variant")["active_set_changes_mean"].mean()
    assert w["guess"] < w["cold"]


def test_resumed_on_two_workers_equals_uninterrupted_on_one(tmp_path, one_worker):
    spec, ref = one_worker
    spec = load_sweep(write_sweep(tmp_path))
    out = tmp_path / "out"
    part, _, failed = sweep_run.run_sweep(spec, out, workers=2, progress=False, max_tasks=3)
    assert failed == 0 and part["task_id"].nunique() == 3  # interrupted after 3 of 8 tasks
    tdir = sweep_run.sweep_folder(out, spec, False) / "tasks"
    before = {p.name: p.stat().st_mtime_ns for p in tdir.glob("*.parquet")}
    full, _, failed = sweep_run.run_sweep(spec, out, workers=2, progress=False, resume=True)
    assert failed == 0
    after = {p.name: p.stat().st_mtime_ns for p in tdir.glob("*.parquet")}
    assert len(after) == 8 and all(after[k] == v for k, v in before.items())  # not rerun
    keys = ["mpc.alpha", "mpc.beta", "backend", "variant", "settings", "budget"]
    assert len(full) == 4 * 3 and not full.duplicated(keys).any()
    pd.testing.assert_frame_equal(non_timing(full), non_timing(ref))
    # the folder is one Parquet dataset
    assert len(pd.read_parquet(tdir)) == len(full)


def test_a_killed_worker_loses_no_cell(tmp_path, monkeypatch, one_worker):
    _, ref = one_worker
    marker = tmp_path / "killed"
    monkeypatch.setenv("WALKQP_TEST_SWEEP_KILL_MARKER", str(marker))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]))
    monkeypatch.syspath_prepend(str(HERE))
    import sweep_helpers

    spec = load_sweep(write_sweep(tmp_path))
    table, notes, failed = sweep_run.run_sweep(
        spec, tmp_path / "out", workers=2, progress=False, task_fn=sweep_helpers.kill_worker_once
    )
    assert marker.exists()  # a worker process did end mid-task
    assert failed == 0, notes
    pd.testing.assert_frame_equal(non_timing(table), non_timing(ref))
    assert sys.modules.get("sweep_helpers") is not None


def test_cli_sweep_writes_the_report(tmp_path):
    from walkqp.cli import main

    path = write_sweep(tmp_path, SMALL.replace('"mpc.beta" = [0.5, 2.0]', '"mpc.beta" = [2.0]'))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--workers", "2", "--out", str(out), "--no-progress"]) == 0
    folder = out / "sweep" / "small"
    report = (folder / "report.md").read_text()
    assert "same host" in report and "Gains" in report
    assert (folder / "gains.png").stat().st_size > 0
    rows = pd.read_csv(folder / "rows.csv")
    assert len(rows) == 2 * 3


# ------------------------------------------------------------------ report (synthetic rows)


def test_recovery_boundary_stops_at_the_first_fall():
    from walkqp.studies.sweep_report import recovery_boundary

    a, n = "pushes.0.velocity.angle_deg", "pushes.0.velocity.norm"
    rec = {0: [True, True, False, True], 90: [False, True, True, True], 180: [True] * 4}
    rows = [
        {a: ang, n: m, "backend": "walkqp", "variant": "guess", "recovered": ok}
        for ang, oks in rec.items()
        for m, ok in zip([0.4, 0.1, 0.3, 0.2], [oks[3], oks[0], oks[2], oks[1]], strict=True)
    ]
    b = recovery_boundary(pd.DataFrame(rows), a, n, ["backend", "variant"]).set_index(a)
    # 0 deg: 0.1 and 0.2 recovered, 0.3 fell: boundary 0.2 although 0.4 recovered again
    assert b.loc[0, "largest_recovered"] == 0.2 and b.loc[0, "max_recovered"] == 0.4
    assert b.loc[90, "largest_recovered"] == 0.0  # the smallest push already fell
    assert b.loc[180, "largest_recovered"] == 0.4


def test_report_draws_the_push_map_and_the_horizon_figure(tmp_path):
    from walkqp.studies.sweep_report import write_report

    rows = []
    for w in (124, 157):
        for ang in (0.0, 90.0, 180.0, 270.0):
            for m in (0.1, 0.3):
                for b, v in (("walkqp", "guess"), ("quadprog", "hot")):
                    rows.append(
                        {
                            "pushes.0.window": w,
                            "pushes.0.velocity.angle_deg": ang,
                            "pushes.0.velocity.norm": m,
                            "mpc.preview": 1.5,
                            "N": 75,
                            "backend": b,
                            "variant": v,
                            "settings": "high_accuracy",
                            "budget": "none",
                            "mode": "closed-loop",
                            "recovered": m < 0.2 or ang == 0.0,
                            "backend_failed": False,
                            "status": "complete",
                            "failure_reason": "",
                            "task_id": f"t{w}{ang}{m}{b}",
                            "env_id": "e",
                            "host": "h",
                            "cpu": "c",
                            "cores": 2,
                            "python": "3.11",
                            "numpy": "2",
                            "success_rate": 1.0,
                            "time_median_s": 1e-4,
                            "iterations_mean": 3.0,
                            "guess_hit_rate": 0.9,
                            "n_active_mean": 5.0,
                        }
                    )
    table = pd.DataFrame(rows)
    paths = write_report(tmp_path, table)
    names = {p.name for p in paths}
    assert {"push_recovery.png", "push_recovery.csv", "report.md", "rows.csv"} <= names
    assert {"horizon.png", "horizon.csv"} <= names  # mpc.preview is an axis column too
    bound = pd.read_csv(tmp_path / "push_recovery.csv")
    fwd = bound[bound["pushes.0.velocity.angle_deg"] == 0.0]["largest_recovered"]
    side = bound[bound["pushes.0.velocity.angle_deg"] == 90.0]["largest_recovered"]
    assert (fwd == 0.3).all() and (side == 0.1).all()
    assert "same host" in (tmp_path / "report.md").read_text()


def test_the_sweep_checker_names_what_is_missing(tmp_path):
    from walkqp.studies import sweep_report

    assert sweep_report.check(tmp_path / "none") == [f"{tmp_path / 'none'}: no such sweep folder"]
    folder = tmp_path / "s"
    folder.mkdir()
    (folder / "rows.csv").write_text("budget,backend\nnone,walkqp\n")
    problems = sweep_report.check(folder)
    assert any("rows.csv: missing column(s)" in p for p in problems)
    assert any("sweep.json" in p for p in problems)
    assert any("report.md: missing" in p for p in problems)
