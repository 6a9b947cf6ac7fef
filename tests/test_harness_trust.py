"""The harness trusts no backend's word and no command line (issue 14).

One test per case: an adapter that lies about its time, bad flags and files
refused before anything is written (exit 2), a write failure mid-run (exit 3,
the finished rows kept), and the help text.
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest

from walkqp.backends.contract import SolveOutcome
from walkqp.backends.harness import (
    FLAG_BELOW_HARNESS,
    claimed_time,
    limit_time,
    solve_repeats,
    time_flag,
    timed_solve,
)
from walkqp.cli import main

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def tiny_scenario(tmp_path: Path, windows: int = 3) -> Path:
    """The nominal scenario cut to ``windows`` recorded windows."""
    text = (ROOT / "scenarios" / "nominal.toml").read_text()
    text = text.replace('name = "nominal"', 'name = "tiny"').replace(
        "windows = 300", f"windows = {windows}"
    )
    p = tmp_path / "tiny.toml"
    p.write_text(text)
    return p


def solver_set(tmp_path: Path, body: str, name: str = "set.toml") -> Path:
    p = tmp_path / name
    p.write_text('settings = ["high_accuracy"]\n' + body)
    return p


QUADPROG = '[[solver]]\nbackend = "quadprog"\nvariants = ["cold"]\n'


def run_args(scen: Path, sset: Path, out: Path, *extra: str) -> list[str]:
    return [
        "--scenario",
        str(scen),
        "--solvers",
        str(sset),
        "--repeat",
        "1",
        "--no-progress",
        "--no-report",
        "--out",
        str(out),
        *extra,
    ]


def outcome(solve_s: float, wall_s: float, build_s: float | None = None) -> SolveOutcome:
    out = SolveOutcome.failure("failed", solve_s=solve_s, wall_s=wall_s)
    out.build_s = build_s
    return out


# ------------------------------------------------------------------ the harness clock


def test_the_flag_rule_separates_lies_from_honest_overhead():
    # an honest call: its own wall time covers the harness time less microseconds
    assert time_flag(claimed_time(outcome(40e-6, 52e-6)), 60e-6) == ""
    # a slow honest call: build (setup) outside solve_s but inside its wall time
    assert time_flag(claimed_time(outcome(1e-3, math.nan, build_s=20e-3)), 21.5e-3) == ""
    # below half the harness but only by microseconds: never flagged
    assert time_flag(claimed_time(outcome(10e-6, 10e-6)), 300e-6) == ""
    # the liar: 10 us claimed, 0.5 s measured
    assert time_flag(claimed_time(outcome(1e-5, 1e-5)), 0.5) == FLAG_BELOW_HARNESS
    # no finite time reported at all counts as claiming nothing
    assert claimed_time(outcome(math.nan, math.nan)) == 0.0
    assert time_flag(0.0, 5e-3) == FLAG_BELOW_HARNESS
    assert time_flag(0.0, math.nan) == ""


def test_limit_time_is_the_slower_clock():
    out = outcome(1e-5, 1e-5)
    out.harness_s = 0.3
    assert limit_time(out) == 0.3
    out.harness_s = math.nan
    assert limit_time(out) == 1e-5
    out.solve_s = 0.7
    out.harness_s = 0.2
    assert limit_time(out) == 0.7


class _Sleeper:
    """An in-process adapter that sleeps, claims 10 us and sets its own harness_s."""

    backend, variant, settings_profile = "sleeper", "cold", "default"

    def __init__(self, sleep: float, fail: bool = False) -> None:
        self.sleep, self.fail, self.calls = sleep, fail, 0

    def solve(self, qp, previous, previous_qp):
        import time

        self.calls += 1
        time.sleep(self.sleep)
        if self.fail:
            raise RuntimeError("boom")
        out = SolveOutcome.failure("optimal", solve_s=1e-5, wall_s=1e-5)
        out.x, out.found, out.harness_s = [0.0], True, 1e-9
        return out


def test_the_harness_clock_overwrites_the_adapter_and_drives_the_repeat_budget():
    liar = _Sleeper(0.02)
    out = timed_solve(liar, None, None, None)
    assert out.found and out.solve_s == 1e-5
    assert out.harness_s >= 0.02  # time.sleep sleeps at least that long: the lie is overwritten
    # the 10 ms repeat budget is spent by the harness clock: one repeat, not five
    outs = solve_repeats(liar, None, None, None, 5, 0.01)
    assert len(outs) == 1 and liar.calls == 2
    # with a budget the liar's own times would never exhaust, the harness clock still does
    # (each repeat costs at least 4 ms, so the 10 ms budget is spent after three at most)
    outs = solve_repeats(_Sleeper(0.004), None, None, None, 5, 0.01)
    assert 1 <= len(outs) <= 3
    crash = timed_solve(_Sleeper(0.0, fail=True), None, None, None)
    assert crash.status == "error" and "boom" in crash.reason and crash.harness_s > 0
    assert crash.solve_s == crash.harness_s


def test_a_lying_adapter_fails_the_time_limit_and_is_flagged(tmp_path, monkeypatch, capsys):
    """The issue's case: a correct answer after 0.3 s, reported as a 10 us solve."""
    monkeypatch.syspath_prepend(str(HERE))
    scen = tiny_scenario(tmp_path)
    sset = solver_set(
        tmp_path,
        QUADPROG
        + '[[solver]]\nbackend = "fake_liar"\ncallable = "fake_backends:lying"\nvariants = ["cold"]\n'
        + '[[solver]]\nbackend = "fake_slow"\ncallable = "fake_backends:slow"\nvariants = ["cold"]\n',
    )
    out = tmp_path / "res"
    code = main(run_args(scen, sset, out, "--time-limit", "0.2", "--windows", "0:2"))
    assert code == 1
    df = pd.read_csv(out / "tiny" / "windows.csv")
    df["time_flag"] = df["time_flag"].astype(object).fillna("")
    by = {b: g for b, g in df.groupby("backend")}
    liar, slow, honest = by["fake_liar"], by["fake_slow"], by["quadprog"]
    assert len(liar) == 2 and set(liar["status"]) == {"time_limit"} and not liar["success"].any()
    assert (liar["found"]).all() and (liar["objective_error"] < 1e-9).all()  # right answer, too late
    assert (liar["time_median_s"] == 1e-5).all() and (liar["harness_s"] >= 0.3).all()
    assert set(liar["time_flag"]) == {FLAG_BELOW_HARNESS}
    assert liar["reason"].str.contains("by the harness clock").all()
    # slow but honest: the same time-limit failure, no flag
    assert set(slow["status"]) == {"time_limit"} and set(slow["time_flag"]) == {""}
    # an honest backend is neither failed nor flagged, and the harness saw at least its solve
    assert honest["success"].all() and set(honest["time_flag"]) == {""}
    assert (honest["harness_s"] >= honest["time_median_s"]).all()
    summary = pd.read_csv(out / "tiny" / "summary.csv")
    assert "harness_median_s" in summary.columns
    q = summary[summary["backend"] == "quadprog"].iloc[0]
    assert q["harness_median_s"] >= q["time_median_s"]
    err = capsys.readouterr().err
    assert "fake_liar" in err and "far below the harness clock on 2 of 2 windows" in err
    assert "fake_slow (cold, high_accuracy): its own times" not in err
