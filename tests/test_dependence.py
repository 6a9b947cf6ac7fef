"""The dependence rule (walkqp.solver.dependence) on every path, without rounding luck.

Rows are built at a known relative distance from the span of the rows before
them, in the metric of P^-1 (the rule's quantity): exactly dependent (repeated,
opposite, a combination), dependent up to a few ulps or 1e-12 relative, all
refused; at relative distance 1e-6 (70 times the rule's floor in the square),
accepted.  Those distances are far from the threshold (about 1.2e-7) compared
with the rounding of any BLAS kernel (a few eps), so the verdicts hold under
every OpenBLAS kernel (``make test-kernels``).  The paths: the dense Schur
complement (solve_equality / solve_working_set, full and block P^-1), the
QR-updated method (its initial working set and a row a step would add), and
the compiled kernels (first subproblem, start, blocking-row test) on rows in the
walking structure, which must reach the dense path's verdict.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.linalg import block_diag, cho_solve

from walkqp.solver import compiled, solve_active_set, solve_equality, solve_working_set, structured
from walkqp.solver.dependence import DEP_FLOOR, DEP_TOL, independent, threshold
from walkqp.solver.linalg import _qr_columns

EPS = float(np.finfo(float).eps)
REFUSED = ["repeat", "opposite", "combination", "ulps", "1e-12"]
ACCEPTED = ["1e-6", "1e-3"]


def test_the_rule_and_its_threshold():
    assert threshold() == pytest.approx(DEP_TOL**2 + 64 * EPS, rel=1e-15)
    assert DEP_FLOOR == 64 * EPS
    thr = threshold(0.0)
    assert not independent(0.0, 1.0, thr)  # exactly dependent
    assert not independent(10 * EPS, 1.0, thr)  # rounding
    assert independent(1e-12, 1.0, thr)  # relative distance 1e-6
    assert not independent(float("nan"), 1.0, thr)
    assert not independent(0.0, 0.0, thr)  # a zero row
    assert not independent(0.5, 1.0, threshold(0.8))  # dep_tol above the floor decides
    with pytest.raises(ValueError, match="dep_tol"):
        threshold(-1.0)


# ---------------------------------------------------------------------------
# dense: a random strictly convex QP, rows built in the metric of P^-1
# ---------------------------------------------------------------------------


def _ulps(a: np.ndarray, rng: np.random.Generator, most: int = 4) -> np.ndarray:
    """a with every entry moved by 1..most ulps, each in a random direction."""
    out = a.copy()
    for i in range(out.size):
        to = np.inf if rng.random() < 0.5 else -np.inf
        for _ in range(int(rng.integers(1, most + 1))):
            out.flat[i] = np.nextafter(out.flat[i], to)
    return out


def dense_rows(kind: str, seed: int, n: int = 20, k: int = 4):
    """(P, L, q, C): k independent rows, then one more of the given kind.

    In ``u = L'x`` (P = L L') a row c is ``v = L^-1 c'`` and the rule's relative distance
    is the Euclidean one of v to the span of the previous v's; the last row is built
    there: in the span (exact kinds), then moved by ``rho ||v||`` orthogonally to it.
    """
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((n, n))
    P = M @ M.T / n + np.eye(n)
    L = np.linalg.cholesky(P)
    q = rng.standard_normal(n)
    V = rng.standard_normal((n, k))
    C = (L @ V).T  # rows c_i' = L v_i
    coef = rng.standard_normal(k)
    if kind == "repeat":
        last = C[1].copy()
    elif kind == "opposite":
        last = -C[2]
    elif kind == "combination":
        last = coef @ C
    elif kind == "ulps":
        last = _ulps(C[1], rng)
    else:
        rho = float(kind)
        v = V @ coef
        Qv, _ = np.linalg.qr(V)
        g = rng.standard_normal(n)
        u = g - Qv @ (Qv.T @ g)
        u /= np.linalg.norm(u)
        last = L @ (v + rho * np.linalg.norm(v) * u)
    return P, L, q, np.vstack([C, last])


def _hinv(L: np.ndarray) -> np.ndarray:
    Hi = cho_solve((L, True), np.eye(L.shape[0]))
    return 0.5 * (Hi + Hi.T)


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("kind", REFUSED + ACCEPTED)
def test_solve_equality_refuses_dependent_rows_and_accepts_near_ones(kind, seed):
    P, L, q, C = dense_rows(kind, seed)
    k = C.shape[0]
    rows = np.arange(k, dtype=np.intp)
    h = C @ np.random.default_rng(seed).standard_normal(C.shape[1])  # consistent: C x = h
    sol = solve_equality(q, C, h, None, None, rows, _hinv(L))
    if kind in REFUSED:
        assert sol is None
        assert solve_working_set(q, C, h, working_set=rows, hess_inv=_hinv(L)) is None
    else:
        assert sol is not None
        x, lam, _ = sol
        np.testing.assert_allclose(C @ x, h, atol=1e-6 * max(1.0, np.abs(h).max()))
        np.testing.assert_allclose(P @ x + q + C.T @ lam, 0.0, atol=1e-6 * np.abs(lam).max())


@pytest.mark.parametrize("me", [0, 3])
def test_solve_equality_refuses_the_repeated_row_of_issue_22(me):
    """The case that failed on the AMD EPYC (and under OPENBLAS_CORETYPE=Haswell, Zen,
    Sandybridge) when dposv's info alone decided: rows [1, 1] of a random QP."""
    rng = np.random.default_rng(11)
    n, m = 20, 40
    M = rng.standard_normal((n, n))
    P = M @ M.T + 0.1 * np.eye(n)
    q = 5.0 * rng.standard_normal(n)
    G = rng.standard_normal((m, n))
    xf = rng.standard_normal(n)
    h = G @ xf + rng.exponential(0.5, m) + 1e-3
    A = rng.standard_normal((me, n)) if me else None
    b = A @ xf if me else None
    Hi = np.linalg.inv(P)
    for rows in ([1, 1], [4, 9, 4], [17, 3, 17, 5]):
        assert solve_equality(q, G, h, A, b, np.array(rows, dtype=np.intp), Hi) is None


@pytest.mark.parametrize("seed", range(8))
def test_repeated_rows_are_refused_whatever_the_rounding(seed):
    """Many repeated rows of random QPs (the pivot of each is rounding: a few eps, either sign)."""
    rng = np.random.default_rng(100 + seed)
    for n in (6, 20, 45):
        M = rng.standard_normal((n, n))
        P = M @ M.T + 0.1 * np.eye(n)
        Hi = np.linalg.inv(P)
        G = rng.standard_normal((3 * n, n))
        h = np.ones(3 * n)
        q = rng.standard_normal(n)
        for _ in range(5):
            k = int(rng.integers(1, n // 2))
            rows = rng.choice(3 * n, k, replace=False)
            rows = np.insert(rows, int(rng.integers(1, k + 1)), rows[int(rng.integers(k))])
            assert solve_equality(q, G, h, None, None, rows.astype(np.intp), Hi) is None


@pytest.mark.parametrize("kind", REFUSED + ACCEPTED)
def test_block_hess_inv_takes_the_same_verdict(kind):
    """P = blockdiag(H1, H1) given by its block (solve_equality's block form)."""
    P1, L1, _, C1 = dense_rows(kind, 3, n=10, k=3)
    N = C1.shape[1]
    rng = np.random.default_rng(3)
    # rows [w_x c, w_y c] of the two axes: in the metric the angle of the normals adds
    # nothing when every row has the same normal, so the verdict is C1's
    a = np.array([0.6, 0.8])
    C = np.hstack([a[0] * C1, a[1] * C1])
    q = rng.standard_normal(2 * N)
    h = np.zeros(C.shape[0])
    rows = np.arange(C.shape[0], dtype=np.intp)
    Hb = _hinv(L1)
    full = solve_equality(q, C, h, None, None, rows, block_diag(Hb, Hb))
    block = solve_equality(q, C, h, None, None, rows, Hb)
    assert (full is None) == (block is None) == (kind in REFUSED)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("kind", REFUSED + ACCEPTED)
def test_qr_method_initial_working_set(kind, seed):
    """The QR-updated method's initial W (dgeqrf, _qr_columns): the last row is dropped iff
    dependent; max_iter=0 returns W as admitted."""
    P, L, q, C = dense_rows(kind, seed)
    k = C.shape[0]
    V = np.linalg.solve(L, C.T)
    _, _, keep = _qr_columns(np.asfortranarray(V), DEP_TOL)
    expect = k - 1 if kind in REFUSED else k
    assert (k if keep is None else int(keep.sum())) == expect
    if keep is not None:
        assert not keep[-1] and keep[:-1].all()
    x0 = np.zeros(C.shape[1])
    res = solve_active_set(P, q, C, np.zeros(k), x0=x0, working_set=range(k), max_iter=0)
    assert len(res.working_set) == expect
    assert (k - 1 in set(res.working_set.tolist())) == (kind in ACCEPTED)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("rho", [1e-12, 1e-9, 1e-6, 1e-4])
def test_qr_method_refuses_a_dependent_blocking_row(rho, seed):
    """A row a step would add (the CGS2 test): c2 at relative distance rho from W = {c1},
    blocking the step to x_W halfway; added iff rho is above the rule's threshold."""
    rng = np.random.default_rng(seed)
    n = 8
    M = rng.standard_normal((n, n))
    P = M @ M.T / n + np.eye(n)
    L = np.linalg.cholesky(P)
    q = 3.0 * rng.standard_normal(n)
    v1 = rng.standard_normal(n)
    c1 = L @ v1
    x_w, _, _ = solve_equality(
        q, c1[None, :], np.zeros(1), None, None, np.zeros(1, np.intp), _hinv(L)
    )
    pu = L.T @ x_w  # the step in u = L'x, orthogonal to v1
    u = pu / np.linalg.norm(pu)
    v2 = np.linalg.norm(v1) * (np.sqrt(1.0 - rho * rho) * v1 / np.linalg.norm(v1) + rho * u)
    c2 = L @ v2
    G = np.vstack([c1, c2])
    h = np.array([0.0, 0.5 * float(c2 @ x_w)])  # c2 blocks at alpha = 1/2
    res = solve_active_set(P, q, G, h, x0=np.zeros(n), working_set=[0], max_iter=1)
    added = 1 in res.working_set.tolist()
    assert added == (rho * rho > threshold()), (rho, res.working_set)


# ---------------------------------------------------------------------------
# compiled: rows in the walking structure (a sample's two normals), same verdicts
# ---------------------------------------------------------------------------


def _normals(kind: str) -> np.ndarray:
    """Two unit normals at one sample: their rows' relative distance is sin(angle)."""
    phi = 0.3
    a = np.array([np.cos(phi), np.sin(phi)])
    if kind == "repeat":
        b = a.copy()
    elif kind == "opposite":
        b = -a
    elif kind == "combination":
        b = 2.5 * a
    elif kind == "ulps":
        b = _ulps(a, np.random.default_rng(1))
    else:
        t = float(kind)
        b = np.array([np.cos(phi + t), np.sin(phi + t)])
    return np.ascontiguousarray(np.vstack([a, b]))


@pytest.fixture(scope="module")
def window(rollouts):
    return rollouts("nominal").windows[10].qp


@pytest.mark.parametrize("kind", REFUSED + ACCEPTED)
def test_compiled_paths_take_the_dense_verdict(window, kind):
    qp = window
    st, pre = qp.structure, qp.precomputed
    B, R, Q = pre.Hinv_block, pre.Pzu_Hinv, pre.Pzu_Hinv_Pzu
    N = B.shape[0]
    nrm = _normals(kind)
    ks = np.array([N // 2, N // 2], dtype=np.int64)
    struct = SimpleNamespace(row_sample=ks, normals=nrm, Pzu=st.Pzu)
    q = np.ascontiguousarray(qp.q)
    h = np.zeros(2)
    W = np.array([0, 1], dtype=np.intp)
    refused = kind in REFUSED
    # dense: G rows [a_x Pzu_k, a_y Pzu_k], P^-1 = blockdiag(B, B)
    Pk = st.Pzu[N // 2]
    G = np.vstack([np.concatenate([n[0] * Pk, n[1] * Pk]) for n in nrm])
    assert (solve_equality(q, G, h, None, None, W, B) is None) == refused
    # compiled first subproblem (the guess path)
    code = compiled.first_subproblem(q, h, None, 0, struct, pre, W, check=False)[0]
    assert (code == compiled.SINGULAR) == refused
    assert code in (compiled.SINGULAR, compiled.OPTIMAL)
    # structured: the blocking-row test (a fresh factor of S_W, then the appended row)
    thr = threshold(DEP_TOL)
    S, wx, wy, idx = np.empty((3, 3)), np.empty(3), np.empty(3), np.empty(3, np.int64)
    Wk = np.array([0, 0, 0], dtype=np.intp)
    ok = structured._independent(B, R, Q, ks, nrm, Wk, 1, 0, 1, thr, S, wx, wy, idx)
    assert ok == (not refused)
    # structured: the start (W0 from a guess of both rows, active at x0 = 0)
    res = structured.solve_structured(
        q, h, None, 0, struct, pre, x0=np.zeros(2 * N), working_set=W, max_iter=0
    )
    assert res.working_set.tolist() == ([0] if refused else [0, 1])
    # the dense QR method's start on the same rows
    P = block_diag(pre.H_block, pre.H_block)
    res_d = solve_active_set(P, q, G, h, x0=np.zeros(2 * N), working_set=W, max_iter=0)
    assert res_d.working_set.tolist() == res.working_set.tolist()
