r"""The first subproblem of a free-footstep window in its row structure (no dense G).

A free-step window (:mod:`walkqp.mpc.freesteps`) has x = [U^x; U^y; F^x; F^y]
and two kinds of rows, both of the form

    ZMP row r:        a_r . (z_{k_r} - f_{j_r})  <= h_r     z_k = Pzs_k x_hat + Pzu_k U
    kinematic row r:  a_r . (F_{j_r} - f_{p_r})  <= h_r

(f_j = F_j for a free step, 0 for a placed foot, whose position is in h_r).
With P = L L' (``qp.precomputed.chol``) and u = L' x the subproblem on a
working set W, ``min 1/2 x'Px + q'x  s.t.  C x = d``, is

    min 1/2 |u|^2 + w'u  s.t.  M u = d,     w = L^-1 q,   M = C L^-T,

solved by ``S = M M'`` (the Schur complement C P^-1 C' of
:func:`walkqp.solver.equality.solve_equality`), ``S mu = M w + d`` (LAPACK
``dposv``), ``u = M' mu - w``, ``x = L^-T u`` and the multipliers
``lambda = -mu`` (``P x + q + C' lambda = 0``).  A row of M is not a row of the
dense ``G L^-T`` (O(n^2) each) but, with the per-sequence tables of
:class:`walkqp.mpc.freesteps.FreeStepData` ``ZL = [Pzu 0 0 0] L^-T, [0 Pzu 0 0] L^-T``
and ``FL`` (the rows of L^-T of the step variables),

    M_r = [ZMP] (a_x ZL_x[k_r] + a_y ZL_y[k_r]) + a_x (FL_x[j+] - FL_x[j-]) + a_y (FL_y[j+] - FL_y[j-])

(O(n) per row).  Independence is the rule of :mod:`walkqp.solver.dependence`
on the pivots of S.  The optimality test is :func:`walkqp.solver.equality.first_iteration`'s,
with the same tolerances: G x - h <= feas_tol on every row, G_W x - h_W >=
-feas_tol, lambda >= -dual_tol max(1, |lambda|_inf); G x is computed in the
structure (``Pzu [U^x U^y]`` once, a gather by sample and step, a dot with
the normals).  When the set is optimal, one step of iterative refinement on
the KKT system keeps the active rows to rounding (the multipliers reach 1e4,
so the duality gap |sum z_i (h_i - G_i x)| needs them to ~1e-14):
``r = d - C x``, ``delta = S^-1 r`` with the same factor, ``u += M' delta``,
``lambda -= delta`` (stationarity holds by construction, and now C x = d to
rounding).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from walkqp.solver.compiled import _chol_solve, _cholesky
from walkqp.solver.dependence import DEP_TOL, threshold

#: the kernel's verdicts: optimal; x_W feasible but a multiplier negative (a start);
#: x_W infeasible (or a working row off); the rows dependent by the rule
OPTIMAL, NEGATIVE, INFEASIBLE, SINGULAR = 0, 1, 2, 3
_ROW_ZMP = 0
#: reassociation and contraction for the dot products, but NaN and inf keep their meaning
_FAST = {"reassoc", "contract", "nsz", "arcp"}


@dataclass(frozen=True)
class FreeRows:
    """The rows of a free-step window as the kernel reads them (module docstring).

    ``zmp`` (m,) 1.0 on a ZMP row, 0.0 on a kinematic row; ``normals`` (m, 2);
    ``sample`` (m,) k_r; ``plus``, ``minus`` (m,) the step j+ (+a) and j- (-a) of
    each row, m_f for none (the zero row of ``FL``).
    """

    zmp: np.ndarray
    normals: np.ndarray
    sample: np.ndarray
    plus: np.ndarray
    minus: np.ndarray


def free_rows(qp) -> FreeRows:  # noqa: ANN001 (a WindowQP of walkqp.mpc.freesteps)
    """The :class:`FreeRows` of ``qp`` from its layout (row kind, foot, sample, normal)
    and its plan (the foot each step steps from), with no loop over the rows."""
    lay = qp.layout
    steps = lay.step_foot
    m_f = len(steps)
    feet = lay.row_foot
    var = np.full(feet.shape[0], m_f, dtype=np.intp)
    prev_var = np.full(m_f + 1, m_f, dtype=np.intp)
    prev_of = qp.geometry.prev_of
    for j, f in enumerate(steps):
        var[feet == f] = j
        p = prev_of.get(f)
        if p in steps:
            prev_var[j] = steps.index(p)
    zmp = lay.row_kind == _ROW_ZMP
    return FreeRows(
        zmp=zmp.astype(float),
        normals=lay.row_normal,
        sample=lay.row_sample,
        plus=np.where(zmp, m_f, var),
        minus=np.where(zmp, var, prev_var[var]),
    )


def row_products(qp, rows: FreeRows, x: np.ndarray) -> np.ndarray:  # noqa: ANN001
    """G x for every row, in the structure: ``a . (zmp z_k + F_{j+} - F_{j-})`` with
    ``z_k = Pzu_k U`` (the state part Pzs x_hat is in h)."""
    d = qp.precomputed
    N, m_f = d.N, d.n_steps
    Z = d.pred.Pzu @ x[: 2 * N].reshape(2, N).T  # (N, 2)
    F = np.zeros((m_f + 1, 2))
    F[:m_f, 0] = x[2 * N : 2 * N + m_f]
    F[:m_f, 1] = x[2 * N + m_f :]
    pos = Z[rows.sample] * rows.zmp[:, None]
    pos += F[rows.plus]
    pos -= F[rows.minus]
    return np.einsum("ij,ij->i", rows.normals, pos)


@njit(cache=True, nogil=True, fastmath=_FAST)
def _free_first(
    q,
    h,
    Linv,
    ZL,
    FL,
    Pzu,
    kind,
    foot,
    sample,
    nrm,
    steps,
    prev_of,
    W,
    feas_tol,
    dual_tol,
    thr,
    check,
    refine,
):  # noqa: ANN001, ANN202
    """The kernel of :func:`solve_free_working_set` (module docstring), compiled.

    ``prev_of[f]``: the foot that foot f steps from (-1: none).  Returns (code, x,
    lambda, z, objective)."""
    n = q.shape[0]
    m = h.shape[0]
    k = W.shape[0]
    N = Pzu.shape[0]
    m_f = steps.shape[0]
    ZLx, ZLy, FLx, FLy = ZL[0], ZL[1], FL[0], FL[1]
    prev_var = np.full(m_f + 1, m_f, np.int64)
    for j in range(m_f):
        p = prev_of[steps[j]]
        for i in range(m_f):
            if steps[i] == p:
                prev_var[j] = i
    # each row's steps j+ / j- (m_f: none) and its ZMP flag
    plus = np.empty(m, np.int64)
    minus = np.empty(m, np.int64)
    for r in range(m):
        v = m_f
        for j in range(m_f):
            if steps[j] == foot[r]:
                v = j
        if kind[r] == 0:
            plus[r] = m_f
            minus[r] = v
        else:
            plus[r] = v
            minus[r] = prev_var[v]
    # w = L^-1 q (L^-1 lower triangular)
    w = np.zeros(n)
    for i in range(n):
        a = 0.0
        for j in range(i + 1):
            a += Linv[i, j] * q[j]
        w[i] = a
    # M = C L^-T, t = M w + d
    M = np.zeros((k, n))
    t = np.empty(k)
    for i in range(k):
        r = W[i]
        ax, ay = nrm[r, 0], nrm[r, 1]
        Mi = M[i]
        if kind[r] == 0:
            ks = sample[r]
            for c in range(n):
                Mi[c] = ax * ZLx[ks, c] + ay * ZLy[ks, c]
        jp, jm = plus[r], minus[r]
        for c in range(n):
            Mi[c] += ax * (FLx[jp, c] - FLx[jm, c]) + ay * (FLy[jp, c] - FLy[jm, c])
        a = h[r]
        for c in range(n):
            a += Mi[c] * w[c]
        t[i] = a
    S = np.empty((k, k))
    for i in range(k):
        for j in range(i + 1):
            a = 0.0
            for c in range(n):
                a += M[i, c] * M[j, c]
            S[i, j] = a
    lam = np.empty(k)
    x = np.zeros(n)
    g = np.empty(m)
    z = np.zeros(m)
    if not _cholesky(S, k, thr):
        return SINGULAR, x, lam, z, np.nan
    mu = t.copy()
    _chol_solve(S, k, mu)
    u = -w
    for i in range(k):
        for c in range(n):
            u[c] += M[i, c] * mu[i]
        lam[i] = -mu[i]
    _lt_product(Linv, u, x)
    _rows(x, h, Pzu, kind, sample, nrm, plus, minus, N, m_f, g)
    if check:
        for r in range(m):
            if not g[r] <= feas_tol:  # a row blocks the first step (or x is not finite)
                return INFEASIBLE, x, lam, z, np.nan
        for i in range(k):
            if not g[W[i]] >= -feas_tol:
                return INFEASIBLE, x, lam, z, np.nan
        if k:
            neg, big = 0.0, 1.0
            for i in range(k):
                neg = max(neg, -lam[i])
                big = max(big, abs(lam[i]))
            if neg > 0.0 and neg > dual_tol * big:
                return NEGATIVE, x, lam, z, np.nan
    if refine and k:
        delta = np.empty(k)
        for i in range(k):
            delta[i] = -g[W[i]]  # d - C x
        _chol_solve(S, k, delta)
        for i in range(k):
            lam[i] -= delta[i]
            for c in range(n):
                u[c] += M[i, c] * delta[i]
        _lt_product(Linv, u, x)
    # z on the working rows (a multiplier within dual_tol of 0 is 0 when checked);
    # 1/2 x'Px + q'x = 1/2 (q'x - lambda'd) with P x = -q - C'lambda and C x = d
    obj = 0.0
    for c in range(n):
        obj += q[c] * x[c]
    for i in range(k):
        obj -= lam[i] * h[W[i]]
        z[W[i]] = max(lam[i], 0.0) if check else lam[i]
    return OPTIMAL, x, lam, z, 0.5 * obj


@njit(cache=True, nogil=True, fastmath=_FAST)
def _lt_product(Linv, u, x):  # noqa: ANN001, ANN202
    """x = L^-T u (L^-1 lower triangular, read by rows)."""
    x[:] = 0.0
    for i in range(u.shape[0]):
        ui = u[i]
        for j in range(i + 1):
            x[j] += Linv[i, j] * ui


@njit(cache=True, nogil=True, fastmath=_FAST)
def _rows(x, h, Pzu, kind, sample, nrm, plus, minus, N, m_f, g):  # noqa: ANN001, ANN202
    """g = G x - h in the structure: Z = Pzu [U^x U^y] (Pzu lower triangular)."""
    Zx = np.empty(N)
    Zy = np.empty(N)
    for i in range(N):
        a = 0.0
        b = 0.0
        for j in range(i + 1):
            a += Pzu[i, j] * x[j]
            b += Pzu[i, j] * x[N + j]
        Zx[i] = a
        Zy[i] = b
    Fx = np.zeros(m_f + 1)
    Fy = np.zeros(m_f + 1)
    for j in range(m_f):
        Fx[j] = x[2 * N + j]
        Fy[j] = x[2 * N + m_f + j]
    for r in range(h.shape[0]):
        px = Fx[plus[r]] - Fx[minus[r]]
        py = Fy[plus[r]] - Fy[minus[r]]
        if kind[r] == 0:
            px += Zx[sample[r]]
            py += Zy[sample[r]]
        g[r] = nrm[r, 0] * px + nrm[r, 1] * py - h[r]


@dataclass(frozen=True)
class FreeSolve:
    """The kernel's answer: ``code`` (OPTIMAL, NEGATIVE, INFEASIBLE, SINGULAR); x and
    the multipliers of W (None when SINGULAR); z (m,) and the objective when OPTIMAL."""

    code: int
    x: np.ndarray | None
    lam: np.ndarray | None
    z: np.ndarray | None = None
    obj: float = float("nan")


def solve_free_working_set(
    qp,  # noqa: ANN001 (a WindowQP of walkqp.mpc.freesteps)
    working_set: np.ndarray,
    *,
    feas_tol: float = 1e-9,
    dual_tol: float = 1e-10,
    dep_tol: float = DEP_TOL,
    check: bool = True,
    refine: bool = True,
) -> FreeSolve:
    """The first subproblem on ``working_set`` of a free-step window, in its structure.

    ``check=False``: the bare equality solve (the floor), refined, without the
    tests (OPTIMAL unless SINGULAR).  See the module docstring for the math and
    :func:`walkqp.solver.equality.first_iteration` for the verdicts, which
    this follows with the same tolerances.
    """
    W = np.asarray(working_set, dtype=np.intp).reshape(-1)
    m = qp.h.shape[0]
    if W.shape[0]:
        wl = W.tolist()
        if min(wl) < 0 or max(wl) >= m:
            raise ValueError(f"working_set index out of range [0, {m})")
        if len(wl) > qp.q.shape[0]:
            return FreeSolve(SINGULAR, None, None)
    d = qp.precomputed
    lay = qp.layout
    code, x, lam, z, obj = _free_first(
        qp.q, qp.h, d.chol_inv, d.ZL, d.FL, d.pred.Pzu, lay.row_kind, lay.row_foot,
        lay.row_sample, lay.row_normal, np.array(lay.step_foot, dtype=np.int64),
        qp.geometry.prev_array, W, feas_tol, dual_tol, threshold(dep_tol), check, refine,
    )  # fmt: skip
    if code == SINGULAR:
        return FreeSolve(SINGULAR, None, None)
    if code != OPTIMAL:
        return FreeSolve(code, x, lam)
    return FreeSolve(OPTIMAL, x, lam, z, obj)
