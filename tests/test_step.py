"""The control step: window rebuild, build timing, timed rounds, and ratios with their spread."""

from __future__ import annotations

import os

import numpy as np
import pandas as pd
import pytest
from test_runner import bench_args, tiny_scenario

from walkqp.bench.buildtime import build_path, time_builds
from walkqp.bench.replay import _pinned_parent, round_order
from walkqp.cli import main
from walkqp.report.spread import fastest, ratio


@pytest.mark.parametrize("name", ["nominal", "variable", "fast", "perturbed"])
def test_rebuild_gives_back_every_window_exactly(rollouts, name):
    ro = rollouts(name)
    for w in ro.windows:
        q = ro.builder.rebuild(w.qp)
        for a in ("P", "q", "G", "h"):
            assert np.array_equal(getattr(q, a), getattr(w.qp, a)), (name, w.qp.index, a)
        assert (q.A is None) == (w.qp.A is None)
        if q.A is not None:
            assert np.array_equal(q.A, w.qp.A) and np.array_equal(q.b, w.qp.b)
        assert np.array_equal(q.layout.row_sample, w.qp.layout.row_sample)


def test_time_builds_times_each_asked_window(rollouts):
    ro = rollouts("variable")
    t = time_builds(ro, [0, 5, 7, 10_000], repeats=2)
    assert set(t) == {"dense", "structured"}
    for path in t.values():
        assert sorted(path) == [0, 5, 7]  # a window the rollout does not have is not timed
        assert all(np.isfinite(v) and v > 0 for v in path.values())
    assert build_path("walkqp") == "structured" and build_path("quadprog") == "dense"
    # every sequence the run uses is precomputed before the first timed build
    seen = {w.qp.sampling_id for w in ro.windows}
    assert seen <= set(ro.builder._data)


def test_round_order_is_a_new_permutation_per_round():
    names = ["a", "b", "c", "d"]
    orders = [tuple(round_order(names, r)) for r in range(6)]
    assert all(sorted(o) == names for o in orders)
    assert len(set(orders)) > 1
    assert orders[2] == tuple(round_order(names, 2))  # seeded: reproducible


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="no affinity API")
def test_the_parent_is_pinned_only_inside_the_timed_phase():
    before = os.sched_getaffinity(0)
    with _pinned_parent() as worker:
        if len(before) >= 2:
            assert os.sched_getaffinity(0) == {min(before)}
            assert worker == {max(before)}
        else:
            assert worker is None
    assert os.sched_getaffinity(0) == before


def test_timed_backends_run_in_rounds_and_rows_carry_the_step(tmp_path):
    scen = tiny_scenario(tmp_path, windows=5)
    sset = tmp_path / "set.toml"
    sset.write_text(
        'settings = ["high_accuracy"]\ntimed = ["walkqp"]\nrounds = 3\n'
        '[[solver]]\nbackend = "walkqp"\nvariants = ["guess", "oracle"]\n'
        '[[solver]]\nbackend = "quadprog"\nvariants = ["cold"]\n'
    )
    out = tmp_path / "res"
    assert main(bench_args(scen, sset, "--out", str(out))) == 0
    df = pd.read_csv(out / "tiny" / "windows.csv")
    wq = df[df["backend"] == "walkqp"]
    assert sorted(wq["round"].unique()) == [0, 1, 2]
    assert (wq.groupby(["variant", "window"]).size() == 3).all()  # one row per round
    assert set(df[df["backend"] == "quadprog"]["round"]) == {0}  # untimed: once
    assert (df["window_build_s"] > 0).all()
    # the home-grown solver's structured build and the dense one are timed per window
    by = df.groupby(["backend", "round"])["window_build_s"].median()
    assert by.loc[("walkqp", 0)] != by.loc[("quadprog", 0)]
    assert np.allclose(df["step_s"], df["window_build_s"] + df["time_median_s"])
    s = pd.read_csv(out / "tiny" / "summary.csv").set_index(["backend", "variant"])
    assert s.loc[("walkqp", "guess"), "rounds"] == 3 and s.loc[("quadprog", "cold"), "rounds"] == 1
    assert s.loc[("walkqp", "guess"), "n_windows"] == 5
    # --rounds overrides the solver set's
    out2 = tmp_path / "res2"
    assert main(bench_args(scen, sset, "--out", str(out2), "--rounds", "1")) == 0
    assert set(pd.read_csv(out2 / "tiny" / "windows.csv")["round"]) == {0}


def _rows(entry: str, times: dict[int, list[float]], column: str = "time_median_s") -> list[dict]:
    b, v = entry.split("/")
    return [
        {"backend": b, "variant": v, "settings": "high_accuracy", "success": True,
         "window": w, "round": r, column: t}
        for r, ts in times.items() for w, t in enumerate(ts)
    ]  # fmt: skip


def test_ratio_over_rounds_is_the_median_of_per_round_ratios_with_min_max():
    a = _rows("x/hot", {0: [1.0, 1.0, 1.0], 1: [2.0, 2.0, 2.0], 2: [3.0, 3.0, 3.0]})
    b = _rows("y/cold", {0: [1.0, 1.0, 1.0], 1: [1.0, 1.0, 1.0], 2: [1.0, 1.0, 1.0]})
    r = ratio(pd.DataFrame(a + b), "x/hot", "y/cold")
    assert r.method == "rounds" and r.n == 3
    assert (r.value, r.lo, r.hi) == (2.0, 1.0, 3.0)
    assert "min-max over 3 rounds" in r.text()


def test_ratio_of_one_round_has_a_paired_bootstrap_interval():
    rng = np.random.default_rng(3)
    ta = list(2.0 + 0.1 * rng.standard_normal(60))
    tb = list(1.0 + 0.05 * rng.standard_normal(60))
    df = pd.DataFrame(_rows("x/hot", {0: ta}) + _rows("y/cold", {0: tb}))
    r = ratio(df, "x/hot", "y/cold")
    assert r.method == "bootstrap" and r.n == 60
    assert r.value == pytest.approx(np.median(ta) / np.median(tb))
    assert r.lo < r.value < r.hi and r.hi - r.lo < 0.3
    # the p99 of A against the median of B
    r99 = ratio(df, "x/hot", "y/cold", quantile_a=0.99)
    assert r99.value == pytest.approx(np.quantile(ta, 0.99) / np.median(tb))
    # a missing entry or column is not computed, never a crash
    assert not ratio(df, "x/hot", "z/none").ok and not ratio(df, "x/hot", "y/cold", "step_s").ok


def test_fastest_ignores_walkqp_and_entries_that_solved_few_windows():
    df = pd.DataFrame(
        _rows("walkqp/guess", {0: [0.1] * 10})
        + _rows("a/hot", {0: [1.0] * 10})
        + _rows("b/hot", {0: [0.5] * 3})  # fast, but only 3 of 10 windows
        + _rows("c/cold", {0: [0.8] * 10})
    )
    assert fastest(df) == "c/cold"
    assert fastest(df, variants=("hot",)) == "a/hot"


def test_only_the_leading_profile_of_a_timed_backend_runs_in_rounds(tmp_path):
    scen = tiny_scenario(tmp_path, windows=5)
    sset = tmp_path / "set.toml"
    sset.write_text(
        'settings = ["high_accuracy", "default"]\ntimed = ["walkqp"]\nrounds = 2\n'
        '[[solver]]\nbackend = "walkqp"\nvariants = ["guess"]\n'
    )
    out = tmp_path / "res"
    assert main(bench_args(scen, sset, "--out", str(out))) == 0
    df = pd.read_csv(out / "tiny" / "windows.csv")
    rounds = df.groupby("settings")["round"].unique().to_dict()
    assert sorted(rounds["high_accuracy"]) == [0, 1] and list(rounds["default"]) == [0]
