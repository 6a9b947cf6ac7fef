r"""The first subproblem of a free-footstep window in its row structure (no dense G).

A free-step window (:mod:`walkqp.mpc.freesteps`) has x = [U^x; U^y; F^x; F^y]
and two kinds of rows, both of the form

    ZMP row r:        a_r . (z_{k_r} - f_{j_r})  <= h_r     z_k = Pzs_k x_hat + Pzu_k U
    kinematic row r:  a_r . (F_{j_r} - f_{p_r})  <= h_r

(f_j = F_j for a free step, 0 for a placed foot, whose position is in h_r).
P is one block for both axes, ``P = blockdiag(P_a, P_a)`` in the order [U^x,
F^x, U^y, F^y] (:func:`walkqp.mpc.freesteps.free_hessian`: the objective weighs
the axes alike and couples them nowhere), so a row is ``a_r E_r`` per axis,

    E_r = zmp_r [Pzu_{k_r}, 0] + e_{N+j+} - e_{N+j-}        (an (N + m_f)-vector)

(j+ / j- the step it adds / subtracts, none for a ZMP row's j+ or a placed
foot).  The range-space solve of :func:`walkqp.solver.equality.solve_equality`
on a working set W, ``min 1/2 x'Px + q'x  s.t.  C x = d``,

    x_n = P^-1 q,   S mu = C x_n + d,   x = -x_n + P^-1 C' mu,   lambda = -mu,

then needs no product with a dense C or P^-1.  With ``B = P_a^-1`` and the
tables of :class:`walkqp.mpc.freesteps.FreeStepData` (``ZD = [Pzu 0] B``,
``QZ = Pzu B_UU Pzu'``, ``FD`` / ``ZF`` / ``FF`` the step rows, columns and block
of B and ZD, zero for "no step"), found once per (sequence, step pattern):

* ``S_cd = (a_c . a_d) E_c B E_d'``, each a sum of O(1) table entries
  (``QZ[k_c, k_d]`` for two ZMP rows, ``ZF`` across kinds, ``FF`` for the steps);
* ``x_n = B [q^x_U, q^x_F]`` and the same for y: one (N + m_f)-square product per axis;
* ``C_c x_n = a_c . (zmp_c Pzu_{k_c} U_n + F_n[j+] - F_n[j-])``, O(k_c) a row;
* ``P^-1 C' mu = sum_c mu_c a_c D_c`` per axis, ``D_c = E_c B = zmp_c ZD[k_c] +
  FD[j+] - FD[j-]``, O(N + m_f) a row.

Independence is the rule of :mod:`walkqp.solver.dependence` on the pivots of
S (the compiled kernels of :mod:`walkqp.solver.compiled` form S the same way,
from ``Q = Pzu B Pzu'``).  The optimality test is
:func:`walkqp.solver.equality.first_iteration`'s, with the same tolerances:
G x - h <= feas_tol on every row, G_W x - h_W >= -feas_tol, lambda >=
-dual_tol max(1, |lambda|_inf); G x is computed in the structure (``Pzu [U^x
U^y]`` once, a gather by sample and step, a dot with the normals).  When the
set is optimal, one step of iterative refinement on the KKT system keeps the
active rows to rounding (the multipliers reach 1e4, so the duality gap
|sum z_i (h_i - G_i x)| needs them to ~1e-14): ``r = d - C x``, ``delta = S^-1
r`` with the same factor, ``x += P^-1 C' delta``, ``lambda -= delta``
(stationarity holds by construction, and now C x = d to rounding).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit, types

from walkqp.solver.compiled import (
    F1,
    F2,
    I1,
    LAYOUT_I1,
    _chol_solve,
    _cholesky,
    signatures,
)
from walkqp.solver.dependence import DEP_TOL, threshold

#: the kernel's verdicts: optimal; x_W feasible but a multiplier negative (a start);
#: x_W infeasible (or a working row off); the rows dependent by the rule
OPTIMAL, NEGATIVE, INFEASIBLE, SINGULAR = 0, 1, 2, 3
#: an index of the working set outside [0, m) (solve_free_working_set raises)
OUT_OF_RANGE = 4
_ROW_ZMP = 0
#: reassociation and contraction for the dot products, but NaN and inf keep their meaning
_FAST = {"reassoc", "contract", "nsz", "arcp"}


@dataclass(frozen=True)
class FreeRows:
    """The rows of a free-step window as the kernel reads them (module docstring).

    ``zmp`` (m,) 1.0 on a ZMP row, 0.0 on a kinematic row; ``normals`` (m, 2);
    ``sample`` (m,) k_r; ``plus``, ``minus`` (m,) the step j+ (+a) and j- (-a) of
    each row, m_f for none (the zero row of ``FD``).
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
def _add_rows(ZD, FD, W, nrm, zw, kw, pw, mw, mu, ux, uy):  # noqa: ANN001, ANN202
    """u_a += sum_i mu_i a_i D_i per axis, with ``D_i = zmp_i ZD[k_i] + FD[j+] - FD[j-]``
    the row ``E_i P_a^-1`` (module docstring)."""
    nb = ux.shape[0]
    for i in range(W.shape[0]):
        r = W[i]
        cx = mu[i] * nrm[r, 0]
        cy = mu[i] * nrm[r, 1]
        if zw[i] != 0.0:
            Zi = ZD[kw[i]]
            for c in range(nb):
                ux[c] += cx * Zi[c]
                uy[c] += cy * Zi[c]
        Fp = FD[pw[i]]
        Fm = FD[mw[i]]
        for c in range(nb):
            d = Fp[c] - Fm[c]
            ux[c] += cx * d
            uy[c] += cy * d


@njit(cache=True, nogil=True, fastmath=_FAST)
def _assemble(ux, uy, N, m_f, x):  # noqa: ANN001, ANN202
    """x = [U^x, U^y, F^x, F^y] from the per-axis [U, F] vectors."""
    for i in range(N):
        x[i] = ux[i]
        x[N + i] = uy[i]
    for j in range(m_f):
        x[2 * N + j] = ux[N + j]
        x[2 * N + m_f + j] = uy[N + j]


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


#: the kernel's two signatures (:func:`walkqp.solver.compiled.signatures`): the layout's
#: integer arrays (row kind, foot, sample, ``step_ids``) all writable (after a pipe) or
#: all read-only (built in this process; a mix takes this one by numba's safe conversion,
#: as the guess's ``_slide_free``); compiled or loaded from numba's cache at import,
#: never in a timed solve
_FREE_SIGNATURES = signatures(
    types.Tuple((types.int64, F1, F1, F1, types.float64)),
    F1, F1, F2, F2, F2, F2, F2, F2, F2, LAYOUT_I1, LAYOUT_I1, LAYOUT_I1, F2, LAYOUT_I1, I1,
    I1, types.float64, types.float64, types.float64, types.boolean, types.boolean,
)  # fmt: skip


@njit(_FREE_SIGNATURES, cache=True, nogil=True, fastmath=_FAST)
def _free_first(
    q,
    h,
    Hb,
    ZD,
    QZ,
    FD,
    ZF,
    FF,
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
    nb = N + m_f
    x = np.zeros(n)
    lam = np.empty(k)
    z = np.zeros(m)
    for i in range(k):
        if W[i] < 0 or W[i] >= m:
            return OUT_OF_RANGE, x, lam, z, np.nan
    if k > n:
        return SINGULAR, x, lam, z, np.nan
    prev_var = np.full(m_f + 1, m_f, np.int64)
    for j in range(m_f):
        p = prev_of[steps[j]]
        for i in range(m_f):
            if steps[i] == p:
                prev_var[j] = i
    # each row's steps j+ / j- (m_f: none)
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
    # q and x_n = B q per axis, in the order [U, F]
    qx = np.empty(nb)
    qy = np.empty(nb)
    for i in range(N):
        qx[i] = q[i]
        qy[i] = q[N + i]
    for j in range(m_f):
        qx[N + j] = q[2 * N + j]
        qy[N + j] = q[2 * N + m_f + j]
    xnx = np.empty(nb)
    xny = np.empty(nb)
    for i in range(nb):
        a = 0.0
        b = 0.0
        for j in range(nb):
            a += Hb[i, j] * qx[j]
            b += Hb[i, j] * qy[j]
        xnx[i] = a
        xny[i] = b
    # the working rows: S = C P^-1 C' from the tables, t = C x_n + d
    zw = np.empty(k)
    kw = np.empty(k, np.int64)
    pw = np.empty(k, np.int64)
    mw = np.empty(k, np.int64)
    t = np.empty(k)
    for i in range(k):
        r = W[i]
        ks = sample[r]
        jp, jm = plus[r], minus[r]
        kw[i], pw[i], mw[i] = ks, jp, jm
        cx = 0.0
        cy = 0.0
        if kind[r] == 0:
            zw[i] = 1.0
            for c in range(ks + 1):
                cx += Pzu[ks, c] * xnx[c]
                cy += Pzu[ks, c] * xny[c]
        else:
            zw[i] = 0.0
        if jp < m_f:
            cx += xnx[N + jp]
            cy += xny[N + jp]
        if jm < m_f:
            cx -= xnx[N + jm]
            cy -= xny[N + jm]
        t[i] = h[r] + nrm[r, 0] * cx + nrm[r, 1] * cy
    S = np.empty((k, k))
    for i in range(k):
        ri = W[i]
        for j in range(i + 1):
            rj = W[j]
            e = zw[i] * zw[j] * QZ[kw[i], kw[j]]
            e += zw[i] * (ZF[kw[i], pw[j]] - ZF[kw[i], mw[j]])
            e += zw[j] * (ZF[kw[j], pw[i]] - ZF[kw[j], mw[i]])
            e += FF[pw[i], pw[j]] - FF[pw[i], mw[j]] - FF[mw[i], pw[j]] + FF[mw[i], mw[j]]
            S[i, j] = (nrm[ri, 0] * nrm[rj, 0] + nrm[ri, 1] * nrm[rj, 1]) * e
    g = np.empty(m)
    if not _cholesky(S, k, thr):
        return SINGULAR, x, lam, z, np.nan
    mu = t.copy()
    _chol_solve(S, k, mu)
    # x = -x_n + P^-1 C' mu: per axis -x_n + sum_i mu_i a_i D_i
    ux = -xnx
    uy = -xny
    _add_rows(ZD, FD, W, nrm, zw, kw, pw, mw, mu, ux, uy)
    for i in range(k):
        lam[i] = -mu[i]
    _assemble(ux, uy, N, m_f, x)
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
        _add_rows(ZD, FD, W, nrm, zw, kw, pw, mw, delta, ux, uy)
        _assemble(ux, uy, N, m_f, x)
    # z on the working rows (a multiplier within dual_tol of 0 is 0 when checked);
    # 1/2 x'Px + q'x = 1/2 (q'x - lambda'd) with P x = -q - C'lambda and C x = d
    obj = 0.0
    for c in range(n):
        obj += q[c] * x[c]
    for i in range(k):
        obj -= lam[i] * h[W[i]]
        z[W[i]] = max(lam[i], 0.0) if check else lam[i]
    return OPTIMAL, x, lam, z, 0.5 * obj


class FreeSolve(NamedTuple):
    """The kernel's answer: ``code`` (OPTIMAL, NEGATIVE, INFEASIBLE, SINGULAR); x and
    the multipliers of W (None when SINGULAR); z (m,) and the objective when OPTIMAL.
    (A named tuple: made once per window, in the timed solve.)"""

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
    this follows with the same tolerances.  More rows than variables are
    dependent (SINGULAR); an index outside [0, m) raises ValueError.
    """
    W = working_set
    if not (type(W) is np.ndarray and W.dtype == np.intp and W.ndim == 1 and W.flags.c_contiguous):
        W = np.ascontiguousarray(W, dtype=np.intp).reshape(-1)
    d = qp.precomputed
    lay = qp.layout
    code, x, lam, z, obj = _free_first(
        qp.q, qp.h, d.Hb_inv, d.ZD, d.QZ, d.FD, d.ZF, d.FF, d.pred.Pzu, lay.row_kind,
        lay.row_foot, lay.row_sample, lay.row_normal, lay.step_ids, qp.geometry.prev_array,
        W, feas_tol, dual_tol, threshold(dep_tol), check, refine,
    )  # fmt: skip
    if code == SINGULAR:
        return FreeSolve(SINGULAR, None, None)
    if code == OUT_OF_RANGE:
        raise ValueError(f"working_set index out of range [0, {qp.h.shape[0]})")
    if code != OPTIMAL:
        return FreeSolve(code, x, lam)
    return FreeSolve(OPTIMAL, x, lam, z, obj)
