"""The equality-constrained subproblem and the first iteration on a guessed working set.

:func:`solve_working_set` is the first iteration of the method on a guessed
working set W, done before any initial point exists: the subproblem solution
x_W and its multipliers do not depend on x0, and when x_W is feasible with
non-negative multipliers it is the optimum (one iteration, no change).  Its
equality solve, :func:`solve_equality`, uses a precomputed P^{-1} through the
Schur complement ``S = C P^{-1} C'`` (Cholesky, LAPACK ``dposv``, whose pivots
decide, by the rule of :mod:`walkqp.solver.dependence`, whether W is independent).  A right
guess thus costs one equality solve, one product with G and a sign test; a
wrong one falls back to :func:`solve_active_set` from a feasible x0: from x_W
itself when only a multiplier is negative (:func:`first_iteration`), else from
the point of eq. (14).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from walkqp.solver.dependence import DEP_TOL, independent_pivots, threshold
from walkqp.solver.linalg import _ddot, _dposv
from walkqp.solver.result import ActiveSetResult


def solve_equality(
    q: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    A: np.ndarray | None,
    b: np.ndarray | None,
    rows: np.ndarray,
    hess_inv: np.ndarray,
    dep_tol: float = DEP_TOL,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    r"""One equality-constrained solve: ``min 1/2 x'Px + q'x  s.t.  C x = d``.

    C = [A; G_rows], d = [b; h_rows].  With P^{-1} given (precomputed, e.g.
    once per sampling sequence) the KKT system is solved through its Schur
    complement S = C P^{-1} C' (symmetric positive definite when the rows are
    independent), what solving (12) s.t. (13) costs once the active set is
    known (Section III-C):

        x_u = -P^{-1} q,   S lambda = C x_u - d,   x = x_u - P^{-1} C' lambda,

    so that ``P x + q + C' lambda = 0`` and ``C x = d``.  The products with
    P^{-1} are one matrix product ``[q'; C] P^{-1}`` (P^{-1} is read once) and
    S is factorised by LAPACK ``dposv``, S = U'U.  The rows are independent iff
    every pivot passes the rule of :mod:`walkqp.solver.dependence`:
    ``U_jj^2 > (dep_tol^2 + 64 eps) S_jj`` (U_jj^2 / S_jj is the squared relative
    distance of row j, in the metric of P^{-1}, to the span of the rows before it).
    dposv's own test (a pivot <= 0) is not enough: an exactly dependent row leaves
    a pivot of a few eps S_jj whose sign is rounding, and depends on the BLAS kernel.

    Parameters
    ----------
    q, G, h, A, b : the QP in qpsolvers' convention (A, b may be None).
    rows : (k,) intp array of rows of G (valid, non-negative indices).
    hess_inv : (n, n) symmetric P^{-1}, or (n/2, n/2): the diagonal block B of a
        P^{-1} = blockdiag(B, B) (two equal blocks, as the walking Hessian (12)
        has one per axis).  The product ``[q'; C] P^{-1}`` is then one product of
        the (2(k+1), n/2) matrix whose rows are the two halves of each row with
        B: half the multiply-adds, a quarter of the matrix read.
    dep_tol : float
        The relative-distance tolerance of the dependence rule (module
        :mod:`walkqp.solver.dependence`; the same default as every solver path).

    Returns
    -------
    (x, lambda, d) with lambda = [y; z_rows] in qpsolvers' sign convention
    and d = [b; h_rows], or None when the rows are dependent by the rule (S is
    not positive definite by a margin).
    """
    n = q.shape[0]
    me = 0 if A is None else A.shape[0]
    k = me + rows.shape[0]
    B = np.empty((k + 1, n))
    B[0] = q
    if me:
        B[1 : me + 1] = A
        d = np.concatenate((b, h.take(rows)))
    else:
        d = h.take(rows)
    G.take(rows, axis=0, out=B[me + 1 :])
    # ndarray.dot: the same BLAS call as @ with less overhead at these sizes
    if hess_inv.shape[0] == n:
        HB = B.dot(hess_inv)  # [x_n; C P^{-1}] with x_n = P^{-1} q = -x_u
    else:  # blockdiag(Hb, Hb): each row's halves [r^x, r^y] -> [r^x Hb, r^y Hb]
        half = hess_inv.shape[0]
        HB = B.reshape(2 * (k + 1), half).dot(hess_inv).reshape(k + 1, n)
    if not k:
        return -HB[0], np.empty(0), d
    M = B[1:].dot(HB.T)  # [C x_n | S]
    t = M[:, 0] + d  # = -(C x_u - d)
    S = M[:, 1:]
    U, mu, info = _dposv(S, t)  # mu = -lambda
    if info != 0:
        return None
    piv = U.diagonal()
    if not independent_pivots(piv * piv, S.diagonal(), threshold(dep_tol)).all():
        return None  # a row within the rounding floor (or dep_tol) of the span of those before
    x = HB[1:].T.dot(mu)
    x -= HB[0]
    np.negative(mu, out=mu)
    return x, mu, d


def solve_working_set(
    q: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    A: np.ndarray | None = None,
    b: np.ndarray | None = None,
    *,
    working_set: Any,
    hess_inv: np.ndarray,
    feas_tol: float = 1e-9,
    dual_tol: float = 1e-10,
    dep_tol: float = DEP_TOL,
) -> ActiveSetResult | None:
    """The optimum if ``working_set`` is the optimal active set, else None.

    :func:`first_iteration` without its feasible start (see there).
    """
    return first_iteration(
        q, G, h, A, b, working_set=working_set, hess_inv=hess_inv, feas_tol=feas_tol,
        dual_tol=dual_tol, dep_tol=dep_tol,
    )[0]  # fmt: skip


def first_iteration(
    q: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    A: np.ndarray | None = None,
    b: np.ndarray | None = None,
    *,
    working_set: Any,
    hess_inv: np.ndarray,
    feas_tol: float = 1e-9,
    dual_tol: float = 1e-10,
    dep_tol: float = DEP_TOL,
) -> tuple[ActiveSetResult | None, np.ndarray | None]:
    r"""The first iteration on a guessed working set W: the optimum if W is optimal, and
    else x_W as a start when only a multiplier rules it out.

    The first iteration of the primal active-set method from any feasible x0
    on which the rows of W are active solves the equality-constrained
    subproblem on W (:func:`solve_equality`); if its solution x_W is
    feasible, the step is the full step (alpha = 1) and, if its multipliers
    are non-negative, the method stops there.  x_W and its multipliers do
    not depend on x0, so this test needs no initial point: x_W is returned
    as optimal (one iteration, no active-set change) iff

    * ``G x_W - h <= feas_tol`` on every row (primal feasibility),
    * ``G_i x_W - h_i >= -feas_tol`` on the rows of W and
      ``|A x_W - b| <= feas_tol max(1, ||b||_inf)`` (the working rows hold:
      this also rejects an inaccurate solve of nearly dependent rows),
    * ``lambda_i >= -dual_tol * max(1, ||lambda||_inf)`` on the rows of W;

    then (x_W, lambda) satisfies the KKT conditions (stationarity holds by
    construction) and, P being positive definite, x_W is the unique
    minimiser.  This is how a right guess (Section III-C) finishes without
    the feasible point of III-D, which only the following iterations need.

    When only the multipliers fail (x_W feasible, the rows of W and the
    equalities hold, some lambda_i < 0), x_W is itself a point as III-D asks
    for: feasible, with every guessed row active.  It is returned as the
    start, and the method goes on from (x_W, W), where its next step is the
    removal of the most negative multiplier's row: the point of eq. (14),
    which the same first step would only lead back to x_W from, is not
    needed.

    Parameters
    ----------
    q, G, h, A, b :
        The QP as in :func:`solve_active_set` (G and h required).
    working_set : sequence of int
        Candidate active inequality rows.  A repeated or dependent row (by the
        rule of :mod:`walkqp.solver.dependence`) makes the answer None.
    hess_inv : (n, n) array, or its (n/2, n/2) block
        P^{-1}, precomputed (the paper pre-factorises H off-line); see
        :func:`solve_equality` for the block form.
    feas_tol, dual_tol, dep_tol : float
        As in :func:`solve_active_set`.

    Returns
    -------
    (result, start): result an ActiveSetResult with status ``"optimal"``, or
    None when W is not the optimal active set (or the test could not be made
    reliably); start is x_W when it is a feasible point on W whose only
    failure is a negative multiplier, else None.
    """
    m = G.shape[0]
    W = np.asarray(working_set, dtype=np.intp)
    if W.ndim != 1:
        W = W.reshape(-1)
    wl = W.tolist()  # k is small: Python's min/max cost less than numpy reductions
    if wl and (min(wl) < 0 or max(wl) >= m):
        raise ValueError(f"working_set index out of range [0, {m})")
    me = 0 if A is None else A.shape[0]
    if me + len(wl) > q.shape[0]:
        return None, None  # more rows than variables: dependent
    sol = solve_equality(q, G, h, A, b, W, hess_inv, dep_tol)
    if sol is None:
        return None, None
    x, lam, d = sol
    if m:
        g = G.dot(x)
        g -= h
        # argmax is the cheap reduction here (a NaN is its own first maximum)
        if not g[g.argmax()] <= feas_tol:
            return None, None  # x_W infeasible (or not finite): a row blocks the first step
        if wl and not min(g.take(W).tolist()) >= -feas_tol:
            return None, None  # a working row does not hold: inaccurate solve
    elif not math.isfinite(float(x.sum())):
        return None, None
    if me and not float(np.abs(A.dot(x) - b).max()) <= feas_tol * max(1.0, float(np.abs(b).max())):
        return None, None
    ll = lam.tolist()
    worst = -min(ll[me:]) if wl else 0.0  # most negative inequality multiplier, negated
    if worst > 0.0 and worst > dual_tol * max(max(ll), -min(ll), 1.0):
        return None, x  # a negative multiplier: W is not optimal, x_W a feasible start on it
    z = np.zeros(m)
    if wl:
        lz = lam[me:]
        if worst > 0.0:
            np.maximum(lz, 0.0, out=lz)  # within dual_tol of 0
        z[W] = lz
    # 1/2 x'Px + q'x with P x = -q - C'lambda and C x = d
    obj = 0.5 * (_ddot(q, x) - _ddot(lam, d)) if len(ll) else 0.5 * _ddot(q, x)
    return ActiveSetResult(x, lam[:me] if me else None, z, obj, "optimal", W, 1, 0, 0), None
