"""Real-time budgets: parsing, each backend's budget mechanism, the applied control, the fallback."""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pandas as pd
import pytest
from test_runner import bench_args, tiny_scenario

from walkqp.backends.budget import (
    NO_BUDGET,
    Budget,
    BudgetError,
    budget_ignored,
    budget_settings,
    enforcement,
    honours,
    parse_budgets,
)
from walkqp.backends.contract import SolveOutcome
from walkqp.backends.registry import make_adapter
from walkqp.backends.warmstart import shift_primal
from walkqp.bench.budgeted import carried, choose_applied, fallback_plan, zmp_violations
from walkqp.cli import main

#: a window right after the push of perturbed: many constraints become active
PUSH_WINDOW = 133


@pytest.fixture(scope="module")
def window(rollouts):
    ro = rollouts("perturbed")
    return ro.windows[PUSH_WINDOW - 1].qp, ro.windows[PUSH_WINDOW].qp


def viol(qp, x) -> float:
    return float(np.max(qp.G @ x - qp.h))


# ------------------------------------------------------------------ parsing


def test_parse_budgets_lists_kinds_and_unlimited():
    bs = parse_budgets("iterations:1,2,3,5,10,inf")
    assert [b.label for b in bs] == [
        "iterations:1", "iterations:2", "iterations:3", "iterations:5", "iterations:10", "none",
    ]  # fmt: skip
    assert bs[-1] == NO_BUDGET and not bs[-1].active
    assert [b.label for b in parse_budgets(["time:0.0005", "iterations:2,time:0.001", "none"])] == [
        "time:0.0005", "iterations:2", "time:0.001", "none",
    ]  # fmt: skip
    assert parse_budgets("iterations:2,2").count(Budget("iterations", 2)) == 1
    for bad in ("iterations:0", "iterations:1.5", "time:-1", "steps:3", "3", "iterations:x"):
        with pytest.raises(BudgetError):
            parse_budgets(bad)


def test_native_options_and_enforcement():
    k2 = Budget("iterations", 2)
    assert budget_settings("osqp", k2) == {"max_iter": 2}
    assert budget_settings("daqp", k2) == {"iter_limit": 2}
    assert budget_settings("pyqpmad", k2) == {"max_iter": 1}  # qpmad reports max_iter + 1
    assert budget_settings("scs", Budget("time", 0.001)) == {"time_limit": 0.001}
    assert budget_settings("quadprog", k2) == {} and honours("quadprog") == frozenset()
    assert honours("walkqp") == {"iterations", "time"} and honours("proxqp") == {"iterations"}
    assert enforcement("quadprog", k2) == "unbounded"
    assert enforcement("quadprog", Budget("time", 1e-3)) == "outside"
    assert enforcement("osqp", k2) == "native" and enforcement("osqp", NO_BUDGET) == "none"
    assert budget_ignored(k2, 3, 0.0) and not budget_ignored(k2, 2, 0.0)
    assert budget_ignored(Budget("time", 1e-3), None, 0.01)
    assert not budget_ignored(Budget("time", 1e-3), None, 1.2e-3)


# ------------------------------------------------------- budget mechanisms


def _solve(backend, variant, budget, qp, prev=None, prev_qp=None):
    a = make_adapter(backend, variant, "high_accuracy", 1.0, {"budget": budget})
    a.reset()
    return a.solve(qp, prev, prev_qp)


@pytest.mark.parametrize("k", [1, 2, 5])
def test_walkqp_stops_at_k_with_a_feasible_iterate_and_its_working_set(window, k):
    _prev_qp, qp = window
    out = _solve("walkqp", "cold", Budget("iterations", k), qp)
    assert out.status == "iteration_limit" and not out.found
    assert out.iterations == k
    assert out.x is not None and viol(qp, out.x) <= 1e-9  # feasible by construction (III-D)
    ws = out.working_set
    assert ws is not None and np.all(np.abs(qp.G[ws] @ out.x - qp.h[ws]) <= 1e-9)
    exact = _solve("walkqp", "cold", NO_BUDGET, qp)
    assert exact.found and exact.iterations > k


def test_walkqp_time_budget_returns_the_feasible_point(window):
    _prev_qp, qp = window
    out = _solve("walkqp", "cold", Budget("time", 1e-9), qp)
    assert out.status == "time_limit" and not out.found
    assert out.x is not None and viol(qp, out.x) <= 1e-9


def test_osqp_hot_stops_at_k_and_returns_its_admm_iterate(window):
    _prev_qp, qp = window
    out = _solve("osqp", "hot", Budget("iterations", 3), qp)
    assert out.status == "iteration_limit" and out.iterations == 3
    assert out.x is not None and np.all(np.isfinite(out.x))


def test_daqp_hot_stops_at_k_and_returns_nothing(window):
    _prev_qp, qp = window
    out = _solve("daqp", "hot", Budget("iterations", 2), qp)
    assert out.status == "iteration_limit" and out.iterations == 2 and out.x is None


def test_qpmad_hot_stops_at_k_and_returns_the_dual_iterate(window):
    _prev_qp, qp = window
    out = _solve("pyqpmad", "hot", Budget("iterations", 2), qp)
    assert out.status == "iteration_limit" and out.iterations == 2
    # a dual method's iterate: the minimum over the rows added so far, infeasible for the others
    assert out.x is not None and viol(qp, out.x) > 1e-6


def test_proxqp_budget_is_detected_as_not_met(window):
    """ProxQP's max_iter bounds its outer iterations; the inner count it reports exceeds K."""
    _prev_qp, qp = window
    b = Budget("iterations", 2)
    out = _solve("proxqp", "hot", b, qp)
    assert out.status == "iteration_limit" and out.x is not None
    assert out.iterations > 2 and budget_ignored(b, out.iterations, out.solve_s)
    ap = choose_applied(qp, out, b, "proxqp", None, None)
    assert ap.budget_ignored and "ignored" in ap.message and ap.applied == "iterate"


@pytest.mark.parametrize(
    "backend", ["clarabel", "scs", "piqp", "ecos", "cvxopt", "qpalm", "highs", "osqp"]
)
def test_qpsolvers_backends_stop_at_k_and_return_an_iterate(window, backend):
    _prev_qp, qp = window
    if importlib.util.find_spec({"highs": "highspy"}.get(backend, backend)) is None:
        pytest.skip(f"{backend} not installed")
    out = _solve(backend, "cold", Budget("iterations", 2), qp)
    assert not out.found and out.x is not None
    assert out.iterations is None or out.iterations <= 2
    full = _solve(backend, "cold", NO_BUDGET, qp)
    assert full.found


def test_osqp_time_budget_stops_it(window):
    _prev_qp, qp = window
    out = _solve("osqp", "hot", Budget("time", 1e-7), qp)
    assert out.status == "timeout" and not out.found and out.x is not None
    assert (
        out.iterations is not None
        and out.iterations < _solve("osqp", "hot", NO_BUDGET, qp).iterations
    )


@pytest.mark.skipif(
    importlib.util.find_spec("walkqp_qpoases") is None, reason="qpOASES binding not built"
)
def test_qpoases_stops_at_nwsr_k_and_returns_the_homotopy_point(window):
    _prev_qp, qp = window
    out = _solve("qpoases", "cold", Budget("iterations", 2), qp)
    assert out.status == "iteration_limit" and out.iterations == 2
    assert out.x is not None and np.all(np.isfinite(out.x))


def test_quadprog_runs_unbounded_and_a_time_budget_is_enforced_from_outside(window):
    prev_qp, qp = window
    k1 = Budget("iterations", 1)
    out = _solve("quadprog", "hot", k1, qp)
    assert out.found and out.iterations > 1  # no limit: it ran to the end
    ap = choose_applied(qp, out, k1, "quadprog", None, None)
    assert ap.applied == "solution" and ap.budget_ignored and ap.enforced == "unbounded"
    # any real solve takes longer than a nanosecond: the answer arrives too late
    t = Budget("time", 1e-9)
    plan = _solve("quadprog", "hot", NO_BUDGET, prev_qp).x
    ap = choose_applied(qp, out, t, "quadprog", plan, prev_qp)
    assert ap.applied == "fallback" and ap.budget_hit and ap.enforced == "outside"
    assert "deadline" in ap.message


# ------------------------------------------------------------ the fallback


def test_fallback_is_the_previous_plan_shifted_by_one_sample(window):
    prev_qp, qp = window
    plan = np.arange(prev_qp.n_vars, dtype=float)
    nothing = SolveOutcome.failure("iteration_limit", "stopped, no iterate")
    ap = choose_applied(qp, nothing, Budget("iterations", 1), "daqp", plan, prev_qp)
    assert ap.applied == "fallback" and ap.budget_hit
    N = qp.layout.n_samples
    expect = np.concatenate([plan[1:N], plan[N - 1 : N], plan[N + 1 :], plan[-1:]])
    np.testing.assert_array_equal(ap.x, expect)
    prev = SolveOutcome(
        x=plan, y=None, z=None, status="optimal", found=True, solve_s=0.0, build_s=None,
        wall_s=0.0, iterations=None, active_set_changes=None, n_active=None, working_set=None,
    )  # fmt: skip
    np.testing.assert_array_equal(ap.x, shift_primal(qp, prev, prev_qp))
    # a backend that declares the (feasible) window infeasible hands back no estimate
    bogus = SolveOutcome.failure("infeasible", "primal infeasible inaccurate")
    bogus.x = np.full(qp.n_vars, 1e6)
    ap2 = choose_applied(qp, bogus, Budget("iterations", 10), "osqp", plan, prev_qp)
    assert ap2.applied == "fallback" and np.array_equal(ap2.x, ap.x)
    assert "declared infeasible" in ap2.message
    x0, why = fallback_plan(qp, None, None)
    assert np.all(x0 == 0.0) and "zero" in why
    # the fallback is carried on as the next window's previous plan, without working set
    nxt = carried(nothing, ap)
    assert nxt.found and nxt.working_set is None and np.array_equal(nxt.x, ap.x)


def test_zmp_violations_first_sample_and_plan(window):
    _prev_qp, qp = window
    exact = _solve("quadprog", "hot", NO_BUDGET, qp).x
    v1, vp = zmp_violations(qp, exact)
    assert v1 <= 1e-9 and vp <= 1e-9
    # move the ZMP of the last sample only: the plan violates, the applied sample does not
    x = exact.copy()
    N = qp.layout.n_samples
    x[N - 1] += 1e3
    v1, vp = zmp_violations(qp, x)
    assert v1 <= 1e-9 < vp


def test_a_backend_that_returns_nothing_walks_on_the_fallback(tmp_path):
    """Closed loop with a backend that never returns x: every step applies the shifted plan."""
    scen = tiny_scenario(tmp_path, windows=4, push=2)
    sset = tmp_path / "none.toml"
    sset.write_text(
        'settings = ["high_accuracy"]\n'
        '[[solver]]\nbackend = "nothing"\ncallable = "fake_backends:nothing"\nvariants = ["cold"]\n'
    )
    out = tmp_path / "res"
    main(bench_args(scen, sset, "--mode", "closed-loop", "--budget", "iterations:1", "--out", str(out)))  # fmt: skip
    rows = pd.read_csv(out / "tiny" / "windows.csv")
    assert len(rows) == 4 and (rows["applied"] == "fallback").all()
    assert (rows["budget"] == "iterations:1").all()
    assert rows["reason"].str.contains("fallback: previous plan shifted").all()
    ro = pd.read_csv(out / "tiny" / "rollouts.csv")
    # the settling windows ran on the fallback too: the first one had no plan (zero jerks)
    assert ro["steps_fallback"].iloc[0] > 4 and ro["budget"].iloc[0] == "iterations:1"


# ---------------------------------------------------------- closed loop


def test_walkqp_guess_at_budget_one_applies_feasible_controls(tmp_path):
    scen = tiny_scenario(tmp_path, windows=30, push=5)
    sset = tmp_path / "g.toml"
    sset.write_text(
        'settings = ["high_accuracy"]\n'
        '[[solver]]\nbackend = "walkqp"\nvariants = ["guess"]\n'
        '[[solver]]\nbackend = "daqp"\nvariants = ["hot"]\n'
    )
    out = tmp_path / "res"
    main(bench_args(scen, sset, "--mode", "closed-loop", "--budget", "iterations:1,inf", "--out", str(out)))  # fmt: skip
    rows = pd.read_csv(out / "tiny" / "windows.csv")
    assert set(rows["budget"]) == {"iterations:1", "none"}
    g = rows[(rows["backend"] == "walkqp") & (rows["budget"] == "iterations:1")]
    assert len(g) == 30 and set(g["applied"]) <= {"solution", "iterate"}
    assert (g["applied"] == "iterate").any()  # the budget did bind
    assert (g["zmp_violation_applied_m"] <= 1e-9).all() and (
        g["zmp_violation_plan_m"] <= 1e-9
    ).all()
    hit = g[g["applied"] == "iterate"]
    assert hit["budget_hit"].all() and (hit["objective_gap_applied"] > 0).all()
    d = rows[(rows["backend"] == "daqp") & (rows["budget"] == "iterations:1")]
    assert (d["applied"] == "fallback").all()  # DAQP hands back nothing at its limit
    unl = rows[rows["budget"] == "none"]
    assert (unl["applied"] == "solution").all() and (unl["com_deviation_m"] < 1e-8).all()
    ro = pd.read_csv(out / "tiny" / "rollouts.csv")
    gr = ro[(ro["backend"] == "walkqp") & (ro["budget"] == "iterations:1")].iloc[0]
    assert gr["max_zmp_violation_applied_m"] <= 1e-9 and gr["steps_iterate"] >= 1
    assert math.isfinite(gr["max_com_deviation_m"])
    summary = pd.read_csv(out / "tiny" / "summary.csv")
    assert "budget" in summary.columns and len(summary) == 4


def test_budget_flag_errors(tmp_path, capsys):
    scen = tiny_scenario(tmp_path)
    sset = tmp_path / "w.toml"
    sset.write_text('settings = ["high_accuracy"]\n[[solver]]\nbackend = "walkqp"\nvariants = ["guess"]\n')  # fmt: skip
    args = bench_args(scen, sset, "--out", str(tmp_path / "r"))
    assert main([*args, "--mode", "closed-loop", "--budget", "iterations:0"]) == 2
    assert main([*args, "--budget", "iterations:2"]) == 2  # replay: no budget
    assert "--budget" in capsys.readouterr().err


# ------------------------------------------------------------ study tables


def _fake_study(folder):
    rows = []
    for sc in ("perturbed", "push-strong"):
        for b, v, viol_m, fell in (("walkqp", "guess", 0.0, False), ("daqp", "hot", 0.09, True)):
            for bud in ("iterations:1", "none"):
                rows.append({
                    "scenario": sc, "backend": b, "variant": v, "settings": "high_accuracy",
                    "budget": bud, "budget_enforced": "native", "status": "fall" if fell and bud != "none" else "complete",
                    "fell": fell and bud != "none", "windows_completed": 10, "first_failure": 3 if fell else math.nan,
                    "steps_solution": 5, "steps_iterate": 5 if b == "walkqp" else 0,
                    "steps_fallback": 0 if b == "walkqp" else 5, "budget_hits": 5, "budget_ignored": 0,
                    "max_zmp_violation_applied_m": viol_m if bud != "none" else 0.0,
                    "max_zmp_violation_plan_m": viol_m, "max_zmp_violation_m": 0.0,
                    "max_objective_gap_applied": 0.1, "max_com_deviation_m": 0.001,
                    "failure_reason": "", "elapsed_s": 1.0,
                })  # fmt: skip
    folder.mkdir(parents=True)
    pd.DataFrame(rows).to_csv(folder / "rollouts.csv", index=False)
    pd.DataFrame(
        {
            "scenario": "perturbed",
            "label": ["a", "a", "b", "b"],
            "t": [0, 1, 0, 1],
            "com_x": [0, 0.1, 0, 0.1],
            "com_y": [0, 0.01, 0, 0.02],
        }  # fmt: skip
    ).to_csv(folder / "com_paths.csv", index=False)


def test_realtime_report_claim_and_check(tmp_path):
    from walkqp.report.realtime import realtime_claim, verify_realtime, write_realtime_report

    folder = tmp_path / "realtime"
    _fake_study(folder)
    assert verify_realtime(folder) == ["report.md missing"]
    write_realtime_report(folder, {"windows": 10, "solvers": "x", "jobs": 1, "elapsed_s": 1})
    assert verify_realtime(folder) == []
    report = (folder / "report.md").read_text()
    assert "| daqp/hot | 0.09 |" in report and "2/2 (perturbed@3, push-strong@3)" in report
    claim = realtime_claim(tmp_path)
    assert claim["measured"] == 0.0 and claim["verdict"] == "yes"
    assert "daqp/hot 0.09" in claim["source"]
    ro = pd.read_csv(folder / "rollouts.csv")
    ro.loc[ro["backend"] == "walkqp", "max_zmp_violation_applied_m"] = 1e-6
    ro[~((ro["backend"] == "daqp") & (ro["budget"] == "none"))].to_csv(folder / "rollouts.csv")
    assert realtime_claim(tmp_path)["verdict"] == "no"
    assert any("lacks budgets" in p for p in verify_realtime(folder))
    assert realtime_claim(tmp_path / "nowhere")["source"].startswith("not computed")


def test_push_strong_is_the_largest_push_recovered():
    """scenarios/push-strong.toml: its push recovers, 0.005 m/s more falls (300 windows)."""
    from walkqp.mpc.scenario import load_scenario
    from walkqp.studies.realtime import recovers, with_lateral_push

    sc = load_scenario("push-strong")
    vy = sc.pushes[0].velocity[1]
    assert vy > load_scenario("perturbed").pushes[0].velocity[1]
    assert recovers(sc)
    assert not recovers(with_lateral_push(sc, vy + 0.005))


def test_a_study_folder_is_no_scenario(tmp_path):
    from walkqp.report.tables import discover_scenarios

    _fake_study(tmp_path / "realtime")
    (tmp_path / "realtime" / "study.json").write_text("{}\n")
    (tmp_path / "nominal").mkdir()
    (tmp_path / "nominal" / "scenario.toml").write_text("")
    assert discover_scenarios(tmp_path) == ["nominal"]
