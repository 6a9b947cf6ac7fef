r"""The first subproblem on a working set, compiled, in the structure of the walking QP.

The rows of a window (Dimitrov et al., eq. 5, 9, 10) are ``G_r = [a^x_r M_{k_r},
a^y_r M_{k_r}]`` with M = Pzu (N x N, lower triangular, eq. 7) and a_r a unit
normal; the equality rows of the fast scheme (16c) select jerks,
``[e_j', 0]`` and ``[0, e_j']``; the Hessian (12) is ``P = blockdiag(H1, H1)``.
Every row c of ``C = [A; G_W]`` is thus ``[w^x_c v_c', w^y_c v_c']`` with
v_c = Pzu_k (a G row) or e_j (an A row) and (w^x, w^y) its normal or axis.  With
``B = H1^-1``, ``R = Pzu B`` and ``Q = Pzu B Pzu'`` precomputed once per sampling
sequence (:class:`walkqp.mpc.window.SamplingData`), the range-space solve of
:func:`walkqp.solver.equality.solve_equality`

    x_n = P^-1 q,   S mu = C x_n + d,   x = -x_n + P^-1 C' mu,   lambda = -mu

needs no product with a dense C or P^-1:

* ``S_cd = (w_c . w_d) v_c' B v_d``: ``Q[k_c, k_d]`` for two G rows,
  ``R[k_c, j]`` for a G row and the A row of jerk j, ``B[i, j]`` for two A rows
  of one axis (0 across axes);
* ``C x_n``: ``a_r . (R [q^x, q^y])_{k_r}`` for a G row (one N-vector product per
  working row), ``(x_n)_j`` for an A row;
* ``P^-1 C' mu = [B V' (mu w^x), B V' (mu w^y)]`` with ``B v_c = R_{k_c}'`` or
  ``B e_j``: a sum of k rows of R or B.

The whole first subproblem is then one matrix-vector product per axis (x_n),
O(N k) gathers, a k x k Cholesky factorisation, and, for the optimality test of
:func:`walkqp.solver.equality.solve_working_set`, the feasibility of every row
checked through ``Z = Pzu U`` (one triangular product per axis, ``U = [x^x,
x^y]``) and the normals: ``G_r x - h_r = a_r . Z_{k_r} - h_r``.  Never a product
with the dense (m x 2N) G.  It runs compiled (numba, ``cache=True``), one call
per window; the Python versions stay the reference and the general path.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from walkqp.solver.dependence import DEP_TOL, threshold

# explicit signatures: compiled (or loaded from numba's cache) at import, never in a
# timed solve.  Each kernel has two: the window's row layout (row samples, normals,
# edges, polygons) read-only, as windows built in this process share it frozen
# (``WindowFrame``), or writable, as after a pipe; every other array is writable.
# Exact types keep numba's dispatch on its fast path (a conversion costs microseconds).
F1 = types.Array(types.float64, 1, "C")
F2 = types.Array(types.float64, 2, "C")
I1 = types.Array(types.int64, 1, "C")
I2 = types.Array(types.int64, 2, "C")
F1W, I1W = F1, I1  # outputs (always writable)
#: placeholders for the layout arrays in :func:`signatures`
LAYOUT_I1, LAYOUT_F2 = "layout_i1", "layout_f2"

#: kernel return codes
OPTIMAL, INFEASIBLE, WORKING_ROW, EQUALITY, NEGATIVE, SINGULAR, TOO_MANY, OUT_OF_RANGE = range(8)


def signatures(ret: object, *args: object) -> list:
    """The two signatures of a kernel: layout arrays (``LAYOUT_*``) writable, then read-only."""
    out = []
    for ro in (False, True):
        sub = {
            LAYOUT_I1: types.Array(types.int64, 1, "C", readonly=ro),
            LAYOUT_F2: types.Array(types.float64, 2, "C", readonly=ro),
        }
        out.append(ret(*[sub.get(a, a) if isinstance(a, str) else a for a in args]))
    return out


@njit(cache=True, nogil=True, fastmath=True)
def _assemble(B, R, Q, ks, nrm, W, kw, n_fixed, S, wx, wy, idx):  # noqa: ANN001, ANN202
    """S = C P^-1 C' (lower triangle) of [A; G_W], with each row's axis weights and index."""
    me = 2 * n_fixed
    k = me + kw
    for c in range(me):
        j = c if c < n_fixed else c - n_fixed
        wx[c] = 1.0 if c < n_fixed else 0.0
        wy[c] = 1.0 - wx[c]
        idx[c] = j
    for i in range(kw):
        r = W[i]
        wx[me + i] = nrm[r, 0]
        wy[me + i] = nrm[r, 1]
        idx[me + i] = ks[r]
    for c in range(k):
        for e in range(c + 1):
            w = wx[c] * wx[e] + wy[c] * wy[e]
            if c >= me and e >= me:
                v = Q[idx[c], idx[e]]
            elif c >= me:
                v = R[idx[c], idx[e]]
            else:
                v = B[idx[c], idx[e]]
            S[c, e] = w * v
    return k


@njit(cache=True, nogil=True, fastmath=True)
def _cholesky(S, k, thr):  # noqa: ANN001, ANN202
    """In-place lower Cholesky of S[:k, :k]; False when a pivot fails the dependence rule.

    Pivot j is the squared distance of row j to the span of rows 0..j-1 (metric of
    P^-1); with ``thr = dep_tol^2 + 64 eps`` (:func:`walkqp.solver.dependence.threshold`)
    the rows are independent iff every ``pivot_j > thr S_jj``, the rule of
    :mod:`walkqp.solver.dependence` (``thr = 0``: dposv's own test, pivots > 0, the
    guard of a refactorisation of rows already admitted; a NaN fails either).
    """
    for j in range(k):
        d = S[j, j]
        s = d
        for p in range(j):
            s -= S[j, p] * S[j, p]
        if not s > thr * d:  # walkqp.solver.dependence.independent
            return False
        s = math.sqrt(s)
        S[j, j] = s
        for i in range(j + 1, k):
            v = S[i, j]
            for p in range(j):
                v -= S[i, p] * S[j, p]
            S[i, j] = v / s
    return True


@njit(cache=True, nogil=True, fastmath=True)
def _chol_solve(S, k, v):  # noqa: ANN001, ANN202
    """v <- S^-1 v with the factor of :func:`_cholesky`."""
    for i in range(k):
        a = v[i]
        for p in range(i):
            a -= S[i, p] * v[p]
        v[i] = a / S[i, i]
    for i in range(k - 1, -1, -1):
        a = v[i]
        for p in range(i + 1, k):
            a -= S[p, i] * v[p]
        v[i] = a / S[i, i]


@njit(cache=True, nogil=True, fastmath=True)
def _zmp(M, x, N, Zx, Zy):  # noqa: ANN001, ANN202
    """Z = Pzu [x^x, x^y] (rows of the lower triangle)."""
    for i in range(N):
        sx = 0.0
        sy = 0.0
        for j in range(i + 1):
            sx += M[i, j] * x[j]
            sy += M[i, j] * x[N + j]
        Zx[i] = sx
        Zy[i] = sy


@njit(cache=True, nogil=True, fastmath=True)
def _axes_product(A, q, N, out_x, out_y):  # noqa: ANN001, ANN202
    """``out = A [q^x, q^y]`` per axis, for an (N, N) A (row sweeps, contiguous)."""
    for i in range(N):
        sx = 0.0
        sy = 0.0
        for j in range(N):
            sx += A[i, j] * q[j]
            sy += A[i, j] * q[N + j]
        out_x[i] = sx
        out_y[i] = sy


@njit(cache=True, nogil=True, fastmath=True)
def _first_core(
    q: np.ndarray,
    h: np.ndarray,
    b: np.ndarray,
    B: np.ndarray,
    R: np.ndarray,
    Q: np.ndarray,
    M: np.ndarray,
    ks: np.ndarray,
    nrm: np.ndarray,
    W: np.ndarray,
    n_fixed: int,
    feas_tol: float,
    dual_tol: float,
    dep_thr: float,
    check: bool,
    x: np.ndarray,
    lam: np.ndarray,
    z: np.ndarray,
) -> tuple[int, float]:
    """The body of :func:`first_subproblem` (its arguments; ``x``, ``lam``, ``z`` are outputs;
    ``dep_thr`` the threshold of the dependence rule, :func:`walkqp.solver.dependence.threshold`).

    Returns (code, objective); ``lam`` holds [y; z_W] (qpsolvers' signs) in its
    first ``2 n_fixed + len(W)`` entries and ``z`` the multipliers of every row.
    """
    N = B.shape[0]
    m = ks.shape[0]
    kw = W.shape[0]
    me = 2 * n_fixed
    k = me + kw
    for i in range(kw):
        if W[i] < 0 or W[i] >= m:
            return OUT_OF_RANGE, 0.0
    if k > 2 * N:
        return TOO_MANY, 0.0
    xn = np.empty(2 * N)
    _axes_product(B, q, N, xn[:N], xn[N:])  # x_n = P^-1 q
    # per row c: its axis weights, its sample (G) or jerk (A), d_c and (C x_n)_c + d_c
    S = np.empty((k, k))
    wx = np.empty(k)
    wy = np.empty(k)
    idx = np.empty(k, np.int64)
    _assemble(B, R, Q, ks, nrm, W, kw, n_fixed, S, wx, wy, idx)
    d = np.empty(k)
    t = np.empty(k)
    for c in range(me):
        j = idx[c]
        d[c] = b[c]
        t[c] = (xn[j] if c < n_fixed else xn[N + j]) + d[c]
    for i in range(kw):
        c = me + i
        kr = idx[c]
        d[c] = h[W[i]]
        zx = 0.0
        zy = 0.0
        for j in range(N):
            zx += R[kr, j] * q[j]
            zy += R[kr, j] * q[N + j]
        t[c] = wx[c] * zx + wy[c] * zy + d[c]  # a_r . (Pzu x_n)_k + h_r
    if not _cholesky(S, k, dep_thr):  # the dependence rule (not dposv's sign test alone)
        return SINGULAR, 0.0
    mu = t.copy()
    _chol_solve(S, k, mu)
    # x = -x_n + P^-1 C' mu: per row, mu_c w_c times R_k (G) or B_j (A)
    for i in range(2 * N):
        x[i] = -xn[i]
    for c in range(k):
        ax = mu[c] * wx[c]
        ay = mu[c] * wy[c]
        row = R[idx[c]] if c >= me else B[idx[c]]
        for i in range(N):
            x[i] += ax * row[i]
            x[N + i] += ay * row[i]
    for c in range(k):
        lam[c] = -mu[c]
    obj = 0.0
    for i in range(2 * N):
        obj += q[i] * x[i]
    for c in range(k):
        obj -= lam[c] * d[c]
    obj *= 0.5
    for r in range(m):
        z[r] = 0.0
    if not check:
        for i in range(kw):
            z[W[i]] = lam[me + i]
        return OPTIMAL, obj
    # feasibility of every row: Z = Pzu [x^x, x^y] (rows of the lower triangle)
    Zx = np.empty(N)
    Zy = np.empty(N)
    _zmp(M, x, N, Zx, Zy)
    gmax = -np.inf
    for r in range(m):
        g = nrm[r, 0] * Zx[ks[r]] + nrm[r, 1] * Zy[ks[r]] - h[r]
        if not g <= gmax:
            gmax = g  # a NaN stays (and fails the test below)
            if not g <= feas_tol:
                return INFEASIBLE, obj
    for i in range(kw):
        r = W[i]
        g = nrm[r, 0] * Zx[ks[r]] + nrm[r, 1] * Zy[ks[r]] - h[r]
        if not g >= -feas_tol:
            return WORKING_ROW, obj
    if me:
        bmax = 1.0
        for c in range(me):
            bmax = max(bmax, abs(b[c]))
        for c in range(me):
            j = idx[c] if c < n_fixed else N + idx[c]
            if not abs(x[j] - b[c]) <= feas_tol * bmax:
                return EQUALITY, obj
    if kw:
        lmax = 1.0
        lmin = np.inf
        for c in range(k):
            lmax = max(lmax, abs(lam[c]))
        for i in range(kw):
            lmin = min(lmin, lam[me + i])
        worst = -lmin
        if worst > 0.0 and worst > dual_tol * lmax:
            return NEGATIVE, obj
        for i in range(kw):
            v = lam[me + i]
            if worst > 0.0 and v < 0.0:
                v = 0.0  # within dual_tol of 0
                lam[me + i] = 0.0
            z[W[i]] = v
    return OPTIMAL, obj


_FIRST_ARGS = (
    F1,
    F1,
    F1,
    F2,
    F2,
    F2,
    F2,
    LAYOUT_I1,
    LAYOUT_F2,
    I1,
    types.int64,
    types.float64,
    types.float64,
    types.float64,
    types.boolean,
    F1W,
    F1W,
    F1W,
)


@njit(
    signatures(types.Tuple((types.int64, types.float64)), *_FIRST_ARGS),
    cache=True, nogil=True, fastmath=True,
)  # fmt: skip
def _first_subproblem(
    q,
    h,
    b,
    B,
    R,
    Q,
    M,
    ks,
    nrm,
    W,
    n_fixed,
    feas_tol,
    dual_tol,
    dep_thr,
    check,
    x,
    lam,
    z,
):  # noqa: ANN001, ANN202
    """Kernel of :func:`first_subproblem`."""
    return _first_core(
        q, h, b, B, R, Q, M, ks, nrm, W, n_fixed, feas_tol, dual_tol, dep_thr, check, x, lam, z
    )


#: the packed guess tables (:func:`pack_guess_tables`): a header of this many int64 ...
GUESS_HEADER = 8
# ... at these positions: previous rows, base size, release, the two split maps'
# columns, the two tables' monotonicity (the last is reserved)
_GM, _GB, _GREL, _GC_LO, _GC_HI, _GMONO_LO, _GMONO_HI = range(7)


def pack_guess_tables(
    lo: np.ndarray,
    hi: np.ndarray,
    last: np.ndarray,
    base: np.ndarray,
    release: int,
    split_lo: np.ndarray,
    split_hi: np.ndarray,
    offsets: np.ndarray,
) -> np.ndarray:
    """The tables of one pair of layouts as the one int64 array :func:`guess_first` reads.

    ``[header; lo; hi; last; base; split_lo; split_hi; offsets]``: per previous
    row r (m of them) its image ``lo[r]`` / ``hi[r]`` (-1: none) and whether it
    is on the last sample, the sorted state-free rows ``base``, the split maps
    (5, 0) or (5, m) each, the new layout's row offsets.  The header
    says whether each table is non-decreasing over the rows it maps (then the
    images of a sorted working set come out sorted, and the guess is a merge
    with ``base`` in O(|W| + |base|) instead of a scan of the m new rows).
    One array, so the compiled call takes one argument for all of them.
    """
    lo, hi = (np.asarray(t, dtype=np.int64) for t in (lo, hi))
    base = np.asarray(base, dtype=np.int64)
    m = lo.shape[0]
    c_lo, c_hi = split_lo.shape[1], split_hi.shape[1]
    if c_lo not in (0, m) or c_hi not in (0, m):
        raise ValueError(f"split maps need 0 or {m} columns, got {c_lo} and {c_hi}")
    if base.size and np.any(np.diff(base) <= 0):
        raise ValueError("base rows must be sorted and unique")

    def monotone(t: np.ndarray) -> int:
        v = t[t >= 0]
        return int(v.size < 2 or bool(np.all(np.diff(v) >= 0)))

    head = np.zeros(GUESS_HEADER, dtype=np.int64)
    head[[_GM, _GB, _GREL, _GC_LO, _GC_HI, _GMONO_LO, _GMONO_HI]] = (
        m, base.size, release, c_lo, c_hi, monotone(lo), monotone(hi)
    )  # fmt: skip
    parts = [head, lo, hi, np.asarray(last, dtype=np.int64), base]
    parts += [
        np.asarray(split_lo, dtype=np.int64).ravel(),
        np.asarray(split_hi, dtype=np.int64).ravel(),
    ]
    parts.append(np.asarray(offsets, dtype=np.int64))
    return np.ascontiguousarray(np.concatenate(parts))


@njit(cache=True, nogil=True, fastmath=True)
def _guess_rows(prev_ws, pack, rows, mark):  # noqa: ANN001, ANN202
    """The guess of :func:`guess_first` into ``rows``; returns its size (-1: a row out of range).

    With n_K the rows of W on the previous window's last sample, each row r goes
    to ``lo[r]`` (n_K <= 1) or ``hi[r]`` (n_K >= 2) when >= 0, the state-free
    rows ``base`` are added and ``release`` (if >= 0) removed
    (:class:`walkqp.solver.guessmap.PairMap`).  The split-interval rule
    (:class:`walkqp.solver.guessmap.SplitMap` as rows: per previous row its
    candidacy, new sample, sample, polygon-edge key and edge; no columns when it
    cannot apply) adds, for a row of W and the last earlier row of W with the
    same key on an adjacent sample whose new samples are more than one apart,
    that edge's rows on the new samples in between.

    A sorted W under a non-decreasing table, the split rule not applying, is
    merged with ``base`` in one pass; otherwise the new rows are marked in
    ``mark`` (float scratch of the new window's size) and scanned.
    """
    H = GUESS_HEADER
    m, nb, release = pack[_GM], pack[_GB], pack[_GREL]
    c_lo, c_hi = pack[_GC_LO], pack[_GC_HI]
    last = pack[H + 2 * m : H + 3 * m]
    nw = prev_ws.shape[0]
    n_last = 0
    ordered = True
    for i in range(nw):
        r = prev_ws[i]
        if r < 0 or r >= m:
            return -1
        n_last += last[r]
        if i and r <= prev_ws[i - 1]:
            ordered = False
    hi_side = n_last >= 2
    table = pack[H + m : H + 2 * m] if hi_side else pack[H : H + m]
    base = pack[H + 3 * m : H + 3 * m + nb]
    c = c_hi if hi_side else c_lo
    s0 = H + 3 * m + nb + (5 * c_lo if hi_side else 0)
    sp = pack[s0 : s0 + 5 * c]
    off = pack[H + 3 * m + nb + 5 * (c_lo + c_hi) :]
    split = False
    if c:
        n_c = 0
        for i in range(nw):
            n_c += sp[prev_ws[i]]  # row 0 of the split map: candidacy
        split = n_c >= 2
    if ordered and not split and pack[_GMONO_HI if hi_side else _GMONO_LO]:
        kw = 0
        prev = -1
        j = 0
        for i in range(nw + 1):
            s = table[prev_ws[i]] if i < nw else m + nb + 2**62  # past every row: flush base
            if s < 0:
                continue
            while j < nb and base[j] <= s:
                v = base[j]
                j += 1
                if v != release and v != prev:
                    rows[kw] = v
                    kw += 1
                    prev = v
            if i < nw and s != release and s != prev:
                rows[kw] = s
                kw += 1
                prev = s
        return kw
    n_new = mark.shape[0]
    for t in range(n_new):
        mark[t] = 0.0
    for i in range(nw):
        s = table[prev_ws[i]]
        if s >= 0:
            mark[s] = 1.0
    if split:
        smp, ksp, key, edg = sp[c : 2 * c], sp[2 * c : 3 * c], sp[3 * c : 4 * c], sp[4 * c :]
        for i in range(nw):
            r = prev_ws[i]
            kn = smp[r]
            if kn < 0:
                continue
            # the last earlier row of W with this key and an image (the reference's runs)
            for j in range(i - 1, -1, -1):
                rj = prev_ws[j]
                if smp[rj] >= 0 and key[rj] == key[r]:
                    if abs(ksp[rj] - ksp[r]) == 1 and abs(smp[rj] - kn) > 1:
                        for t in range(min(smp[rj], kn) + 1, max(smp[rj], kn)):
                            mark[off[t] + edg[r]] = 1.0
                    break
    for i in range(nb):
        mark[base[i]] = 1.0
    if release >= 0:
        mark[release] = 0.0
    kw = 0
    for t in range(n_new):
        if mark[t] != 0.0:
            rows[kw] = t
            kw += 1
    return kw


@njit(
    signatures(
        types.Tuple((types.int64, types.float64, types.int64)),
        I1, I1, I1W, *_FIRST_ARGS[:9], types.int64, types.float64, types.float64, types.float64,
        F1W, F1W, F1W,
    ),
    cache=True, nogil=True, fastmath=True,
)  # fmt: skip
def _guess_first(
    prev_ws,
    pack,
    rows,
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
    feas_tol,
    dual_tol,
    dep_thr,
    x,
    lam,
    z,
):  # noqa: ANN001, ANN202
    """The guess (:func:`_guess_rows`, into ``rows``), then the first subproblem on it, in one call.

    ``z`` is the guess's scratch before the subproblem writes it.  Returns
    (code, objective, number of guessed rows).
    """
    kw = _guess_rows(prev_ws, pack, rows, z)
    if kw < 0:
        return OUT_OF_RANGE, 0.0, 0
    code, obj = _first_core(
        q, h, b, B, R, Q, M, ks, nrm, rows[:kw], n_fixed, feas_tol, dual_tol, dep_thr, True, x,
        lam, z,
    )  # fmt: skip
    return code, obj, kw


def first_subproblem(
    q: np.ndarray,
    h: np.ndarray,
    b: np.ndarray | None,
    n_fixed: int,
    structure: object,
    data: object,
    working_set: np.ndarray,
    *,
    feas_tol: float = 1e-9,
    dual_tol: float = 1e-10,
    dep_tol: float = DEP_TOL,
    check: bool = True,
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, float]:
    r"""The equality-constrained subproblem on W in the walking structure, and its optimality test.

    The same mathematics as :func:`walkqp.solver.equality.solve_working_set`
    (``check=True``) or :func:`walkqp.solver.equality.solve_equality`
    (``check=False``) on the window's QP, through ``G = E Pzu`` (module
    docstring): it returns the code :data:`OPTIMAL` exactly when those return
    an optimal result (up to rounding), with the same x and multipliers.

    Parameters
    ----------
    q, h : the window's gradient (2N,) and right-hand sides (m,).
    b, n_fixed : the fixed jerks of (16c), ``[u^x_0..u^x_{j-1}, u^y_0..]`` (2 n_fixed,),
        for A rows that select them (``WindowBuilder.fixed_rows``), or None and 0.
    structure : the window's :class:`walkqp.mpc.structure.WindowStructure`
        (``row_sample``, ``normals``).
    data : its :class:`walkqp.mpc.window.SamplingData` (``Hinv_block``,
        ``Pzu_Hinv``, ``Pzu_Hinv_Pzu``).
    working_set : (k,) intp array of rows of G.
    feas_tol, dual_tol, dep_tol : as for :func:`walkqp.solver.equality.solve_working_set`
        (W is refused, :data:`SINGULAR`, by the same dependence rule).

    Returns
    -------
    (code, x, lam, z, objective): code as the module constants; lam = [y; z_W]
    (qpsolvers' signs), z (m,) the inequality multipliers (zero off W).
    """
    N = data.Hinv_block.shape[0]
    m = structure.row_sample.shape[0]
    W = np.asarray(working_set, dtype=np.intp)
    x = np.empty(2 * N)
    lam = np.empty(2 * n_fixed + W.shape[0])
    z = np.empty(m)
    code, obj = _first_subproblem(
        q, h, _EMPTY if b is None else b, data.Hinv_block, data.Pzu_Hinv, data.Pzu_Hinv_Pzu,
        structure.Pzu, structure.row_sample, structure.normals, W, n_fixed,
        feas_tol, dual_tol, threshold(dep_tol), check, x, lam, z,
    )  # fmt: skip
    return code, x, lam, z, obj


_EMPTY = np.zeros(0)


def supports(data: object) -> bool:
    """Whether ``data`` (a sampling sequence's precomputation) has what the kernel reads."""
    return all(
        getattr(data, name, None) is not None for name in ("Hinv_block", "Pzu_Hinv", "Pzu_Hinv_Pzu")
    )


def fixes_leading_jerks(A: np.ndarray, n_fixed: int) -> bool:
    """Whether ``A`` is (16c)'s ``[e_j', 0; 0, e_j']``, j < n_fixed (the kernel's A rows)."""
    if A.ndim != 2 or A.shape[0] != 2 * n_fixed or A.shape[1] % 2:
        return False
    N = A.shape[1] // 2
    ref = np.zeros_like(A)
    j = np.arange(n_fixed)
    ref[j, j] = 1.0
    ref[n_fixed + j, N + j] = 1.0
    return bool(np.array_equal(A, ref))


def guess_first(
    prev_ws: np.ndarray,
    pack: np.ndarray,
    q: np.ndarray,
    h: np.ndarray,
    b: np.ndarray | None,
    n_fixed: int,
    structure: object,
    data: object,
    *,
    feas_tol: float = 1e-9,
    dual_tol: float = 1e-10,
    dep_tol: float = DEP_TOL,
    scratch: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
    """The guess of III-C from its precomputed tables, then :func:`first_subproblem` on it.

    ``pack`` = a :class:`walkqp.solver.guessmap.PairMap`'s ``kernel`` (the
    tables as :func:`pack_guess_tables` lays them out); the guess is the map's
    :meth:`~walkqp.solver.guessmap.PairMap.guess` of ``prev_ws``.  ``scratch``
    = :func:`guess_scratch` buffers that a caller solving window after window
    keeps (the guess and the multipliers go there, not to new arrays of the
    window's full size; the guessed rows come back as a copy, ``lam`` as a view
    of the scratch that the next call overwrites).

    Returns (code, x, lam, z, objective, guessed rows); lam = [y; z_W] in its
    first ``2 n_fixed + len(rows)`` entries.
    """
    m = h.shape[0]
    if scratch is None:
        rows, lam = guess_scratch(m, n_fixed)
    else:
        rows, lam = scratch
        if rows.shape[0] < m or lam.shape[0] < 2 * n_fixed + m:
            raise ValueError(f"scratch too small for {m} rows and {n_fixed} fixed jerks")
    x = np.empty(q.shape[0])
    z = np.empty(m)
    code, obj, kw = _guess_first(
        prev_ws, pack, rows, q, h, _EMPTY if b is None else b, data.Hinv_block, data.Pzu_Hinv,
        data.Pzu_Hinv_Pzu, structure.Pzu, structure.row_sample, structure.normals, n_fixed,
        feas_tol, dual_tol, threshold(dep_tol), x, lam, z,
    )  # fmt: skip
    return code, x, lam, z, obj, (rows[:kw] if scratch is None else rows[:kw].copy())


def guess_scratch(m: int, n_fixed: int) -> tuple[np.ndarray, np.ndarray]:
    """Buffers for :func:`guess_first` on windows of up to ``m`` rows: (rows (m,) intp,
    lam (2 n_fixed + m,))."""
    return np.empty(m, dtype=np.intp), np.empty(2 * n_fixed + m)
