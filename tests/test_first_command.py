"""The first command a user types (issue 23): its defaults, why each failed row failed,
its exit codes and a terminal without library warnings."""

from __future__ import annotations

import errno
import json
import math
import os
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_runner import PINNED, bench_args, tiny_scenario

from walkqp.bench import runner
from walkqp.bench.defaults import (
    GIVE_UP_AFTER,
    NO_LIMIT,
    REPEAT_BUDGET_S,
    default_jobs,
    scenario_time_limit,
)
from walkqp.bench.files import read_csv
from walkqp.bench.metrics import TOLERANCES, SolutionMetrics
from walkqp.bench.reasons import RULES, explain, failure_notes
from walkqp.bench.rows import COLUMNS, summarize
from walkqp.cli import (
    EXIT_BAD_INPUT,
    EXIT_FAILURES,
    EXIT_OK,
    EXIT_UNTRUSTED_CLOCK,
    EXIT_WRITE_FAILED,
    exit_code,
    main,
)
from walkqp.mpc.scenario import load_scenario

HERE = Path(__file__).resolve().parent
HIGH = TOLERANCES["high_accuracy"]


# ------------------------------------------------------------------ the plain command's defaults


def _capture_configs(monkeypatch) -> list:
    """Replace the scenario runner by one that records the config it is handed."""
    seen = []

    def fake_run(sc, sset, cfg, out, notes=None, on_reference=None):
        seen.append((sc.name, cfg))
        (out / sc.name).mkdir(parents=True, exist_ok=True)
        df = pd.DataFrame(columns=COLUMNS)
        return df, summarize(df), []

    monkeypatch.setattr(runner, "run_scenario", fake_run)
    return seen


def test_the_plain_command_runs_as_make_bench_does(tmp_path, monkeypatch):
    seen = _capture_configs(monkeypatch)
    out = tmp_path / "res"
    args = ["--scenario", "nominal", "--scenario", "fast", "--out", str(out), "--no-progress"]
    assert main([*args, "--no-report"]) == EXIT_OK
    cfg = dict(seen)
    # the control period: 20 ms for the constant scheme, 5 ms for fast sampling (III-E.1)
    assert cfg["nominal"].time_limit == 0.02 and cfg["fast"].time_limit == 0.005
    for c in cfg.values():
        assert c.give_up_after == GIVE_UP_AFTER == 30
        assert c.repeat_budget_s == REPEAT_BUDGET_S == 0.002
        assert c.jobs == default_jobs() == len(os.sched_getaffinity(0))
    env = json.loads((out / "environment.json").read_text())
    assert env["time_limit"] == {"nominal": 0.02, "fast": 0.005}
    assert env["repeat_budget_s"] == 0.002 and env["jobs"] == default_jobs()
    run = json.loads((out / "fast" / "run_time.json").read_text())
    assert run["time_limit_s"] == 0.005 and run["give_up_after"] == 30


def test_each_default_can_be_set_and_switched_off(tmp_path, monkeypatch):
    seen = _capture_configs(monkeypatch)
    out = tmp_path / "res"
    base = ["--scenario", "nominal", "--out", str(out), "--no-progress", "--no-report"]
    off = ["--time-limit", "none", "--give-up-after", "0", "--repeat-budget", "none"]
    assert main([*base, *off, "--jobs", "1"]) == EXIT_OK
    (_, cfg) = seen[-1]
    assert cfg.time_limit == NO_LIMIT and cfg.give_up_after == 0
    assert cfg.repeat_budget_s == NO_LIMIT and cfg.jobs == 1
    env = json.loads((out / "environment.json").read_text())
    assert env["time_limit"] is None and env["repeat_budget_s"] is None  # JSON, not Infinity
    assert main([*base, "--time-limit", "0.1", "--give-up-after", "5", "--jobs", "3"]) == 0
    (_, cfg) = seen[-1]
    assert (cfg.time_limit, cfg.give_up_after, cfg.jobs) == (0.1, 5, 3)


def test_the_time_limit_is_the_scenarios_control_period():
    for name, period in (("nominal", 0.02), ("variable", 0.02), ("fast", 0.005)):
        sc = load_scenario(name)
        assert scenario_time_limit(None, sc) == period == sc.sampling.control_dt
        assert scenario_time_limit(0.5, sc) == 0.5


def test_help_shows_the_defaults(capsys):
    assert main(["run", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "default: the scenario's control period, 0.02 s" in text
    assert "0.005 s for fast sampling; 'none': no limit" in text
    assert f"(default {GIVE_UP_AFTER}; 0: never)" in text
    assert f"(default {REPEAT_BUDGET_S:g}; 'none': every repeat)" in text
    assert f"default: one per available core, here {default_jobs()}" in text
    assert "--strict" in text


# ------------------------------------------------------------------ why a row failed


def metrics(**kw) -> SolutionMetrics:
    """Metrics of a found solution that passes every high_accuracy check, changed by ``kw``."""
    base = dict(
        objective=1.0, objective_error=0.0, primal_residual=0.0, dual_residual=1e-12,
        duality_gap=1e-12, zmp_violation_m=0.0, success=False, success_rule="kkt", found=True,
    )  # fmt: skip
    return SolutionMetrics(**{**base, **kw})


CASES = [
    # (status, found, metrics, keywords, expected rule, expected text)
    ("error", False, None, {"backend_reason": "RuntimeError: boom"}, "crash",
     "crash (error): RuntimeError: boom"),
    ("crash", False, None, {"backend_reason": "worker died (signal 11)"}, "crash",
     "crash (crash): worker died (signal 11)"),
    ("skipped", False, None, {"backend_reason": "not solved: over ..."}, "given up",
     "given up: not solved: over ..."),
    ("timeout", False, None, {"backend_reason": "MaxTime"}, "time limit",
     "time limit (timeout): MaxTime; no answer, residuals not computable"),
    ("optimal", True, metrics(), {"over_limit": "solved in 0.031 s, over the 0.02 s time limit"},
     "time limit", "solved in 0.031 s, over the 0.02 s time limit"),
    ("optimal", True, metrics(duality_gap=2e-6),
     {"over_limit": "solved in 0.5 s, by the harness clock", "by_harness": True},
     "harness clock",
     "solved in 0.5 s, by the harness clock; duality gap 2e-06 > 1e-09 (high_accuracy)"),
    ("infeasible", False, None, {}, "no answer",
     "no answer (infeasible); no solution returned, residuals not computable"),
    ("failed", False, metrics(found=False, primal_residual=math.inf),
     {"late": "stopped after 0.0515 s, over the 0.02 s time limit", "backend_reason": "kTimeLimit"},
     "time limit", "stopped after 0.0515 s, over the 0.02 s time limit: no answer (failed): "
     "kTimeLimit; the backend did not accept its last iterate, residuals not computed"),
    ("iteration_limit", False, metrics(found=False, primal_residual=math.inf), {}, "no answer",
     "no answer (iteration_limit); the backend did not accept its last iterate, residuals not computed"),
    ("optimal", True, metrics(primal_residual=3e-6, zmp_violation_m=3e-6), {}, "ZMP violation",
     "ZMP violation 3e-06 m > 1e-09 m (high_accuracy)"),
    ("optimal", True, metrics(primal_residual=4e-7), {}, "primal residual",
     "primal residual 4e-07 > 1e-09 (high_accuracy)"),
    ("optimal", True, metrics(dual_residual=5e-8), {}, "dual residual",
     "dual residual 5e-08 > 1e-09 (high_accuracy)"),
    ("optimal", True, metrics(duality_gap=1.3e-6), {}, "duality gap",
     "duality gap 1.3e-06 > 1e-09 (high_accuracy)"),
    ("optimal", True,
     metrics(dual_residual=math.nan, duality_gap=math.nan, objective_error=2e-5,
             success_rule="primal+objective"), {}, "objective error",
     "objective error 2e-05 > 1e-09 (high_accuracy) against the reference (dual residual and "
     "duality gap not computable: the backend returned no multipliers)"),
]  # fmt: skip


@pytest.mark.parametrize(("status", "found", "m", "kw", "rule", "text"), CASES, ids=[c[4] + " " + c[0] for c in CASES])  # fmt: skip
def test_a_row_failing_each_rule_gets_its_reason(status, found, m, kw, rule, text):
    assert rule in RULES
    assert explain(status, found, m, HIGH, "high_accuracy", **kw) == (rule, text)


def test_every_failed_check_is_listed_the_first_names_the_rule():
    m = metrics(primal_residual=2e-6, zmp_violation_m=1e-6, duality_gap=1e-3)
    rule, text = explain("optimal", True, m, HIGH, "high_accuracy")
    assert rule == "ZMP violation"
    assert text == (
        "ZMP violation 1e-06 m > 1e-09 m (high_accuracy), primal residual 2e-06; "
        "duality gap 0.001 > 1e-09 (high_accuracy)"
    )
    # the default profile's tolerance of 1 lets both pass: nothing to explain
    assert explain("optimal", True, m, TOLERANCES["default"], "default") == ("", "")


SLOPPY = (
    '[[solver]]\nbackend = "quadprog"\nvariants = ["cold"]\n'
    '[[solver]]\nbackend = "fake_zmp"\ncallable = "fake_backends:sloppy"\nvariants = ["cold"]\n'
    'settings = { fault = "zmp" }\n'
    '[[solver]]\nbackend = "fake_objective"\ncallable = "fake_backends:sloppy"\nvariants = ["cold"]\n'
    'settings = { fault = "objective" }\n'
    '[[solver]]\nbackend = "fake_raise"\ncallable = "fake_backends:raising"\nvariants = ["cold"]\n'
)


def sloppy_run(tmp_path, monkeypatch, *extra: str) -> tuple[int, Path]:
    monkeypatch.syspath_prepend(str(HERE))
    sset = tmp_path / "sloppy.toml"
    sset.write_text('settings = ["high_accuracy"]\n' + SLOPPY)
    out = tmp_path / "res"
    scen = tiny_scenario(tmp_path, base="nominal", windows=2, push=1)
    return main(bench_args(scen, sset, "--out", str(out), *extra)), out


def test_failed_rows_of_a_run_say_why_and_the_notes_count_them_by_rule(
    tmp_path, monkeypatch, capsys
):
    code, out = sloppy_run(tmp_path, monkeypatch)
    assert code == EXIT_OK  # failed rows are results
    df = read_csv(out / "tiny" / "windows.csv")
    assert list(df.columns) == COLUMNS
    bad = df[~df["success"]]
    assert set(bad["backend"]) == {"fake_zmp", "fake_objective", "fake_raise"}
    assert bad["reason"].notna().all() and (bad["failed_rule"].isin(RULES)).all()
    by = {b: g for b, g in bad.groupby("backend")}
    assert set(by["fake_zmp"]["failed_rule"]) == {"ZMP violation"}
    zmp = r"ZMP violation \S+ m > 1e-09 m \(high_accuracy\)"
    assert by["fake_zmp"]["reason"].str.match(zmp).all()
    assert (by["fake_zmp"]["zmp_violation_m"] >= 1e-6 * (1 - 1e-6)).all()
    assert set(by["fake_objective"]["failed_rule"]) == {"objective error"}
    assert by["fake_objective"]["reason"].str.contains("no multipliers").all()
    assert set(by["fake_raise"]["failed_rule"]) == {"crash"}
    ok = df[df["success"]]
    assert len(ok) == 2 and ok["failed_rule"].isna().all()  # an empty cell: no rule
    err = capsys.readouterr().err
    assert "note: tiny: crash on 2 rows: fake_raise (cold, high_accuracy) 2 of 2" in err
    assert "note: tiny: ZMP violation on 2 rows: fake_zmp (cold, high_accuracy) 2 of 2" in err
    assert "note: tiny: objective error on 2 rows: fake_objective" in err
    assert "failed on" not in err  # one note per rule, not one per combination
    # the same grouping from the table alone, in RULES order
    notes = failure_notes(df, "tiny")
    assert [n.split(" on ")[0] for n in notes] == [
        "tiny: crash", "tiny: ZMP violation", "tiny: objective error"
    ]  # fmt: skip


def test_strict_makes_failed_rows_exit_1(tmp_path, monkeypatch):
    code, _ = sloppy_run(tmp_path, monkeypatch, "--strict")
    assert code == EXIT_FAILURES


def test_a_write_failure_is_3_even_with_strict_failures(tmp_path, monkeypatch, capsys):
    real_to_csv = pd.DataFrame.to_csv

    def full_disk(self, path=None, *args, **kwargs):
        if path is not None and Path(path).name.startswith(".summary.csv."):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_to_csv(self, path, *args, **kwargs)

    monkeypatch.setattr(pd.DataFrame, "to_csv", full_disk)
    code, out = sloppy_run(tmp_path, monkeypatch, "--strict")
    assert code == EXIT_WRITE_FAILED
    assert f"cannot write {out / 'tiny' / 'summary.csv'}" in capsys.readouterr().err


def test_bad_input_is_2(tmp_path, capsys):
    out = tmp_path / "res"
    assert main(["--scenario", "nominal", "--time-limit", "soon", "--out", str(out)]) == 2
    assert "--time-limit: expected a number of seconds or 'none'" in capsys.readouterr().err
    assert main(["--scenario", "nominal", "--give-up-after", "-2", "--out", str(out)]) == 2
    assert EXIT_BAD_INPUT == 2 and not out.exists()


def test_the_exit_code_rule():
    assert exit_code(failed=False, untrusted=False, strict=False) == EXIT_OK
    assert exit_code(failed=True, untrusted=False, strict=False) == EXIT_OK
    assert exit_code(failed=True, untrusted=False, strict=True) == EXIT_FAILURES
    assert exit_code(failed=False, untrusted=False, strict=True) == EXIT_OK
    # a run whose timings cannot be trusted says so whatever else happened
    assert exit_code(failed=True, untrusted=True, strict=True) == EXIT_UNTRUSTED_CLOCK == 4
    assert exit_code(failed=False, untrusted=True, strict=False) == EXIT_UNTRUSTED_CLOCK


def test_studies_follow_the_run_their_failures_exit_0_unless_strict(monkeypatch, tmp_path):
    import walkqp.studies.scaling as scaling

    monkeypatch.setattr(scaling, "main_scale", lambda *a, **k: 1)
    args = ["scale", "--solvers", "quick", "--n", "16", "--out", str(tmp_path / "s")]
    assert main(args) == EXIT_OK
    assert main([*args, "--strict"]) == EXIT_FAILURES


# ------------------------------------------------------------------ a clean terminal


def test_a_long_table_with_a_late_reason_reads_without_dtype_warning(tmp_path):
    """The issue's ``DtypeWarning: Columns (23: reason) have mixed types``: a reason column
    empty over pandas' first low-memory chunk, text after it."""
    n = 300_000
    reasons = [""] * (n - 1000) + ["duality gap 1.3e-06 > 1e-09 (high_accuracy)"] * 1000
    path = tmp_path / "windows.csv"
    pd.DataFrame({"window": np.arange(n), "reason": reasons}).to_csv(path, index=False)
    with pytest.warns(pd.errors.DtypeWarning):  # the test can fail: pandas' guess warns here
        pd.read_csv(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        table = read_csv(path)
    assert table["reason"].iloc[-1].startswith("duality gap") and table["reason"].isna().iloc[0]


def test_a_quick_run_prints_no_warning_and_dashes_for_missing_numbers(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.syspath_prepend(str(HERE))
    sset = tmp_path / "s.toml"
    sset.write_text(
        'settings = ["high_accuracy"]\n'
        '[[solver]]\nbackend = "walkqp"\nvariants = ["guess"]\n'
        '[[solver]]\nbackend = "quadprog"\nvariants = ["cold"]\n'
        '[[solver]]\nbackend = "fake_raise"\ncallable = "fake_backends:raising"\nvariants = ["cold"]\n'
    )
    scen = tiny_scenario(tmp_path, base="nominal", windows=3, push=1)
    out = tmp_path / "res"
    args = ["--scenario", str(scen), "--solvers", str(sset), "--out", str(out)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any library warning fails the test
        code = main([*args, "--repeat", "1", "--no-progress", *PINNED])
    assert code == EXIT_OK
    text = capsys.readouterr().out
    assert "nan" not in text
    row = next(line for line in text.splitlines() if "fake_raise" in line)
    assert row.split()[-3:] == ["-", "-", "-"]  # median, p95, x fastest
    last = text.strip().splitlines()
    assert last[-1].endswith(f"report: {out / 'README.md'}") and (out / "README.md").is_file()
    head = text[text.index("headline") :]
    assert "high_accuracy: fastest walkqp/guess" in head and "quadprog/cold" in head
    assert "walkqp/guess / quadprog/cold = " in head


def test_the_results_checker_refuses_a_failed_row_without_reason(tmp_path):
    from walkqp.report.verify import check_reasons

    path = tmp_path / "windows.csv"
    rows = {"window": [0, 1, 2], "backend": ["a", "b", "b"], "success": [True, False, False]}
    pd.DataFrame({**rows, "reason": ["", "duality gap 2e-06 > 1e-09 (high_accuracy)", ""]}).to_csv(
        path, index=False
    )
    assert check_reasons(path, "s/windows.csv") == [
        "s/windows.csv: 1 failed row(s) without a reason, first b window 2"
    ]
    pd.DataFrame({**rows, "reason": ["", "x", "y"]}).to_csv(path, index=False)
    assert check_reasons(path, "s/windows.csv") == []


def test_an_optimal_status_without_a_solution_says_so():
    from walkqp.backends.contract import SolveOutcome, sanitize_outcome

    out = SolveOutcome.failure("optimal")
    out = sanitize_outcome(out)
    assert out.status == "failed" and out.reason == "status optimal without a found solution"
    rule, text = explain(out.status, False, None, HIGH, "high_accuracy", backend_reason=out.reason)
    assert rule == "no answer" and "status optimal without a found solution" in text
