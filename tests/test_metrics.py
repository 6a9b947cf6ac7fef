"""Tests of walkqp.bench.metrics against qpsolvers' residuals and by hand."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest
import qpsolvers

from walkqp.bench.metrics import (
    TOLERANCES,
    evaluate,
    objective,
    relative_objective_error,
    zmp_violation,
)
from walkqp.mpc.qp import WindowLayout, WindowQP


def random_qp(n: int = 12, m: int = 20, meq: int = 0, seed: int = 0) -> WindowQP:
    """Random strictly convex feasible QP wrapped in a WindowQP."""
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((n, n))
    P = M @ M.T + n * np.eye(n)
    q = rng.standard_normal(n)
    G = rng.standard_normal((m, n))
    x_feas = rng.standard_normal(n)
    h = G @ x_feas + rng.uniform(0.0, 0.5, m)
    A = b = None
    if meq:
        A = rng.standard_normal((meq, n))
        b = A @ x_feas
    N = n // 2
    layout = WindowLayout(
        intervals=np.full(N, 0.1),
        sample_times=0.1 * np.arange(1, N + 1),
        rows_per_sample=np.zeros(N, dtype=int),
        row_sample=np.zeros(m, dtype=int),
        row_edge=np.zeros(m, dtype=int),
        row_polygon=np.zeros(m, dtype=int),
        sample_phase=("left",) * N,
        sample_polygon=np.zeros(N, dtype=int),
    )
    return WindowQP(
        P=P, q=q, G=G, h=h, A=A, b=b, layout=layout, index=0, t=0.0,
        state=np.zeros((3, 2)), sampling_id=0,
        precomputed=SimpleNamespace(chol=np.linalg.cholesky(P)),
    )  # fmt: skip


def outcome(x, y=None, z=None, found=True):
    return SimpleNamespace(x=x, y=y, z=z, found=found)


@pytest.mark.filterwarnings("ignore")
@pytest.mark.parametrize("meq", [0, 3])
@pytest.mark.parametrize("solver", ["osqp", "quadprog", "cvxopt"])
def test_residuals_match_qpsolvers(solver, meq):
    qp = random_qp(meq=meq, seed=1 + meq)
    sol = qpsolvers.solve_problem(qpsolvers.Problem(**qp.problem()), solver=solver)
    assert sol.found
    m = evaluate(qp, outcome(sol.x, sol.y if meq else None, sol.z))
    assert m.primal_residual == pytest.approx(sol.primal_residual(), rel=1e-12, abs=1e-300)
    assert m.dual_residual == pytest.approx(sol.dual_residual(), rel=1e-12, abs=1e-300)
    assert m.duality_gap == pytest.approx(sol.duality_gap(), rel=1e-12, abs=1e-300)
    assert m.success_rule == "kkt"


def test_residual_formulas_by_hand():
    qp = random_qp(meq=2, seed=5)
    rng = np.random.default_rng(9)
    x = rng.standard_normal(qp.n_vars)
    y = rng.standard_normal(qp.n_eq)
    z = np.abs(rng.standard_normal(qp.n_ineq))
    m = evaluate(qp, outcome(x, y, z))
    r_p = max(0.0, np.max(qp.G @ x - qp.h), np.max(np.abs(qp.A @ x - qp.b)))
    r_d = np.max(np.abs(qp.P @ x + qp.q + qp.A.T @ y + qp.G.T @ z))
    r_g = abs(x @ qp.P @ x + qp.q @ x + qp.b @ y + qp.h @ z)
    assert m.primal_residual == pytest.approx(r_p, rel=1e-12)
    assert m.dual_residual == pytest.approx(r_d, rel=1e-12)
    assert m.duality_gap == pytest.approx(r_g, rel=1e-12)
    assert m.objective == pytest.approx(0.5 * x @ qp.P @ x + qp.q @ x, rel=1e-14)


def test_objective_error_formula():
    assert relative_objective_error(2.5, 2.0) == pytest.approx(0.25)
    assert relative_objective_error(-10.5, -10.0) == pytest.approx(0.05)
    assert relative_objective_error(0.3, 0.1) == pytest.approx(0.2)  # max(1, |f*|) = 1
    qp = random_qp(seed=2)
    sol = qpsolvers.solve_problem(qpsolvers.Problem(**qp.problem()), solver="quadprog")
    f_star = objective(qp, sol.x)
    x = sol.x + 1e-3
    m = evaluate(qp, outcome(x), reference_x=sol.x)
    assert m.objective_error == pytest.approx(abs(objective(qp, x) - f_star) / max(1, abs(f_star)))
    m2 = evaluate(qp, outcome(x), reference_objective=f_star + 1.0)
    assert m2.objective_error != m.objective_error  # the given objective wins
    assert math.isnan(evaluate(qp, outcome(x)).objective_error)


def test_zmp_violation_in_metres():
    # Two rows a' (x, y) <= d with non-unit normals: violation / ||a||.
    a = np.array([[2.0, 0.0], [0.0, 0.5]])
    d = np.array([0.2, 0.05])
    G = a.copy()
    qp = dataclasses.replace(random_qp(n=2, m=2), G=G, h=d)
    x = np.array([0.15, 0.0])  # first row: 2*0.15 - 0.2 = 0.1 -> 0.05 m
    assert zmp_violation(qp, x) == pytest.approx(0.1)
    scale = np.linalg.norm(a, axis=1)
    assert zmp_violation(qp, x, scale) == pytest.approx(0.05)
    m = evaluate(qp, outcome(x), row_scale=scale)
    assert m.zmp_violation_m == pytest.approx(0.05)
    assert zmp_violation(qp, np.zeros(2), scale) == 0.0
    with pytest.raises(ValueError):
        zmp_violation(qp, x, np.array([1.0, 0.0]))


def test_success_rules_and_profiles():
    qp = random_qp(meq=2, seed=3)
    sol = qpsolvers.solve_problem(qpsolvers.Problem(**qp.problem()), solver="quadprog")
    exact = outcome(sol.x, sol.y, sol.z)
    assert evaluate(qp, exact, settings_profile="high_accuracy").success
    perturbed = outcome(sol.x + 1e-5, sol.y, sol.z)
    assert not evaluate(qp, perturbed, settings_profile="high_accuracy").success
    assert evaluate(qp, perturbed, settings_profile="default").success
    # multipliers missing: NaN dual residual / gap, fallback on objective error
    no_duals = outcome(sol.x + 1e-5)
    m = evaluate(qp, no_duals, reference_x=sol.x, settings_profile="mid_accuracy")
    assert math.isnan(m.dual_residual) and math.isnan(m.duality_gap)
    assert m.success_rule == "primal+objective"
    assert m.success == (m.primal_residual < 1e-6 and m.objective_error < 1e-6)
    m = evaluate(qp, outcome(sol.x, None, sol.z), settings_profile="high_accuracy")
    assert m.success_rule == "primal" and math.isnan(m.dual_residual)
    # not found
    m = evaluate(qp, outcome(sol.x, found=False))
    assert not m.success and m.primal_residual == math.inf and math.isnan(m.objective)
    m = evaluate(qp, outcome(np.full(qp.n_vars, np.nan)))
    assert not m.success and not m.found
    with pytest.raises(ValueError, match="high_accuracy"):
        evaluate(qp, exact, settings_profile="ultra")


def test_tolerances_are_qpbenchmarks():
    assert TOLERANCES["default"].primal == TOLERANCES["default"].gap == 1.0
    for name, eps in (("high_accuracy", 1e-9), ("mid_accuracy", 1e-6), ("low_accuracy", 1e-3)):
        t = TOLERANCES[name]
        assert (t.primal, t.dual, t.gap) == (eps, eps, eps)
        assert t.runtime == 10.0


def test_metrics_with_outcome_from_backend():
    from walkqp.backends import make_adapter

    qp = random_qp(n=10, m=15, meq=2, seed=7)
    out = make_adapter("clarabel", "cold", "high_accuracy").solve(qp, None, None)
    ref = make_adapter("quadprog", "cold").solve(qp, None, None)
    m = evaluate(qp, out, reference_x=ref.x, settings_profile="high_accuracy")
    assert m.found and m.success_rule == "kkt"
    assert m.objective_error < 1e-8 and m.primal_residual < 1e-8
    assert m.as_dict()["success"] == m.success
