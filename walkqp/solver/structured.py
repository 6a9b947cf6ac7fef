r"""The primal active-set method, compiled, in the structure of the walking QP.

The same method as :func:`walkqp.solver.activeset.solve_active_set` (Nocedal &
Wright, Alg. 16.3; Dimitrov et al., Section IV), with its rules: the initial
working set keeps the guessed rows active at x0 and independent of the rows
before them; each iteration solves the equality-constrained subproblem on W;
a nonzero step goes as far as the first blocking row (the smallest ratio
``(h_i - G_i x) / (G_i p)``, ties to the smallest row index; a row dependent on
W is passed over), which is added; at a stationary point the most negative
multiplier (ties: the earliest in W) is dropped, until every multiplier is
``>= -dual_tol max(1, ||lambda||_inf)``.

What differs is the linear algebra.  Instead of QR factors of ``L^-1 C'``
updated row by row, every subproblem is solved in the range space through the
Schur complement ``S = C P^-1 C'``, assembled from what the sampling sequence
precomputes (:mod:`walkqp.solver.compiled`, eq. 5, 7, 12):
``S_cd = (w_c . w_d) v_c' H1^-1 v_d`` read from ``Pzu H1^-1 Pzu'``,
``Pzu H1^-1`` or ``H1^-1``; the products with G are ``a_r . (Pzu U)_{k_r}``
(two triangular products and the normals).  With at most a few tens of rows
in W, a fresh k x k Cholesky factorisation per iteration costs less than the
O(N^2) products, and the whole iteration is a few microseconds compiled.  The
dependence test of a new row is the same quantity as the QR version's, with
the same rule (:mod:`walkqp.solver.dependence`): the distance of its row to the
span of W in the metric of P^-1, relative to its norm, squared,
``(S_ii - s' S_W^-1 s) / S_ii <= dep_tol^2 + 64 eps`` counts as dependent (a
distance under about 1.2e-7): below that the difference is rounding, and a row
at an exactly dependent position (two opposite edges of one sample) would
otherwise pass and leave S_W singular.  The kernels receive the threshold
``dep_thr = dep_tol^2 + 64 eps`` computed in Python
(:func:`walkqp.solver.dependence.threshold`), never a constant frozen into
numba's cache.  The start's test grows the factor of
S_W one accepted row at a time (:func:`_append_row`): one triangular solve
per guessed row instead of a factorisation.

At a degenerate vertex reached right after a drop the Python method resolves
the vertex exactly (:mod:`walkqp.solver.degenerate`, anti-cycling); this
kernel stops there instead and hands its iterate and working set to
:func:`solve_active_set`, which goes on from them (its iterations and changes
are added to the kernel's).  Time limits are checked between short runs of
iterations (the kernel itself cannot read a clock).
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit, types

from walkqp.solver.activeset import solve_active_set
from walkqp.solver.compiled import (
    F1,
    F1W,
    F2,
    I1,
    I1W,
    LAYOUT_F2,
    LAYOUT_I1,
    _assemble,
    _axes_product,
    _chol_solve,
    _cholesky,
    _zmp,
    signatures,
)
from walkqp.solver.dependence import DEP_TOL, threshold
from walkqp.solver.result import ActiveSetResult
from walkqp.solver.sampled import SampledRows

#: kernel return codes
OPTIMAL, ITERATIONS, DEGENERATE, SINGULAR, INFEASIBLE_START, OUT_OF_RANGE = range(6)
_CHUNK = 8  # iterations per kernel call when a time limit is checked


@njit(cache=True, nogil=True, fastmath=True)
def _independent(B, R, Q, ks, nrm, W, kw, n_fixed, cand, dep_thr, S, wx, wy, idx):  # noqa: ANN001, ANN202
    """Whether G row ``cand`` is independent of [A; G_W] by the rule of
    :mod:`walkqp.solver.dependence` (squared relative distance > ``dep_thr``, its threshold).

    S_W is factorised anew (its rows were admitted by the rule: only a positivity
    guard, ``thr = 0``), then :func:`_append_row` makes the test on its factor.
    """
    k = _assemble(B, R, Q, ks, nrm, W, kw, n_fixed, S, wx, wy, idx)
    if not _cholesky(S, k, 0.0):
        return False
    return _append_row(B, R, Q, ks, nrm, k, n_fixed, cand, dep_thr, S, wx, wy, idx)


@njit(cache=True, nogil=True, fastmath=True)
def _append_row(B, R, Q, ks, nrm, k, n_fixed, cand, dep_thr, L, wx, wy, idx):  # noqa: ANN001, ANN202
    """Append G row ``cand`` to the factor ``L[:k, :k]`` if it is independent (as :func:`_independent`).

    Row k of S is ``(w_k . w_c) Q[k_cand, k_c]`` (a G row c) or ``R[k_cand, j_c]`` (an
    A row), its diagonal d; with ``a = L^-1 s`` the row is independent iff
    ``d - a'a > dep_thr d`` with ``dep_thr = dep_tol^2 + 64 eps`` (the rule and
    its rounding floor, :func:`walkqp.solver.dependence.threshold`), and then
    ``L[k] = [a', sqrt(d - a'a)]``.
    """
    me = 2 * n_fixed
    ax = nrm[cand, 0]
    ay = nrm[cand, 1]
    kc = ks[cand]
    d = (ax * ax + ay * ay) * Q[kc, kc]
    if not d > 0.0:
        return False
    for c in range(k):
        w = ax * wx[c] + ay * wy[c]
        L[k, c] = w * (Q[kc, idx[c]] if c >= me else R[kc, idx[c]])
    s2 = d
    for i in range(k):
        a = L[k, i]
        for p in range(i):
            a -= L[i, p] * L[k, p]
        a /= L[i, i]
        L[k, i] = a
        s2 -= a * a
    if not s2 > dep_thr * d:  # walkqp.solver.dependence.independent
        return False
    L[k, k] = math.sqrt(s2)
    wx[k] = ax
    wy[k] = ay
    idx[k] = kc
    return True


@njit(cache=True, nogil=True, fastmath=True)
def _eqp(q, h, b, B, R, Q, ks, nrm, W, kw, n_fixed, xn, Znx, Zny, S, wx, wy, idx, mu, xw):  # noqa: ANN001, ANN202
    """x_W and mu (lambda_W = -mu) of the subproblem on W; False if S is not positive definite."""
    N = B.shape[0]
    me = 2 * n_fixed
    k = _assemble(B, R, Q, ks, nrm, W, kw, n_fixed, S, wx, wy, idx)
    if not _cholesky(S, k, 0.0):  # W was admitted by the rule: a positivity (NaN) guard
        return False
    for c in range(me):
        j = idx[c]
        mu[c] = (xn[j] if c < n_fixed else xn[N + j]) + b[c]
    for i in range(kw):
        r = W[i]
        c = me + i
        mu[c] = wx[c] * Znx[idx[c]] + wy[c] * Zny[idx[c]] + h[r]
    _chol_solve(S, k, mu)
    for i in range(2 * N):
        xw[i] = -xn[i]
    for c in range(k):
        ax = mu[c] * wx[c]
        ay = mu[c] * wy[c]
        row = R[idx[c]] if c >= me else B[idx[c]]
        for i in range(N):
            xw[i] += ax * row[i]
            xw[N + i] += ay * row[i]
    return True


@njit(
    signatures(
        types.int64,
        F1, F1, F1, F2, F2, F2, F2, LAYOUT_I1, LAYOUT_F2, types.int64, F1W, F1W, I1W, I1W, F1W,
        types.int64, types.float64, types.float64, types.float64, types.float64,
    ),
    cache=True, nogil=True, fastmath=True,
)  # fmt: skip
def _iterate(  # noqa: PLR0913
    q,
    h,
    b,
    B,
    R,
    Q,
    M,
    ks,
    nrm,
    n_fixed,
    x,
    r,
    W,
    state,
    lam,
    max_iter,
    feas_tol,
    dual_tol,
    dep_thr,
    step_tol,
):  # noqa: ANN001, ANN202
    """The method's loop from (x, W) (see the module docstring); returns its code.

    ``state`` = [kw, it, added, removed, dropped_here, skip_active] is read and
    written, so a run can be resumed; ``r = h - G x`` is kept up to date; on
    OPTIMAL ``lam[:2 n_fixed + kw]`` holds the multipliers (qpsolvers' signs).
    """
    N = B.shape[0]
    m = ks.shape[0]
    me = 2 * n_fixed
    cap = W.shape[0] - 1  # one spare slot for the dependence test
    kw, it, added, removed, dropped, skip = (
        state[0],
        state[1],
        state[2],
        state[3],
        state[4],
        state[5],
    )
    kt = me + cap + 1
    S = np.empty((kt, kt))
    wx = np.empty(kt)
    wy = np.empty(kt)
    idx = np.empty(kt, np.int64)
    mu = np.empty(kt)
    S2 = np.empty((kt, kt))
    wx2 = np.empty(kt)
    wy2 = np.empty(kt)
    idx2 = np.empty(kt, np.int64)
    xn = np.empty(2 * N)
    _axes_product(B, q, N, xn[:N], xn[N:])  # x_n = P^-1 q
    Znx = np.empty(N)  # Pzu x_n = (Pzu H1^-1) q, per axis
    Zny = np.empty(N)
    _axes_product(R, q, N, Znx, Zny)
    xw = np.empty(2 * N)
    p = np.empty(2 * N)
    Zpx = np.empty(N)
    Zpy = np.empty(N)
    Gp = np.empty(m)
    inW = np.zeros(m, np.bool_)
    for i in range(kw):
        inW[W[i]] = True
    rejected = np.zeros(m, np.bool_)
    code = ITERATIONS
    while True:
        if it >= max_iter:
            code = ITERATIONS
            break
        it += 1
        if not _eqp(
            q, h, b, B, R, Q, ks, nrm, W, kw, n_fixed, xn, Znx, Zny, S, wx, wy, idx, mu, xw
        ):
            code = SINGULAR
            break
        xmax = 0.0
        pmax = 0.0
        for i in range(2 * N):
            p[i] = xw[i] - x[i]
            xmax = max(xmax, abs(x[i]))
            pmax = max(pmax, abs(p[i]))
        if pmax > step_tol * max(xmax, 1.0):
            _zmp(M, p, N, Zpx, Zpy)
            for i in range(m):
                Gp[i] = nrm[i, 0] * Zpx[ks[i]] + nrm[i, 1] * Zpy[ks[i]]
                rejected[i] = False
            blk = -1
            alpha = 1.0
            while True:
                best = -1
                amin = np.inf
                for i in range(m):
                    if inW[i] or rejected[i] or not Gp[i] > 0.0:
                        continue
                    if skip and not r[i] > feas_tol:
                        continue
                    a = r[i] / Gp[i]
                    if a < amin:
                        amin = a
                        best = i
                if best < 0 or not amin < 1.0:
                    break
                if kw >= cap or not _independent(
                    B, R, Q, ks, nrm, W, kw, n_fixed, best, dep_thr, S2, wx2, wy2, idx2
                ):
                    rejected[best] = True
                    continue
                blk = best
                alpha = amin if amin > 0.0 else 0.0
                break
            skip = 0
            if blk >= 0:
                degenerate = r[blk] <= feas_tol
                if degenerate and dropped:
                    it -= 1  # this iteration is the Python method's (its NNLS resolution)
                    code = DEGENERATE
                    break
                if alpha > 0.0:
                    for i in range(2 * N):
                        x[i] += alpha * p[i]
                    for i in range(m):
                        r[i] -= alpha * Gp[i]
                if not degenerate:
                    dropped = 0
                W[kw] = blk
                kw += 1
                inW[blk] = True
                added += 1
                continue
            for i in range(m):
                r[i] -= Gp[i]  # the full step
            dropped = 0
        for i in range(2 * N):
            x[i] = xw[i]
        k = me + kw
        for c in range(k):
            lam[c] = -mu[c]
        if kw:
            jm = 0
            lmin = np.inf
            lmax = 1.0
            total = 0.0
            for c in range(k):
                lmax = max(lmax, abs(lam[c]))
                total += lam[c]
            for i in range(kw):
                if lam[me + i] < lmin:
                    lmin = lam[me + i]
                    jm = i
            if not math.isfinite(total):
                code = SINGULAR
                break
            if lmin < 0.0 and lmin < -dual_tol * lmax:
                inW[W[jm]] = False
                for i in range(jm, kw - 1):
                    W[i] = W[i + 1]
                kw -= 1
                removed += 1
                dropped = 1
                continue
        code = OPTIMAL
        break
    state[0], state[1], state[2], state[3], state[4], state[5] = (
        kw,
        it,
        added,
        removed,
        dropped,
        skip,
    )
    return code


@njit(
    signatures(
        types.Tuple((types.int64, types.int64)),
        F2, F2, F2, F2, LAYOUT_I1, LAYOUT_F2, F1, F1, types.int64, F1, I1, types.float64,
        types.float64, F1W, I1W,
    ),
    cache=True, nogil=True, fastmath=True,
)  # fmt: skip
def _start(B, R, Q, M, ks, nrm, h, b, n_fixed, x, guess, feas_tol, dep_thr, r, W):  # noqa: ANN001, ANN202
    """r = h - G x0, the feasibility of x0, and W0: the guessed rows active at x0, independent.

    Returns (code, kw): INFEASIBLE_START when x0 violates a row or an equality.
    """
    N = B.shape[0]
    m = ks.shape[0]
    me = 2 * n_fixed
    for g in range(guess.shape[0]):
        if guess[g] < 0 or guess[g] >= m:
            return OUT_OF_RANGE, 0
    for i in range(2 * N):
        if not math.isfinite(x[i]):
            return INFEASIBLE_START, 0
    Zx = np.empty(N)
    Zy = np.empty(N)
    _zmp(M, x, N, Zx, Zy)
    rmin = np.inf
    for i in range(m):
        r[i] = h[i] - (nrm[i, 0] * Zx[ks[i]] + nrm[i, 1] * Zy[ks[i]])
        if not r[i] >= rmin:
            rmin = r[i]
    if m and not rmin >= -feas_tol:
        return INFEASIBLE_START, 0
    if me:
        bmax = 1.0
        for c in range(me):
            bmax = max(bmax, abs(b[c]))
        for c in range(me):
            j = c if c < n_fixed else N + c - n_fixed
            if not abs(b[c] - x[j]) <= feas_tol * bmax:
                return INFEASIBLE_START, 0
    kt = me + W.shape[0]
    L = np.empty((kt, kt))
    wx = np.empty(kt)
    wy = np.empty(kt)
    idx = np.empty(kt, np.int64)
    seen = np.zeros(m, np.bool_)
    kw = 0
    cap = W.shape[0] - 1
    # the Cholesky factor L of S = C P^-1 C' of [A; G_W], grown one accepted row at a
    # time: a candidate's test is one triangular solve with it (what _independent
    # computes after factorising S_W anew, in the same order of operations)
    _assemble(B, R, Q, ks, nrm, W, 0, n_fixed, L, wx, wy, idx)
    pd = _cholesky(L, me, dep_thr)  # the equality rows, by the same rule
    for g in range(guess.shape[0]):
        i = guess[g]
        if seen[i]:
            continue
        seen[i] = True
        if not r[i] <= feas_tol:
            continue
        if (
            kw < cap
            and pd
            and _append_row(B, R, Q, ks, nrm, me + kw, n_fixed, i, dep_thr, L, wx, wy, idx)
        ):
            W[kw] = i
            kw += 1
    return OPTIMAL, kw


@njit(
    signatures(
        types.float64,
        F1, F1, F1, F2, F2, F2, F2, LAYOUT_I1, LAYOUT_F2, types.int64, F1, F1, I1, types.int64,
        types.boolean, F1W, F1W,
    ),
    cache=True, nogil=True, fastmath=True,
)  # fmt: skip
def _finish(q, h, b, B, R, Q, H1, ks, nrm, n_fixed, x, r, W, kw, optimal, lam, z):  # noqa: ANN001, ANN202
    """z (m,) and lam[:me] (y) of the final W, and the objective 1/2 x'Px + q'x.

    At a non-optimal stop the multipliers are the least-squares estimates at x,
    ``lambda = -S^-1 C P^-1 (P x + q) = -S^-1 (C x + C x_n)``.
    """
    N = B.shape[0]
    m = ks.shape[0]
    me = 2 * n_fixed
    k = me + kw
    for i in range(m):
        z[i] = 0.0
    if not optimal and k:
        kt = k
        S = np.empty((kt, kt))
        wx = np.empty(kt)
        wy = np.empty(kt)
        idx = np.empty(kt, np.int64)
        _assemble(B, R, Q, ks, nrm, W, kw, n_fixed, S, wx, wy, idx)
        if _cholesky(S, k, 0.0):  # W as admitted: a positivity guard
            t = np.empty(k)
            for c in range(me):
                j = idx[c] if c < n_fixed else N + idx[c]
                s = 0.0
                for i in range(N):
                    s += B[idx[c], i] * q[i if c < n_fixed else N + i]
                t[c] = x[j] + s
            for i in range(kw):
                c = me + i
                sx = 0.0
                sy = 0.0
                for j in range(N):
                    sx += R[idx[c], j] * q[j]
                    sy += R[idx[c], j] * q[N + j]
                t[c] = (h[W[i]] - r[W[i]]) + wx[c] * sx + wy[c] * sy
            _chol_solve(S, k, t)
            for c in range(k):
                lam[c] = -t[c]
        else:
            for c in range(k):
                lam[c] = 0.0
    for i in range(kw):
        v = lam[me + i]
        z[W[i]] = v if v > 0.0 else 0.0
    obj = 0.0
    for i in range(N):
        ux = 0.0
        uy = 0.0
        for j in range(N):
            ux += H1[i, j] * x[j]
            uy += H1[i, j] * x[N + j]
        obj += x[i] * (0.5 * ux + q[i]) + x[N + i] * (0.5 * uy + q[N + i])
    return obj


@njit(
    signatures(
        types.Tuple((types.int64, types.float64)),
        F1, F1, F1, F2, F2, F2, F2, F2, LAYOUT_I1, LAYOUT_F2, types.int64, F1W, I1,
        types.float64, types.float64, types.float64, types.float64, types.int64, types.boolean,
        F1W, I1W, I1W, F1W, F1W,
    ),
    cache=True, nogil=True, fastmath=True,
)  # fmt: skip
def _solve_all(
    q,
    h,
    b,
    B,
    R,
    Q,
    M,
    H1,
    ks,
    nrm,
    n_fixed,
    x,
    guess,
    feas_tol,
    dual_tol,
    dep_thr,
    step_tol,
    max_iter,
    final,
    r,
    W,
    state,
    lam,
    z,
):  # noqa: ANN001, ANN202
    """:func:`_start`, :func:`_iterate` and :func:`_finish` in one call.

    Returns (code, objective); the objective and ``z`` are set unless the code
    is INFEASIBLE_START, OUT_OF_RANGE or DEGENERATE (the caller takes over), or
    ITERATIONS with ``final`` False (the caller goes on with :func:`_iterate`:
    ``max_iter`` was one chunk of a time-limited run).
    """
    code, kw = _start(B, R, Q, M, ks, nrm, h, b, n_fixed, x, guess, feas_tol, dep_thr, r, W)
    if code != OPTIMAL:
        return code, 0.0
    state[0] = kw
    code = _iterate(
        q, h, b, B, R, Q, M, ks, nrm, n_fixed, x, r, W, state, lam, max_iter,
        feas_tol, dual_tol, dep_thr, step_tol,
    )  # fmt: skip
    if code == DEGENERATE or (code == ITERATIONS and not final):
        return code, 0.0
    obj = _finish(
        q, h, b, B, R, Q, H1, ks, nrm, n_fixed, x, r, W, state[0], code == OPTIMAL, lam, z
    )
    return code, obj


def solve_structured(
    q: np.ndarray,
    h: np.ndarray,
    b: np.ndarray | None,
    n_fixed: int,
    structure: object,
    data: object,
    *,
    x0: np.ndarray,
    working_set: np.ndarray,
    max_iter: int = 1000,
    time_limit: float | None = None,
    feas_tol: float = 1e-9,
    dual_tol: float = 1e-10,
    dep_tol: float = DEP_TOL,
    step_tol: float = 1e-12,
    G: object = None,
    chol: object = None,
    chol_inv: np.ndarray | None = None,
    A: np.ndarray | None = None,
) -> ActiveSetResult:
    r"""The primal active-set method from a feasible x0 and a guess, compiled (module docstring).

    Parameters
    ----------
    q, h : the window's gradient (2N,) and right-hand sides (m,).
    b, n_fixed : the fixed jerks (16c) and their count, or None and 0.
    structure, data : the window's :class:`walkqp.mpc.structure.WindowStructure` and
        :class:`walkqp.mpc.window.SamplingData` (with ``Hinv_block``, ``Pzu_Hinv``,
        ``Pzu_Hinv_Pzu``, ``H_block``).
    x0, working_set : feasible start and guessed rows, as for :func:`solve_active_set`.
    max_iter, time_limit, feas_tol, dual_tol, dep_tol, step_tol : as for
        :func:`solve_active_set`.
    G, chol, chol_inv, A : the window's G (dense or :class:`SampledRows`; None: built
        from ``structure`` when needed), the Cholesky factor of P, its inverse and A,
        for the hand-over to :func:`solve_active_set` at a degenerate vertex.

    Returns
    -------
    ActiveSetResult, with the same fields as :func:`solve_active_set`'s.
    """
    t_start = time.perf_counter()
    B, R, Q, H1 = data.Hinv_block, data.Pzu_Hinv, data.Pzu_Hinv_Pzu, data.H_block
    M, ks, nrm = structure.Pzu, structure.row_sample, structure.normals
    bb = _EMPTY if b is None else b
    x = np.array(x0, dtype=float)
    guess = np.asarray(working_set, dtype=np.intp).reshape(-1)
    W, r, lam, state, z = buffers(B.shape[0], ks.shape[0], n_fixed)
    # one compiled call: start, iterations, multipliers (a time-limited run: its
    # first chunk of iterations, the clock read between chunks in :func:`conclude`)
    limit = first_chunk(max_iter, time_limit)
    code, obj = _solve_all(
        q, h, bb, B, R, Q, M, H1, ks, nrm, n_fixed, x, guess, feas_tol, dual_tol,
        threshold(dep_tol), step_tol, limit, limit >= max_iter, r, W, state, lam, z,
    )  # fmt: skip
    return conclude(
        code, obj, q, h, b, n_fixed, structure, data, x, W, r, lam, state, z,
        max_iter=max_iter, time_limit=time_limit, t_start=t_start, feas_tol=feas_tol,
        dual_tol=dual_tol, dep_tol=dep_tol, step_tol=step_tol, G=G, chol=chol,
        chol_inv=chol_inv, A=A,
    )  # fmt: skip


def buffers(
    N: int, m: int, n_fixed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The kernel's work arrays for 2N variables, m rows and 2 n_fixed equalities:
    W (its capacity + 1), r = h - G x (m,), lam, state (6,), z (m,)."""
    me = 2 * n_fixed
    cap = capacity(N, m, n_fixed)
    return (
        np.empty(cap + 1, dtype=np.intp),
        np.empty(m),
        np.empty(me + cap + 1),
        np.zeros(6, dtype=np.int64),  # kw, it, added, removed, dropped_here, skip_active
        np.empty(m),
    )


def capacity(N: int, m: int, n_fixed: int) -> int:
    """The most inequality rows W can hold: min(2N, 2 n_fixed + m) - 2 n_fixed (at least 1 row
    in all), as no more than 2N rows of [A; G_W] can be independent."""
    me = 2 * n_fixed
    return max(min(2 * N, me + m), 1) - me


def first_chunk(max_iter: int, time_limit: float | None) -> int:
    """Iterations of the first kernel call: all of them, or one chunk when a clock is read."""
    return max_iter if time_limit is None else min(max_iter, _CHUNK)


def finished(
    code: int,
    obj: float,
    x: np.ndarray,
    W: np.ndarray,
    lam: np.ndarray,
    state: np.ndarray,
    z: np.ndarray,
    n_fixed: int,
    final: bool,
) -> ActiveSetResult | None:
    """The result when the first call of :func:`_solve_all` ended the run (optimal,
    singular, or out of iterations in a ``final`` call), else None."""
    if not (code in (OPTIMAL, SINGULAR) or (code == ITERATIONS and final)):
        return None
    kw, it, added, removed = state.tolist()[:4]
    status = {OPTIMAL: "optimal", SINGULAR: "singular"}.get(code, "iteration_limit")
    y = lam[: 2 * n_fixed].copy() if n_fixed else None
    if not math.isfinite(obj):
        status = "singular"  # never report a non-finite point
    return ActiveSetResult(x, y, z, obj, status, W[:kw].copy(), it, added, removed)


def conclude(
    code: int,
    obj: float,
    q: np.ndarray,
    h: np.ndarray,
    b: np.ndarray | None,
    n_fixed: int,
    structure: object,
    data: object,
    x: np.ndarray,
    W: np.ndarray,
    r: np.ndarray,
    lam: np.ndarray,
    state: np.ndarray,
    z: np.ndarray,
    *,
    max_iter: int,
    time_limit: float | None,
    t_start: float,
    feas_tol: float,
    dual_tol: float,
    dep_tol: float,
    step_tol: float,
    G: object = None,
    chol: object = None,
    chol_inv: np.ndarray | None = None,
    A: np.ndarray | None = None,
) -> ActiveSetResult:
    """The result after the first call of :func:`_solve_all` (on the :func:`buffers`):
    the rest of a time-limited run, the hand-over at a degenerate vertex, the status."""
    done = finished(
        code, obj, x, W, lam, state, z, n_fixed, first_chunk(max_iter, time_limit) >= max_iter
    )
    if done is not None:
        return done
    B, R, Q, H1 = data.Hinv_block, data.Pzu_Hinv, data.Pzu_Hinv_Pzu, data.H_block
    M, ks, nrm = structure.Pzu, structure.row_sample, structure.normals
    N = B.shape[0]
    m = ks.shape[0]
    me = 2 * n_fixed
    bb = _EMPTY if b is None else b
    y = None if not me else np.zeros(me)
    if code == OUT_OF_RANGE:
        raise ValueError(f"working_set index out of range [0, {m})")
    if code == INFEASIBLE_START:
        z = np.zeros(m)
        with np.errstate(all="ignore"):
            obj = float(0.5 * x[:N] @ H1 @ x[:N] + 0.5 * x[N:] @ H1 @ x[N:] + q @ x)
        return ActiveSetResult(x, y, z, obj, "infeasible_start", W[:0].copy(), 0, 0, 0)
    while code == ITERATIONS and state[1] < max_iter:
        if time_limit is not None and time.perf_counter() - t_start > time_limit:
            break
        limit = min(max_iter, int(state[1]) + _CHUNK)
        code = _iterate(
            q, h, bb, B, R, Q, M, ks, nrm, n_fixed, x, r, W, state, lam, limit,
            feas_tol, dual_tol, threshold(dep_tol), step_tol,
        )  # fmt: skip
    kw, it, added, removed = (int(v) for v in state[:4])
    if code == DEGENERATE:
        if G is None:
            G = SampledRows(M, ks, nrm)
        rest = solve_active_set(
            None, q, G, h, A, b, x0=x, working_set=W[:kw].copy(), chol=chol, chol_inv=chol_inv,
            max_iter=max(max_iter - it, 1),
            time_limit=None if time_limit is None else max(time_limit - (time.perf_counter() - t_start), 0.0),
            feas_tol=feas_tol, dual_tol=dual_tol, dep_tol=dep_tol, step_tol=step_tol,
        )  # fmt: skip
        return ActiveSetResult(
            rest.x, rest.y, rest.z, rest.objective, rest.status, rest.working_set,
            it + rest.iterations, added + rest.added, removed + rest.removed, rest.local_solves,
        )  # fmt: skip
    if code == ITERATIONS:
        status = "iteration_limit" if state[1] >= max_iter else "time_limit"
    else:
        status = "optimal" if code == OPTIMAL else "singular"
    obj = _finish(q, h, bb, B, R, Q, H1, ks, nrm, n_fixed, x, r, W, kw, code == OPTIMAL, lam, z)
    if y is not None:
        y[:] = lam[:me]
    if not math.isfinite(obj):
        status = "singular"  # never report a non-finite point
    return ActiveSetResult(x, y, z, float(obj), status, W[:kw].copy(), it, added, removed)


_EMPTY = np.zeros(0)


def supports(data: object) -> bool:
    """Whether ``data`` has the precomputed blocks the compiled method reads."""
    return all(
        getattr(data, name, None) is not None
        for name in ("Hinv_block", "Pzu_Hinv", "Pzu_Hinv_Pzu", "H_block")
    )
