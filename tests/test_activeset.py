"""Tests of the primal active-set solver :mod:`walkqp.solver.activeset`.

Every test compares against an independent certificate: quadprog's solution,
a solution known by construction, qpsolvers' reference solutions, or the KKT
conditions (which, for a strictly convex QP, characterise the unique optimum).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import qpsolvers
import scipy.linalg
import scipy.optimize
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from qpsolvers import problems as qp_problems

from walkqp.solver import (
    STATUSES,
    ActiveSetResult,
    find_feasible_point,
    kkt_residuals,
    solve_active_set,
    solve_equality,
    solve_qp,
    solve_working_set,
)
from walkqp.solver.degenerate import _nnls
from walkqp.solver.linalg import _qr_columns, _remove_column

KKT_TOL = 1e-9


def examples(k: int) -> settings:
    """Bounded, deadline-free hypothesis settings (the whole file runs in a few seconds)."""
    return settings(max_examples=k, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# ---------------------------------------------------------------------------
# problem generators
# ---------------------------------------------------------------------------


def random_qp(seed: int, n: int, m: int, me: int, degenerate: bool = False):
    """Strictly convex QP feasible by construction: h = G x_f + slack, b = A x_f."""
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((n, n))
    P = M @ M.T + 0.1 * np.eye(n)
    q = 5.0 * rng.standard_normal(n)
    G = rng.standard_normal((m, n))
    xf = rng.standard_normal(n)
    slack = rng.exponential(0.5, m) + 1e-3
    if degenerate:
        slack[rng.random(m) < 0.3] = 0.0
    h = G @ xf + slack
    A = rng.standard_normal((me, n))
    b = A @ xf
    return (
        P,
        q,
        (G if m else None),
        (h if m else None),
        (A if me else None),
        (b if me else None),
        xf,
    )


def fan_qp(seed: int, n: int, K: int, n_zero: int, n_dup: int = 2, n_inactive: int = 6):
    """K >= n constraints through x* (n_zero of them with zero multiplier), duplicates, inactive rows.

    q is chosen so that x* is the optimum with multipliers lam >= 0 on the fan:
    P x* + q + G_fan' lam = 0.
    """
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((n, n))
    P = M @ M.T + np.eye(n)
    xs = rng.standard_normal(n)
    Gf = rng.standard_normal((K, n))
    lam = rng.exponential(1.0, K) + 0.1
    lam[rng.permutation(K)[:n_zero]] = 0.0
    q = -P @ xs - Gf.T @ lam
    Gi = rng.standard_normal((n_inactive, n))
    G = np.vstack([Gf, Gf[:n_dup], 2.0 * Gf[:n_dup], Gi])
    h = np.concatenate(
        [
            Gf @ xs,
            Gf[:n_dup] @ xs,
            2.0 * (Gf[:n_dup] @ xs),
            Gi @ xs + rng.uniform(0.1, 1.0, n_inactive),
        ]
    )
    return P, q, G, h, xs


def quadprog_reference(P, q, G, h, A, b, lb=None, ub=None):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return qpsolvers.solve_problem(
            qpsolvers.Problem(P, q, G, h, A, b, lb, ub), solver="quadprog"
        )


def objective(P, q, x):
    return 0.5 * x @ P @ x + q @ x


def assert_kkt(P, q, G, h, A, b, sol, tol=KKT_TOL):
    res = kkt_residuals(P, q, G, h, A, b, sol.x, sol.y, sol.z)
    assert max(res) < tol, f"KKT residuals {res}"


def interior_point(G, h, A=None, b=None):
    """A point in the relative interior (max-margin LP), strictly inside every inequality."""
    x, st_ = find_feasible_point(G, h, A, b)
    assert st_ == "feasible"
    return x


# ---------------------------------------------------------------------------
# random strictly convex QPs vs quadprog
# ---------------------------------------------------------------------------


@examples(120)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 30),
    m=st.integers(0, 45),
    me=st.integers(0, 5),
    warm=st.booleans(),
)
def test_random_qp_matches_quadprog(seed, n, m, me, warm):
    me = min(me, n - 1) if n > 1 else 0
    P, q, G, h, A, b, xf = random_qp(seed, n, m, me)
    sol = solve_qp(P, q, G, h, A, b, initvals=xf if warm else None)
    assert sol.extras["status"] == "optimal" and sol.found
    assert_kkt(P, q, G, h, A, b, sol)
    assert sol.obj == pytest.approx(objective(P, q, sol.x), rel=1e-12, abs=1e-12)
    ref = quadprog_reference(P, q, G, h, A, b)
    assert ref.found
    scale = max(1.0, float(np.abs(ref.x).max()))
    assert np.abs(sol.x - ref.x).max() <= 1e-6 * scale
    assert abs(sol.obj - ref.obj) <= 1e-8 * max(1.0, abs(ref.obj))
    if m:
        # the reported working set is exactly the rows with positive multipliers or on the boundary
        ws = sol.extras["working_set"]
        assert np.all(np.abs(G[ws] @ sol.x - h[ws]) <= 1e-9 * (1 + np.abs(h[ws])))
        off = np.setdiff1d(np.arange(m), ws)
        assert np.all(sol.z[off] == 0.0)


@examples(60)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 20),
    m=st.integers(0, 20),
    boxed=st.sampled_from(["lb", "ub", "both"]),
)
@example(seed=20, n=20, m=18, boxed="lb")  # HiGHS's simplex: "Unknown" on its phase-1 LP
def test_random_qp_with_bounds_matches_quadprog(seed, n, m, boxed):
    P, q, G, h, _, _, xf = random_qp(seed, n, m, 0)
    rng = np.random.default_rng(seed + 1)
    lb = xf - rng.uniform(0.01, 1.0, n) if boxed in ("lb", "both") else None
    ub = xf + rng.uniform(0.01, 1.0, n) if boxed in ("ub", "both") else None
    if lb is not None:
        lb[rng.random(n) < 0.2] = -np.inf  # unconstrained entries are dropped
    sol = solve_qp(P, q, G, h, None, None, lb, ub)
    assert sol.found
    assert sol.is_optimal(1e-9)  # qpsolvers' own residuals: checks the z_box sign convention
    ref = quadprog_reference(P, q, G, h, None, None, lb, ub)
    assert ref.found
    assert np.abs(sol.x - ref.x).max() <= 1e-6 * max(1.0, float(np.abs(ref.x).max()))
    assert abs(sol.obj - ref.obj) <= 1e-8 * max(1.0, abs(ref.obj))
    np.testing.assert_allclose(
        sol.z_box, ref.z_box, atol=1e-6 * max(1.0, float(np.abs(ref.z_box).max()))
    )


@examples(60)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 12), m=st.integers(5, 40))
def test_random_degenerate_qp_kkt(seed, n, m):
    """Many constraints active at x_f (zero slack): quadprog may fail, the KKT certificate decides."""
    P, q, G, h, A, b, xf = random_qp(seed, n, m, min(2, n - 1), degenerate=True)
    for x0 in (xf, None):
        sol = solve_qp(P, q, G, h, A, b, initvals=x0)
        assert sol.extras["status"] == "optimal"
        assert_kkt(P, q, G, h, A, b, sol)
        assert sol.extras["iterations"] <= 5 * (m + n)


# ---------------------------------------------------------------------------
# degenerate constructions with a known solution
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(40))
def test_fan_of_constraints_through_the_optimum(seed):
    """K > n rows through x*, duplicated and scaled rows, zero multipliers; start AT x* with W0 empty.

    Every fan row is active at the start but none is in the working set, so the
    first steps are zero-length and degenerate; the method must still stop at
    x* with non-negative multipliers, in a bounded number of iterations.
    """
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 7))
    K = int(rng.integers(n + 1, 3 * n + 2))
    P, q, G, h, xs = fan_qp(seed, n, K, n_zero=min(2, K - 1))
    m = G.shape[0]
    for x0 in (xs, interior_point(G, h)):
        res = solve_active_set(P, q, G, h, x0=x0, max_iter=10 * m)
        assert res.status == "optimal"
        np.testing.assert_allclose(res.x, xs, atol=1e-8)
        assert res.objective == pytest.approx(objective(P, q, xs), rel=1e-10, abs=1e-10)
        assert max(kkt_residuals(P, q, G, h, None, None, res.x, None, res.z)) < KKT_TOL
        assert res.iterations <= 4 * m  # no cycling
        # the working set is linearly independent (duplicates never both in W)
        ws = res.working_set
        assert np.linalg.matrix_rank(G[ws]) == len(ws) if len(ws) else True


def test_degenerate_vertex_resolution_is_exercised_and_correct():
    """Over seeded fans started at x* the NNLS anti-cycling step runs, and all solutions are exact."""
    local = 0
    for seed in range(60):
        rng = np.random.default_rng(1000 + seed)
        n = int(rng.integers(2, 6))
        P, q, G, h, xs = fan_qp(1000 + seed, n, int(rng.integers(n + 1, 3 * n)), n_zero=1)
        res = solve_active_set(P, q, G, h, x0=xs)
        assert res.status == "optimal"
        np.testing.assert_allclose(res.x, xs, atol=1e-8)
        assert max(kkt_residuals(P, q, G, h, None, None, res.x, None, res.z)) < KKT_TOL
        local += res.local_solves
    assert local > 0


def test_vertex_with_zero_multipliers_only():
    """The unconstrained minimiser lies exactly on several constraints: all multipliers are 0."""
    P = np.diag([1.0, 2.0, 3.0])
    xs = np.array([1.0, -1.0, 0.5])
    q = -P @ xs
    G = np.array(
        [[1.0, 0, 0], [0, -1.0, 0], [1.0, 1.0, 0], [1.0, 0, 0], [0, 0, 1.0], [2.0, 2.0, 0]]
    )
    h = G @ xs
    for ws in ([], [0, 3, 1], [5, 2]):
        res = solve_active_set(P, q, G, h, x0=np.array([0.0, 0.0, 0.0]), working_set=ws)
        assert res.status == "optimal"
        np.testing.assert_allclose(res.x, xs, atol=1e-12)
        np.testing.assert_allclose(res.z, 0.0, atol=1e-12)


def test_duplicated_rows_at_the_optimum():
    """Projection onto x1 + x2 <= 1 given five times (three scalings): one row enters W."""
    P = np.eye(2)
    q = -np.array([2.0, 2.0])
    g = np.array([1.0, 1.0])
    G = np.vstack([g, g, 3 * g, g, 0.5 * g, [-1.0, 0.0]])
    h = np.array([1.0, 1.0, 3.0, 1.0, 0.5, 10.0])
    sol = solve_qp(P, q, G, h)
    assert sol.found
    np.testing.assert_allclose(sol.x, [0.5, 0.5], atol=1e-12)
    assert len(sol.extras["working_set"]) == 1
    # total force G'z equals the single-row multiplier 1.5 * g
    np.testing.assert_allclose(G.T @ sol.z, 1.5 * g, atol=1e-12)
    assert_kkt(P, q, G, h, None, None, sol)


# ---------------------------------------------------------------------------
# qpsolvers' test problems (those with a positive definite P)
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name",
    [
        "get_qpsut01",
        "get_qpsut02",
        "get_qpsut03",
        "get_qpsut04",
        "get_qpsut05",
        "get_qptest",
        "get_qpgurdu",
        "get_qpgurabs",
        "get_qpgureq",
    ],
)
def test_qpsolvers_problems(name):
    problem, ref = getattr(qp_problems, name)()
    P = np.atleast_2d(problem.P)
    assert np.linalg.eigvalsh(P).min() > 0  # strictly convex ones only
    sol = solve_qp(
        problem.P, problem.q, problem.G, problem.h, problem.A, problem.b, problem.lb, problem.ub
    )
    assert sol.found and sol.extras["status"] == "optimal"
    assert sol.is_optimal(1e-8)
    if ref.x is not None:
        np.testing.assert_allclose(sol.x, ref.x, atol=1e-6)
    qp_ref = quadprog_reference(
        problem.P, problem.q, problem.G, problem.h, problem.A, problem.b, problem.lb, problem.ub
    )
    if qp_ref.found:
        np.testing.assert_allclose(sol.x, qp_ref.x, atol=1e-8)


def test_qpsut01_multiplier_conventions():
    """y, z and z_box (negative at an active lower bound) as in qpsolvers' reference solution."""
    problem, ref = qp_problems.get_qpsut01()
    sol = solve_qp(
        problem.P, problem.q, problem.G, problem.h, problem.A, problem.b, problem.lb, problem.ub
    )
    np.testing.assert_allclose(sol.y, ref.y, atol=1e-9)
    np.testing.assert_allclose(sol.z, ref.z, atol=1e-9)
    np.testing.assert_allclose(sol.z_box, ref.z_box, atol=1e-9)
    # external row numbering: G rows 0..1, lb rows 2..4, ub rows 5..7;
    # active: lower bound of x1 (row 2 + 1) and upper bound of x2 (row 5 + 2)
    assert sorted(sol.extras["working_set"].tolist()) == [3, 7]
    again = solve_qp(
        problem.P,
        problem.q,
        problem.G,
        problem.h,
        problem.A,
        problem.b,
        problem.lb,
        problem.ub,
        initvals=sol.x,
        working_set=sol.extras["working_set"],
    )
    assert again.found and again.extras["added"] == again.extras["removed"] == 0


# ---------------------------------------------------------------------------
# hot start: active-set changes
# ---------------------------------------------------------------------------


def _hot_start_problem(seed: int, n: int = 25, m: int = 60, me: int = 2):
    P, q, G, h, A, b, xf = random_qp(seed, n, m, me)
    ref = solve_qp(P, q, G, h, A, b)
    assert ref.found
    act = np.flatnonzero(ref.z > 1e-9)  # strictly active rows at the optimum
    # feasible point with exactly the active rows tight: mix the optimum with an interior point
    # along the null space of the active rows
    x_int = interior_point(G, h, A, b)
    C = np.vstack([A, G[act]]) if me else G[act]
    N = scipy.linalg.null_space(C)
    d = N @ (N.T @ (x_int - ref.x))
    # largest step keeping the other rows feasible
    others = np.setdiff1d(np.arange(m), act)
    Gd = G[others] @ d
    slack = h[others] - G[others] @ ref.x
    with np.errstate(divide="ignore"):
        ratios = np.where(Gd > 1e-12, slack / Gd, np.inf)
    t = 0.5 * min(1.0, ratios.min())
    x0 = ref.x + t * d
    return P, q, G, h, A, b, x0, act, ref


@pytest.mark.parametrize("seed", range(8))
def test_perfect_guess_needs_no_active_set_change(seed):
    P, q, G, h, A, b, x0, act, ref = _hot_start_problem(seed)
    assert len(act) >= 1
    sol = solve_qp(P, q, G, h, A, b, initvals=x0, working_set=act)
    assert sol.found
    assert sol.extras["added"] == 0 and sol.extras["removed"] == 0
    assert sol.extras["iterations"] <= 2
    np.testing.assert_allclose(sol.x, ref.x, atol=1e-9)
    assert sorted(sol.extras["working_set"].tolist()) == sorted(act.tolist())


@pytest.mark.parametrize("seed", range(8))
def test_cold_start_changes_at_least_number_of_active(seed):
    P, q, G, h, A, b, _, act, ref = _hot_start_problem(seed)
    x_int = interior_point(G, h, A, b)  # no inequality active at the start
    assert np.all(h - G @ x_int > 1e-9)
    sol = solve_qp(P, q, G, h, A, b, initvals=x_int, working_set=[])
    assert sol.found
    changes = sol.extras["added"] + sol.extras["removed"]
    assert changes >= len(act)
    assert sol.extras["added"] >= len(act)
    np.testing.assert_allclose(sol.x, ref.x, atol=1e-9)


def test_partial_and_wrong_guess():
    """A guess with one true row missing and one wrong row: still optimal, >= 1 change each way."""
    P, q, G, h, A, b, x0, act, ref = _hot_start_problem(3)
    assert len(act) >= 2
    sol = solve_qp(P, q, G, h, A, b, initvals=ref.x, working_set=act[1:])
    assert sol.found and sol.extras["added"] >= 1
    np.testing.assert_allclose(sol.x, ref.x, atol=1e-9)


def test_dependent_guess_rows_are_dropped():
    """Duplicate rows in the guess (and an inactive one): the kept working set is independent."""
    P, q, G, h, A, b, x0, act, ref = _hot_start_problem(5)
    m = G.shape[0]
    # append exact and scaled copies of the active rows
    G2 = np.vstack([G, G[act], 2.0 * G[act]])
    h2 = np.concatenate([h, h[act], 2.0 * h[act]])
    dup = np.concatenate([act, m + np.arange(len(act)), m + len(act) + np.arange(len(act))])
    inactive = int(np.setdiff1d(np.arange(m), act)[0])
    guess = np.concatenate([dup, [inactive], act])  # repeats too
    sol = solve_qp(P, q, G2, h2, A, b, initvals=x0, working_set=guess)
    assert sol.found
    np.testing.assert_allclose(sol.x, ref.x, atol=1e-9)
    ws = sol.extras["working_set"]
    C = np.vstack([A, G2[ws]]) if A is not None else G2[ws]
    assert np.linalg.matrix_rank(C) == C.shape[0]
    assert len(ws) == len(act)
    assert sol.extras["added"] == 0 and sol.extras["removed"] == 0
    assert_kkt(P, q, G2, h2, A, b, sol)


def test_low_level_keeps_only_active_independent_rows():
    P, q, G, h, A, b, x0, act, ref = _hot_start_problem(6, me=0)
    inactive = np.setdiff1d(np.arange(G.shape[0]), act)[:3]
    res = solve_active_set(P, q, G, h, x0=ref.x, working_set=np.concatenate([inactive, act, act]))
    assert res.status == "optimal"
    assert res.added == 0 and res.removed == 0 and res.iterations == 1
    assert sorted(res.working_set.tolist()) == sorted(act.tolist())


# ---------------------------------------------------------------------------
# limits
# ---------------------------------------------------------------------------


def test_iteration_limit_returns_feasible_point():
    P, q, G, h, A, b, _, act, ref = _hot_start_problem(2)
    x_int = interior_point(G, h, A, b)
    sol = solve_qp(P, q, G, h, A, b, initvals=x_int, max_iter=1)
    assert sol.extras["status"] == "iteration_limit"
    assert sol.found is False
    assert sol.extras["iterations"] == 1
    assert np.all(G @ sol.x - h <= 1e-9) and np.abs(A @ sol.x - b).max() <= 1e-9
    assert objective(P, q, sol.x) < objective(P, q, x_int)  # progress was made
    # carrying the estimate on finishes the job
    cont = solve_qp(P, q, G, h, A, b, initvals=sol.x, working_set=sol.extras["working_set"])
    assert cont.found
    np.testing.assert_allclose(cont.x, ref.x, atol=1e-9)


def test_time_limit_returns_feasible_point():
    P, q, G, h, A, b, _, _, _ = _hot_start_problem(4)
    x_int = interior_point(G, h, A, b)
    res = solve_active_set(P, q, G, h, A, b, x0=x_int, time_limit=0.0)
    assert res.status == "time_limit"
    np.testing.assert_array_equal(res.x, x_int)
    sol = solve_qp(P, q, G, h, A, b, initvals=x_int, time_limit=0.0)
    assert sol.extras["status"] == "time_limit" and not sol.found
    assert np.all(G @ sol.x - h <= 1e-9)


# ---------------------------------------------------------------------------
# options, factorisation and linear algebra
# ---------------------------------------------------------------------------


def test_chol_forms_give_the_same_solution():
    P, q, G, h, A, b, xf = random_qp(11, 20, 40, 3)
    ref = solve_active_set(P, q, G, h, A, b, x0=xf)
    L = np.linalg.cholesky(P)
    for chol in (
        L,
        np.asfortranarray(L),
        scipy.linalg.cho_factor(P, lower=False),
        scipy.linalg.cho_factor(P, lower=True),
    ):
        res = solve_active_set(None, q, G, h, A, b, x0=xf, chol=chol)
        assert res.status == "optimal"
        np.testing.assert_allclose(res.x, ref.x, atol=1e-10)
    sol = solve_qp(P, q, G, h, A, b, chol=L)
    np.testing.assert_allclose(sol.x, ref.x, atol=1e-10)


@pytest.mark.parametrize("seed", range(4))
def test_chol_inv_gives_the_same_path(seed):
    """The inverse-factor products replace the triangular solves exactly (same path, same x)."""
    P, q, G, h, A, b, xf = random_qp(seed, 25, 60, 2)
    L = np.linalg.cholesky(P)
    Li = np.tril(np.linalg.inv(L))
    x_int = interior_point(G, h, A, b)
    for x0, ws in ((x_int, []), (xf, np.flatnonzero(h - G @ xf < 0.2))):
        ref = solve_active_set(None, q, G, h, A, b, x0=x0, working_set=ws, chol=L)
        res = solve_active_set(None, q, G, h, A, b, x0=x0, working_set=ws, chol=L, chol_inv=Li)
        assert ref.status == res.status == "optimal"
        assert (res.added, res.removed, res.iterations) == (ref.added, ref.removed, ref.iterations)
        np.testing.assert_allclose(res.x, ref.x, atol=1e-10)
        assert max(kkt_residuals(P, q, G, h, A, b, res.x, res.y, res.z)) < KKT_TOL
    sol = solve_qp(P, q, G, h, A, b, chol=L, chol_inv=Li)
    assert sol.found
    np.testing.assert_allclose(sol.x, ref.x, atol=1e-10)


def test_remove_column_matches_fresh_qr():
    rng = np.random.default_rng(0)
    n, k = 12, 6
    V = rng.standard_normal((n, k))
    Q = np.empty((n, k), order="F")
    R = np.zeros((k, k), order="F")
    Q0, R0, keep = _qr_columns(V, 1e-10)
    assert keep is None
    Q[:, :] = Q0
    R[:, :] = np.triu(R0)
    e = np.arange(k, dtype=float)
    for j, kk in ((2, 6), (0, 5), (3, 4)):
        _remove_column(Q, R, R.ravel(order="F"), k, e, kk, j)
        V = np.delete(V, j, axis=1)
        np.testing.assert_allclose(Q[:, : kk - 1] @ np.triu(R[: kk - 1, : kk - 1]), V, atol=1e-12)
        np.testing.assert_allclose(Q[:, : kk - 1].T @ Q[:, : kk - 1], np.eye(kk - 1), atol=1e-12)
    np.testing.assert_array_equal(e[:3], [1.0, 3.0, 4.0])  # residuals follow their columns


def test_qr_columns_drops_dependent_columns():
    rng = np.random.default_rng(1)
    V = rng.standard_normal((6, 4))
    V = np.column_stack(
        [V[:, 0], V[:, 1], V[:, 0] - 2 * V[:, 1], V[:, 2], V[:, 2], V[:, 3], V[:, 1] + V[:, 3]]
    )
    Q, R, keep = _qr_columns(V, 1e-10)
    assert keep.tolist() == [True, True, False, True, False, True, False]
    np.testing.assert_allclose(Q @ np.triu(R), V[:, keep], atol=1e-12)


def test_nnls_matches_scipy():
    rng = np.random.default_rng(2)
    for _ in range(200):
        n, na = int(rng.integers(1, 8)), int(rng.integers(1, 10))
        r = int(rng.integers(1, min(n, na) + 1))
        M = rng.standard_normal((n, r)) @ rng.standard_normal((r, na))
        bvec = rng.standard_normal(n)
        lam, passive = _nnls(M, bvec)
        ref, rnorm = scipy.optimize.nnls(M, bvec)
        assert np.all(lam >= 0)
        assert np.linalg.norm(M @ lam - bvec) == pytest.approx(rnorm, rel=1e-9, abs=1e-9)
        assert passive.sum() <= np.linalg.matrix_rank(M)


def test_kkt_residuals_detects_wrong_points():
    P, q, G, h, A, b, xf = random_qp(3, 8, 12, 2)
    sol = solve_qp(P, q, G, h, A, b)
    assert max(kkt_residuals(P, q, G, h, A, b, sol.x, sol.y, sol.z)) < KKT_TOL
    primal, dual, comp = kkt_residuals(P, q, G, h, A, b, sol.x + 1e-3, sol.y, sol.z)
    assert dual > 1e-6
    primal, dual, comp = kkt_residuals(P, q, G, h, A, b, xf, sol.y, sol.z)
    assert max(primal, dual, comp) > 1e-6
    z_bad = sol.z.copy()
    z_bad[0] = -1.0
    assert kkt_residuals(P, q, G, h, A, b, sol.x, sol.y, z_bad)[1] >= 1.0


def test_equality_and_unconstrained_problems():
    rng = np.random.default_rng(4)
    n = 7
    M = rng.standard_normal((n, n))
    P = M @ M.T + np.eye(n)
    q = rng.standard_normal(n)
    sol = solve_qp(P, q)
    np.testing.assert_allclose(sol.x, -np.linalg.solve(P, q), atol=1e-12)
    A = rng.standard_normal((3, n))
    A = np.vstack([A, A[0] + A[1]])  # a redundant equality row
    b = A @ rng.standard_normal(n)
    sol = solve_qp(P, q, A=A, b=b)
    assert sol.found
    K = np.block([[P, A[:3].T], [A[:3], np.zeros((3, 3))]])
    ref = np.linalg.solve(K, np.concatenate([-q, b[:3]]))
    np.testing.assert_allclose(sol.x, ref[:n], atol=1e-10)
    assert_kkt(P, q, None, None, A, b, sol)


def test_result_fields_and_statuses():
    P, q, G, h, A, b, xf = random_qp(7, 10, 20, 1)
    res = solve_active_set(P, q, G, h, A, b, x0=xf)
    assert isinstance(res, ActiveSetResult)
    assert res.status in STATUSES
    assert res.z.shape == (20,) and np.all(res.z >= 0)
    assert res.y.shape == (1,)
    assert res.working_set.dtype.kind == "i"
    assert res.objective == pytest.approx(objective(P, q, res.x))
    assert res.changes == res.added + res.removed
    sol = solve_qp(P, q, G, h, A, b)
    assert set(sol.extras) >= {"status", "working_set", "iterations", "added", "removed"}


# ---------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------


def test_non_pd_and_non_symmetric_P():
    G = np.eye(2)
    h = np.ones(2)
    with pytest.raises(ValueError, match="positive definite"):
        solve_qp(np.diag([1.0, -1.0]), np.zeros(2), G, h)
    with pytest.raises(ValueError, match="positive definite"):
        solve_qp(np.zeros((2, 2)), np.zeros(2), G, h)
    with pytest.raises(ValueError, match="positive definite"):
        solve_active_set(np.diag([1.0, 0.0]), np.zeros(2), G, h, x0=np.zeros(2))
    with pytest.raises(ValueError, match="symmetric"):
        solve_qp(np.array([[1.0, 0.5], [0.0, 1.0]]), np.zeros(2), G, h)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(q=np.zeros(3)), "q"),
        (dict(G=np.eye(3)), "G"),
        (dict(h=np.ones(3)), "h"),
        (dict(A=np.ones((1, 3)), b=np.ones(1)), "A"),
        (dict(A=np.ones((1, 2)), b=np.ones(2)), "b"),
        (dict(lb=np.zeros(3)), "lb"),
        (dict(ub=np.zeros(1)), "ub"),
        (dict(P=np.eye(3)), "q"),
        (dict(P=np.ones(3)), "P"),
        (dict(h=None), "G and h"),
        (dict(initvals=np.zeros(3)), "initvals"),
        (dict(working_set=[7]), "working_set"),
    ],
)
def test_mismatched_shapes(kwargs, match):
    args = dict(P=np.eye(2), q=np.zeros(2), G=np.eye(2), h=np.ones(2))
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        solve_qp(**args)


@pytest.mark.parametrize("where", ["P", "q", "G", "h", "A", "b", "lb", "ub", "initvals"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nan_and_inf(where, bad):
    args = dict(
        P=np.eye(2),
        q=np.ones(2),
        G=np.eye(2),
        h=np.ones(2),
        A=np.ones((1, 2)),
        b=np.zeros(1),
        lb=-np.ones(2),
        ub=np.ones(2),
        initvals=np.zeros(2),
    )
    arr = np.array(args[where], dtype=float)
    arr.flat[0] = bad
    args[where] = arr
    if bad == np.inf and where in ("h", "ub"):
        sol = solve_qp(**args)  # +inf: that row is simply unconstrained
        assert sol.found
        assert_kkt(np.eye(2), np.ones(2), None, None, np.ones((1, 2)), np.zeros(1), sol)
        return
    with pytest.raises(ValueError):
        solve_qp(**args)


def test_infinite_rows_are_dropped_but_keep_their_number():
    P = np.eye(2)
    q = np.array([-3.0, -3.0])
    G = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    h = np.array([np.inf, 1.0, np.inf])
    lb = np.array([-np.inf, 0.0])
    ub = np.array([2.0, np.inf])
    sol = solve_qp(P, q, G, h, lb=lb, ub=ub)
    np.testing.assert_allclose(sol.x, [2.0, 1.0], atol=1e-12)
    # rows: G 0..2, lb 3..4, ub 5..6 -> active: G row 1 and ub of x0 (row 5)
    assert sorted(sol.extras["working_set"].tolist()) == [1, 5]
    assert sol.z.shape == (3,) and sol.z[0] == 0.0 and sol.z[2] == 0.0
    np.testing.assert_allclose(sol.z_box, [1.0, 0.0], atol=1e-12)
    # (qpsolvers' duality gap is NaN with infinite h, so check the two residuals)
    assert sol.primal_residual() < 1e-12 and sol.dual_residual() < 1e-12


def test_infeasible_start_is_never_optimal():
    P, q, G, h, A, b, xf = random_qp(9, 6, 10, 1)
    N = scipy.linalg.null_space(A)
    d = N @ (N.T @ G[0])  # keeps A x = b, increases G_0 x
    slack0 = h[0] - G[0] @ xf
    for excess in (1e-6, 1.0):  # inequality violated, equality satisfied
        x_bad = xf + (slack0 + excess) / (G[0] @ d) * d
        assert abs(A @ x_bad - b).max() < 1e-12 and G[0] @ x_bad - h[0] > 0.5 * excess
        sol = solve_qp(P, q, G, h, A, b, initvals=x_bad)
        assert sol.extras["status"] == "infeasible_start" and not sol.found
        np.testing.assert_array_equal(sol.x, x_bad)
        res = solve_active_set(P, q, G, h, A, b, x0=x_bad)
        assert res.status == "infeasible_start"
    # within tolerance is accepted
    x_ok = xf + (slack0 + 1e-11) / (G[0] @ d) * d
    assert solve_active_set(P, q, G, h, A, b, x0=x_ok).status == "optimal"
    # equality violated only
    x_eq = xf + 1e-6 * np.linalg.pinv(A)[:, 0]
    assert np.all(G @ x_eq < h)
    assert solve_active_set(P, q, G, h, A, b, x0=x_eq).status == "infeasible_start"
    assert solve_active_set(P, q, G, h, A, b, x0=np.full(6, np.nan)).status == "infeasible_start"
    assert (
        solve_active_set(P, q, None, None, x0=np.array([np.inf] * 6)).status == "infeasible_start"
    )


def test_infeasible_problem_via_phase1():
    P = np.eye(2)
    q = np.zeros(2)
    G = np.array([[1.0, 0.0], [-1.0, 0.0]])
    h = np.array([0.0, -1.0])  # x0 <= 0 and x0 >= 1
    sol = solve_qp(P, q, G, h)
    assert sol.extras["status"] == "infeasible" and sol.found is False and sol.x is None
    res = solve_active_set(P, q, G, h, x0=None)
    assert res.status == "infeasible"
    sol = solve_qp(P, q, lb=np.array([1.0, 0.0]), ub=np.array([0.0, 1.0]))
    assert sol.extras["status"] == "infeasible" and not sol.found
    sol = solve_qp(P, q, A=np.array([[1.0, 1.0], [1.0, 1.0]]), b=np.array([0.0, 1.0]))
    assert sol.extras["status"] == "infeasible" and not sol.found


@pytest.mark.parametrize("tiny", [0.0, 1e-300])
def test_singular_factor_is_never_optimal(tiny):
    """A (wrong) singular chol from the caller: status "singular", not "optimal"."""
    L = np.diag([1.0, tiny])
    for G, h in ((None, None), (np.eye(2), np.ones(2))):
        with np.errstate(all="ignore"):
            res = solve_active_set(None, np.ones(2), G, h, x0=np.zeros(2), chol=L)
        assert res.status == "singular"
    with np.errstate(all="ignore"):
        sol = solve_qp(np.eye(2), np.ones(2), np.eye(2), np.ones(2), chol=L, initvals=np.zeros(2))
    assert sol.extras["status"] == "singular" and not sol.found


def test_unknown_option_is_rejected():
    with pytest.raises(TypeError, match="unknown option"):
        solve_qp(np.eye(2), np.zeros(2), max_iters=3)


# ---------------------------------------------------------------------------
# the first subproblem on a guess (solve_equality, solve_working_set)
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("me", [0, 3])
def test_solve_equality_is_the_kkt_solution(me):
    """x, lambda of the Schur-complement solve agree with the full KKT system solved by LAPACK."""
    P, q, G, h, A, b, xf = random_qp(11, 20, 40, me)
    rows = np.array([1, 4, 9, 17], dtype=np.intp)
    C = G[rows] if A is None else np.vstack([A, G[rows]])
    d = h[rows] if A is None else np.concatenate([b, h[rows]])
    k = C.shape[0]
    K = np.block([[P, C.T], [C, np.zeros((k, k))]])
    sol = np.linalg.solve(K, np.concatenate([-q, d]))
    x, lam, dd = solve_equality(q, G, h, A, b, rows, np.linalg.inv(P))
    np.testing.assert_array_equal(dd, d)
    np.testing.assert_allclose(x, sol[:20], atol=1e-9)
    np.testing.assert_allclose(lam, sol[20:], atol=1e-8)
    # a repeated row: the Schur complement is singular
    assert solve_equality(q, G, h, A, b, np.array([1, 1], dtype=np.intp), np.linalg.inv(P)) is None


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("me", [0, 2])
def test_solve_working_set_accepts_the_optimal_active_set_and_nothing_else(seed, me):
    """With W = the active set it returns the optimum in one iteration; with one row more or less, None."""
    P, q, G, h, A, b, xf = random_qp(seed, 15, 40, me)
    ref = solve_active_set(P, q, G, h, A, b, x0=xf)
    assert ref.status == "optimal"
    act = np.sort(ref.working_set)
    assert act.size >= 1
    Hinv = np.linalg.inv(P)
    res = solve_working_set(q, G, h, A, b, working_set=act, hess_inv=Hinv)
    assert res is not None and res.status == "optimal"
    assert (res.iterations, res.added, res.removed) == (1, 0, 0)
    np.testing.assert_allclose(res.x, ref.x, atol=1e-9)
    np.testing.assert_allclose(res.z, ref.z, atol=1e-8)
    assert abs(res.objective - objective(P, q, res.x)) <= 1e-9 * max(1.0, abs(res.objective))
    assert max(kkt_residuals(P, q, G, h, A, b, res.x, res.y, res.z)) < KKT_TOL
    # a row missing (its multiplier is > 0): x_W violates it, or the rest is not optimal
    strong = act[np.argmax(ref.z[act])]
    assert solve_working_set(q, G, h, A, b, working_set=act[act != strong], hess_inv=Hinv) is None
    # an inactive row forced to hold: its multiplier is negative or another row is violated
    inactive = int(np.argmax(h - G @ ref.x))
    more = np.sort(np.append(act, inactive))
    assert solve_working_set(q, G, h, A, b, working_set=more, hess_inv=Hinv) is None


def test_solve_working_set_bad_input():
    P, q, G, h, A, b, xf = random_qp(3, 10, 20, 0)
    Hinv = np.linalg.inv(P)
    with pytest.raises(ValueError, match="out of range"):
        solve_working_set(q, G, h, working_set=[20], hess_inv=Hinv)
    with pytest.raises(ValueError, match="out of range"):
        solve_working_set(q, G, h, working_set=[-1], hess_inv=Hinv)
    assert solve_working_set(q, G, h, working_set=[2, 2], hess_inv=Hinv) is None  # dependent
    q_nan = q.copy()
    q_nan[0] = np.nan
    assert solve_working_set(q_nan, G, h, working_set=[], hess_inv=Hinv) is None
    # no rows: the unconstrained minimiser when it is feasible, else None
    xu = -np.linalg.solve(P, q)
    far = G @ xu + 1.0
    r = solve_working_set(q, G, far, working_set=[], hess_inv=Hinv)
    assert r is not None and np.allclose(r.x, xu) and not r.z.any()
    assert solve_working_set(q, G, G @ xu - 1.0, working_set=[], hess_inv=Hinv) is None


@pytest.mark.parametrize("seed", range(3))
def test_solve_qp_hess_inv_finishes_a_right_guess_without_an_initial_point(seed):
    """With hess_inv and the optimal active set, solve_qp needs no x0 and agrees with quadprog."""
    P, q, G, h, A, b, xf = random_qp(seed, 12, 30, 2)
    lb, ub = -3.0 * np.ones(12), 3.0 * np.ones(12)
    ref = quadprog_reference(P, q, G, h, A, b, lb, ub)
    cold = solve_qp(P, q, G, h, A, b, lb, ub)
    assert cold.found and cold.extras["phase1"] != "working_set"
    ws = cold.extras["working_set"]
    hot = solve_qp(P, q, G, h, A, b, lb, ub, working_set=ws, hess_inv=np.linalg.inv(P))
    assert hot.found and hot.extras["phase1"] == "working_set"
    assert (hot.extras["iterations"], hot.extras["added"], hot.extras["removed"]) == (1, 0, 0)
    np.testing.assert_allclose(hot.x, ref.x, atol=1e-7)
    np.testing.assert_allclose(hot.z, cold.z, atol=1e-8)
    np.testing.assert_allclose(hot.z_box, cold.z_box, atol=1e-8)
    assert sorted(hot.extras["working_set"].tolist()) == sorted(ws.tolist())
    # a wrong guess falls back to the method from a phase-1 point, same answer
    wrong = solve_qp(P, q, G, h, A, b, lb, ub, working_set=ws[:-1], hess_inv=np.linalg.inv(P))
    assert wrong.found and wrong.extras["phase1"] != "working_set"
    np.testing.assert_allclose(wrong.x, ref.x, atol=1e-7)
    with pytest.raises(ValueError, match="hess_inv"):
        solve_qp(P, q, G, h, hess_inv=np.eye(3))
