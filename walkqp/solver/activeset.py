"""Primal active-set QP solver with hot start (Dimitrov et al., ICRA 2008, Sec. IV).

The solver treats strictly convex quadratic programs in qpsolvers' convention::

    minimize    1/2 x' P x + q' x
    subject to  G x <= h,     A x = b           (P symmetric positive definite)

with the standard primal active-set method of Nocedal & Wright, *Numerical
Optimization* (2nd ed.), Algorithm 16.3.  Starting from a feasible point x0 and
a working set W0 (a guess of the active inequalities, Sec. III-C of the paper),
every iteration solves the equality-constrained subproblem on W

    x_W = argmin 1/2 x'Px + q'x   s.t.  C_W x = h_W,

where C_W stacks the equality rows and the working inequality rows (the same
as N&W's step subproblem ``min_p 1/2 p'Pp + g'p, C_W p = 0`` with
p = x_W - x when x lies on the working rows, and self-correcting when it lies
on them only within ``feas_tol``).  If p = 0 the Lagrange multipliers
lambda_W of the subproblem are those of the QP restricted to W; the point is
optimal when every inequality multiplier is >= 0, otherwise the most negative
one is dropped.  If p != 0 the step length is
``alpha = min(1, min_{i not in W, G_i p > 0} (h_i - G_i x) / (G_i p))`` and the
blocking row (if any) is added.

The linear algebra is in :mod:`walkqp.solver.linalg`, the resolution of
degenerate vertices in :mod:`walkqp.solver.degenerate`, the first subproblem
on a guess in :mod:`walkqp.solver.equality`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from walkqp.solver.degenerate import _resolve_vertex
from walkqp.solver.dependence import DEP_TOL, independent, threshold
from walkqp.solver.linalg import (
    _INF,
    _cholesky,
    _daxpy,
    _ddot,
    _dtrmv,
    _dtrsv,
    _dtrtrs,
    _idamax,
    _perf,
    _qr_columns,
    _remove_column,
    _tri_handle,
    _workspace,
)
from walkqp.solver.phase1 import find_feasible_point
from walkqp.solver.result import ActiveSetResult, _result
from walkqp.solver.sampled import SampledRows


def solve_active_set(
    P: np.ndarray | None,
    q: np.ndarray,
    G: np.ndarray | None,
    h: np.ndarray | None,
    A: np.ndarray | None = None,
    b: np.ndarray | None = None,
    *,
    x0: np.ndarray | None,
    working_set: Iterable[int] = (),
    chol: Any = None,
    max_iter: int = 1000,
    time_limit: float | None = None,
    feas_tol: float = 1e-9,
    dual_tol: float = 1e-10,
    dep_tol: float = DEP_TOL,
    step_tol: float = 1e-12,
    chol_inv: np.ndarray | None = None,
) -> ActiveSetResult:
    r"""Primal active-set method (N&W Alg. 16.3) from a feasible point and a guess.

    Solves ``min 1/2 x'Px + q'x  s.t.  G x <= h,  A x = b`` for symmetric
    positive definite P (see the module docstring for the linear algebra and
    the anti-cycling rule).  This is the low-level, hot-loop entry point: it
    performs only cheap checks (shapes, x0 feasibility); :func:`solve_qp`
    validates its inputs thoroughly.

    Parameters
    ----------
    P : (n, n) array or None
        Hessian.  Only read (lower triangle, LAPACK dpotrf) when ``chol`` is
        None; may be None when ``chol`` is given.
    q : (n,) array
    G, h : (m, n), (m,) arrays or None
        Inequalities ``G x <= h``; ``h`` may contain ``+inf`` (never active).
    A, b : (p, n), (p,) arrays or None
        Equalities ``A x = b``; they are always in the working set (rows
        linearly dependent on previous ones are skipped, with y_i = 0).
    x0 : (n,) array or None
        Feasible start: ``G x0 - h <= feas_tol`` and
        ``|A x0 - b| <= feas_tol * max(1, ||b||_inf)`` componentwise; otherwise
        the status is ``"infeasible_start"`` and x = x0.  ``None`` runs
        :func:`find_feasible_point` (phase 1 LP) first.
    working_set : iterable of int
        Guess W0 of active inequality rows.  A row is kept iff it is active at
        x0 (``h_i - G_i x0 <= feas_tol``) and linearly independent of the
        equality rows and of the rows kept before it.  Repeated indices are
        ignored; an out-of-range index raises ValueError.
    chol : array or (c, lower) tuple, optional
        Lower Cholesky factor L with P = L L' (the paper pre-factorises H
        off-line).  When given P is not factorised (nor read) again.
    max_iter : int
        Maximum number of iterations (subproblem solves).  On exhaustion the
        current feasible iterate and working set are returned with status
        ``"iteration_limit"``.
    time_limit : float, optional
        Wall-clock budget in seconds (``time.perf_counter``), checked once per
        iteration; on expiry status ``"time_limit"`` with the current feasible
        iterate.
    feas_tol : float
        Absolute primal feasibility / activity tolerance.
    dual_tol : float
        Optimality when ``min_i lambda_i >= -dual_tol * max(1, ||lambda||_inf)``.
    dep_tol : float
        Linear-dependence threshold on ``||v_perp|| / ||v||`` (sine of the
        angle, in the metric of P^{-1}, between a new row and the span of the
        working set): a row is dependent when ``||v_perp||^2 <= (dep_tol^2 +
        64 eps) ||v||^2``, the rule of :mod:`walkqp.solver.dependence` (with its
        rounding floor, so that the verdict does not depend on the BLAS kernel).
    step_tol : float
        The subproblem step p = x_W - x is zero when ``||p||_inf <= step_tol *
        max(1, ||x||_inf)``; x is then set to x_W.
    chol_inv : (n, n) array, optional
        L^{-1} (lower triangular with exact zeros above the diagonal), e.g.
        precomputed with ``scipy.linalg.lapack.dtrtri`` next to ``chol``.
        When given (together with ``chol`` or P), every solve with L or L'
        becomes a product with it (BLAS gemv/gemm), which is faster at this
        size (about 7 us per hot-started solve at n = 150).

    Returns
    -------
    ActiveSetResult
    """
    tstart = _perf()
    dep_thr = threshold(dep_tol)
    q = np.asarray(q, dtype=float)
    if q.ndim != 1:
        q = q.reshape(-1)
    n = q.shape[0]
    if n == 0:
        raise ValueError("the problem has no variables")
    if G is not None and not isinstance(G, SampledRows):
        G = np.asarray(G, dtype=float)
    if G is None or G.size == 0:
        G = np.empty((0, n))
        h = np.empty(0)
    else:
        h = np.asarray(h, dtype=float)
        if h.ndim != 1:
            h = h.reshape(-1)
        if G.ndim != 2 or G.shape[1] != n or h.shape[0] != G.shape[0]:
            raise ValueError(f"inconsistent shapes: q {q.shape}, G {G.shape}, h {h.shape}")
    m = G.shape[0]
    if A is not None:
        A = np.asarray(A, dtype=float)
    if A is None or A.size == 0:
        A = None
        me = 0
    else:
        b = np.asarray(b, dtype=float).reshape(-1)
        me = A.shape[0]
        if A.ndim != 2 or A.shape[1] != n or b.shape[0] != me:
            raise ValueError(f"inconsistent shapes: q {q.shape}, A {A.shape}, b {b.shape}")

    # -- Cholesky factor of P ------------------------------------------------
    if chol is None:
        if P is None:
            raise ValueError("either P or chol must be given")
        T, low = _cholesky(np.asarray(P, dtype=float)), 1
    else:
        T, low = _tri_handle(chol, n)
    tr_solve_L = 0 if low else 1  # trans flag for L y = v
    tr_solve_Lt = 1 if low else 0  # trans flag for L' y = v
    Li = None  # dense L^{-1}: solves become products
    if chol_inv is not None:
        Li = np.asarray(chol_inv, dtype=float)
        if Li.shape != (n, n):
            raise ValueError(f"chol_inv must have shape {(n, n)}, got {Li.shape}")
    LiT = None if Li is None else Li.T

    # -- start point -----------------------------------------------------------
    if x0 is None:
        xf, st = find_feasible_point(G, h, A, b, feas_tol=feas_tol, n=n)
        if xf is None:
            x = np.zeros(n)
            return _result(
                x,
                None if A is None else np.zeros(me),
                np.zeros(m),
                T,
                low,
                q,
                "infeasible" if st == "infeasible" else "infeasible_start",
                [],
                0,
                0,
                0,
                0,
            )
        x0 = xf
    x = np.array(x0, dtype=float).reshape(-1)
    if x.shape[0] != n:
        raise ValueError(f"x0 has length {x.shape[0]}, expected {n}")
    y_out = None if A is None else np.zeros(me)
    z_out = np.zeros(m)
    if not np.isfinite(x).all():
        return _result(x, y_out, z_out, T, low, q, "infeasible_start", [], 0, 0, 0, 0)
    r = h - G @ x if m else np.empty(0)  # inequality slacks, >= 0 when feasible
    eq_tol = 0.0
    if me:
        re = b - A @ x
        eq_tol = feas_tol * max(1.0, float(np.abs(b).max()))
        if not float(np.abs(re).max()) <= eq_tol:
            return _result(x, y_out, z_out, T, low, q, "infeasible_start", [], 0, 0, 0, 0)
    if m and not float(r.min()) >= -feas_tol:
        return _result(x, y_out, z_out, T, low, q, "infeasible_start", [], 0, 0, 0, 0)

    # -- initial working set: equalities + guessed rows active at x0 ------------
    guess: list[int] = []
    if working_set is not None:
        seen: set[int] = set()
        for i in working_set:
            i = int(i)
            if i < 0 or i >= m:
                raise ValueError(f"working_set index {i} out of range [0, {m})")
            if i not in seen:
                seen.add(i)
                if r[i] <= feas_tol:
                    guess.append(i)
    kmax = min(n, me + m)
    kcap = max(kmax, 1)
    Q, R, Rf, hw, cq = _workspace(n, kcap)
    ldr = R.shape[0]
    eq_rows: list[int] = []  # equality rows kept (independent)
    widx: list[int] = []  # inequality rows in W, in order
    k = 0
    wq = _dtrsv(T, q, lower=low, trans=tr_solve_L) if Li is None else Li @ q  # L^{-1} q
    if me or guess:
        if me and guess:
            C = np.vstack((A, G[guess]))
        elif me:
            C = A
        else:
            C = G[guess]
        if Li is None:
            V, info = _dtrtrs(T, C.T, lower=low, trans=tr_solve_L)  # L^{-1} C'
            if info != 0:
                return _result(x, y_out, z_out, T, low, q, "singular", [], 0, 0, 0, 0)
        else:
            V = (C @ LiT).T  # (C L^{-T})' = L^{-1} C', Fortran-ordered
        Qw, Rw, keep = _qr_columns(V, dep_tol)
        k = Qw.shape[1]
        if keep is None:
            eq_rows = list(range(me))
            widx = guess
        else:
            for j in np.flatnonzero(keep).tolist():
                if j < me:
                    eq_rows.append(j)
                else:
                    widx.append(guess[j - me])
        if k:
            Q[:, :k] = Qw
            R[:k, :k] = Rw
            cq[:k] = Qw.T @ wq
            ke = len(eq_rows)
            if ke:
                hw[:ke] = b if ke == me else b[eq_rows]
            if widx:
                hw[ke:k] = h[widx]
    ke = len(eq_rows)

    notW = np.ones(m, dtype=bool)
    if widx:
        notW[widx] = False
    mbuf = np.empty(m, dtype=bool)

    it = added = removed = local = 0
    dropped_here = False  # a row was dropped at the current point (no positive step since)
    skip_active = False  # after an NNLS resolution: active rows cannot block
    local_opt = False  # the last NNLS resolution certified optimality of x
    cert = None  # its multipliers (rows, z_rows, y_eq)
    use_cert = False
    at_xw = False  # x is the subproblem solution x_W of the current W (u = L'x = -vec)
    status = "iteration_limit"
    lam = None  # multipliers of the last stationary point (aligned with W)
    vec = wq

    while True:
        if it >= max_iter:
            status = "iteration_limit"
            break
        if time_limit is not None and _perf() - tstart > time_limit:
            status = "time_limit"
            break
        it += 1

        # ---- equality-constrained subproblem on W ----------------------------
        #   c = R^{-T} h_W + Q' L^{-1} q,  x_W = -L^{-T} (L^{-1} q - Q c),
        #   lambda_W = -R^{-1} c,  p = x_W - x
        if k:
            Rk = R[:k, :k].copy(order="F")
            c = _dtrsv(Rk, hw[:k], trans=1)
            c += cq[:k]
            vec = wq - Q[:, :k] @ c
        else:
            Rk = c = None
            vec = wq
        if Li is None:
            xw = _dtrsv(T, vec, lower=low, trans=tr_solve_Lt)  # = -x_W
        else:
            xw = LiT @ vec
        pn = xw + x  # = -p
        xmax = abs(x[_idamax(x)])
        pmax = abs(pn[_idamax(pn)])
        if pmax > step_tol * (xmax if xmax > 1.0 else 1.0):
            alpha = 1.0
            blk = -1
            vnew = None
            if m:
                Gpn = G @ pn  # = -G p
                np.less(Gpn, 0.0, out=mbuf)  # G_i p > 0: rows that can block
                mbuf &= notW
                if skip_active:
                    mbuf &= r > feas_tol
                    skip_active = False
                idx = np.flatnonzero(mbuf)
                if idx.size:
                    rat = r[idx] / Gpn[idx]  # = -(h_i - G_i x) / (G_i p)
                    while True:
                        # first maximum = smallest row index among exact ties;
                        # slightly violated rows (r < 0, within tol) block at 0
                        j = int(rat.argmax())
                        a = -float(rat[j])
                        if not a < 1.0:
                            break
                        if a < 0.0:
                            a = 0.0
                        i = int(idx[j])
                        # prepare the new column (CGS2); reject rows dependent on W
                        if Li is None:
                            v = _dtrsv(T, G[i], lower=low, trans=tr_solve_L)
                        else:
                            v = Li @ G[i]
                        nv2 = _ddot(v, v)
                        h1 = None
                        if k:
                            Qk = Q[:, :k]
                            h1 = Qk.T @ v
                            v -= Qk @ h1
                            h2 = Qk.T @ v
                            v -= Qk @ h2
                            h1 += h2
                        rho2 = _ddot(v, v)
                        rho = math.sqrt(rho2)
                        if k >= kcap or not independent(rho2, nv2, dep_thr):
                            rat[j] = -_INF
                            continue
                        blk, alpha, vnew = i, a, (v, h1, rho)
                        break
            if blk >= 0:
                degenerate = r[blk] <= feas_tol
                if degenerate and dropped_here:
                    # ---- anti-cycling: resolve the degenerate vertex exactly ----
                    local += 1
                    w = _dtrmv(T, x, lower=low, trans=tr_solve_Lt)
                    w += wq  # L^{-1} (P x + q)
                    out = _resolve_vertex(
                        T, low, G, A, x, w, r, Q, R, eq_rows, widx, feas_tol, dep_tol, step_tol
                    )
                    if out is None:
                        status = "singular"
                        break
                    k, new_widx, opt, cert = out
                    old = set(widx)
                    new = set(new_widx)
                    added += len(new - old)
                    removed += len(old - new)
                    notW[widx] = True
                    widx = new_widx
                    notW[widx] = False
                    if k > ke:
                        hw[ke:k] = h[widx]
                    if k:
                        cq[:k] = Q[:, :k].T @ wq
                    dropped_here = False
                    skip_active = not opt
                    local_opt = opt
                    at_xw = False
                    continue
                if alpha > 0.0:
                    _daxpy(pn, x, a=-alpha)  # x + alpha p
                    _daxpy(Gpn, r, a=alpha)  # h - G (x + alpha p)
                if not degenerate:
                    dropped_here = False
                    local_opt = False
                v, h1, rho = vnew
                v /= rho
                Q[:, k] = v
                if k:
                    R[:k, k] = h1
                R[k, k] = rho
                hw[k] = h[blk]
                cq[k] = _ddot(v, wq)
                k += 1
                widx.append(blk)
                notW[blk] = False
                added += 1
                at_xw = False
                continue
            # ---- full step: x <- x_W, whose multipliers are lambda_W ----
            if m:
                r += Gpn
            dropped_here = False
            local_opt = False
        np.negative(xw, out=x)  # x = x_W (a zero or full step)
        at_xw = True

        # ---- stationary on W: multipliers lambda_W = -R^{-1} c ---------------
        if k > ke:
            lam = _dtrsv(Rk, c)
            lam *= -1.0
            li = lam[ke:k]
            jm = int(li.argmin())
            lmin = float(li[jm])
            if not math.isfinite(float(lam.sum())):
                status = "singular"
                break
            if lmin < 0.0 and lmin < -dual_tol * max(1.0, abs(float(lam[_idamax(lam)]))):
                if local_opt:
                    # the rebuilt (independent) working set does not reproduce
                    # the NNLS certificate: report the certificate's multipliers
                    use_cert = True
                else:
                    # drop working row ke + jm (most negative; ties: earliest)
                    _remove_column(Q, R, Rf, ldr, hw, k, ke + jm)
                    k -= 1
                    i = widx.pop(jm)
                    notW[i] = True
                    removed += 1
                    dropped_here = True
                    if k:
                        cq[:k] = Q[:, :k].T @ wq
                    at_xw = False
                    continue
        elif k:
            lam = _dtrsv(Rk, c)
            lam *= -1.0
        else:
            lam = None
        status = "optimal"
        break

    if not math.isfinite(float(x.sum())):
        status = "singular"  # never report a non-finite point

    # ---- multipliers of the final working set ------------------------------
    if status != "optimal" and k:
        # least-squares estimate at x: lambda = -R^{-1} Q' L^{-1} (P x + q)
        w = _dtrmv(T, x, lower=low, trans=tr_solve_Lt)
        w += wq
        lam = _dtrsv(R[:k, :k].copy(order="F"), Q[:, :k].T @ w)
        lam *= -1.0
    if use_cert and cert is not None:
        rows, zr, ye = cert
        z_out[rows] = zr
        if y_out is not None and ke:
            y_out[eq_rows] = ye
    elif k and lam is not None and lam.shape[0] == k:
        if y_out is not None and ke:
            y_out[eq_rows] = lam[:ke]
        if k > ke:
            z_out[widx] = np.maximum(lam[ke:k], 0.0)
    u = None
    if at_xw:
        u = -vec  # L' x_W = Q c - L^{-1} q
    return _result(x, y_out, z_out, T, low, q, status, widx, it, added, removed, local, u)
