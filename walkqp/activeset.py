r"""Primal active-set QP solver with hot start (Dimitrov et al., ICRA 2008, Sec. IV).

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

Range-space linear algebra (factorization update scheme)
--------------------------------------------------------
With the Cholesky factor P = L L' (given by the caller or computed once with
LAPACK ``dpotrf``) the subproblem is solved in the transformed variable
u = L' x, in which ``f = 1/2 ||u + L^{-1} q||^2 + const`` and the working
rows read ``V' u = h_W``:

* ``V = L^{-1} C_W'`` (n x k) is kept as a thin QR factorization V = Q R,
  Q (n x k) with orthonormal columns and R (k x k) upper triangular, i.e. the
  Goldfarb-Idnani / Gill-Murray range-space representation restricted to the
  range of the constraints.  ``wq = L^{-1} q`` is computed once per solve and
  ``Q' wq`` is kept alongside Q.
* Subproblem: with ``c = R^{-T} h_W + Q' wq``
  ``lambda_W = -R^{-1} c``  and  ``x_W = -L^{-T} (wq - Q c)``
  (u_W = Q c - wq is the projection of -wq onto {V'u = h_W}); per iteration
  one triangular solve with L (BLAS ``dtrsv``), one product with Q and two
  k x k triangular solves.
* **Adding** a row c: v = L^{-1} c is orthogonalised against Q by classical
  Gram-Schmidt with one re-orthogonalisation (CGS2); the new column of R is
  [Q'v; ||v_perp||] and the new column of Q is v_perp / ||v_perp||.  The row is
  declared *linearly dependent* on the working set when
  ``||v_perp|| <= dep_tol * ||v||`` and is then never added.
* **Removing** column j: the column is deleted from R, which becomes upper
  Hessenberg; Givens rotations (BLAS ``drot``) on rows j..k-1 of R restore the
  triangle and the same rotations are applied to columns j..k-1 of Q.
* Q and R live in per-thread buffers reused across calls (no allocation of
  n x n arrays in the hot loop); with ``chol_inv = L^{-1}`` every solve with L
  becomes a BLAS product.
* The initial working set (equality rows first, then the guessed rows in the
  order given) is factorised in one go with LAPACK ``dgeqrf``/``dorgqr``;
  ``|R_jj| <= dep_tol ||V_j||`` flags column j as dependent on the previous
  ones, and such columns are dropped (the guess is not trusted).

Degeneracy and anti-cycling
---------------------------
Ties in the ratio test are broken by the smallest row index (Bland-style), ties
between equally negative multipliers by the earliest working-set position.
A zero-length step (the blocking row is already active) is accepted as usual
unless a constraint has been dropped at the current point since the last
positive step -- the only situation in which the method can cycle.  In that
case the degenerate vertex is resolved exactly: the local cone problem
``min 1/2 d'Pd + g'd  s.t.  A d = 0,  G_i d <= 0 for all rows active at x``
is solved through its dual, a non-negative least-squares problem
``min_{lambda >= 0} ||Pi (w + V_act lambda)||`` (Pi projects out the equality
rows), by the finite Lawson-Hanson method.  Either d = 0 (x is optimal, the
NNLS passive set becomes the working set) or d is a descent direction along
which the next step is strictly positive, so the objective strictly decreases
and no working set can repeat: the method terminates finitely.

The first subproblem on a guess
-------------------------------
:func:`solve_working_set` is the first iteration of the method on a guessed
working set W, done before any initial point exists: the subproblem solution
x_W and its multipliers do not depend on x0, and when x_W is feasible with
non-negative multipliers it is the optimum (one iteration, no change).  Its
equality solve, :func:`solve_equality`, uses a precomputed P^{-1} through the
Schur complement ``S = C P^{-1} C'`` (Cholesky, LAPACK ``dposv``).  A right
guess thus costs one equality solve, one product with G and a sign test; a
wrong one (None) falls back to :func:`solve_active_set` from a feasible x0.

Status values
-------------
``"optimal"``, ``"iteration_limit"``, ``"time_limit"``, ``"infeasible_start"``
(x0 violates the constraints by more than ``feas_tol``), ``"singular"`` (the
working-set system broke down numerically; never reported as optimal) and, for
phase 1 only, ``"infeasible"`` (the LP found the constraints infeasible).

Public entry point
------------------
:func:`solve_qp` follows qpsolvers' ``solve_qp`` signature and returns a
:class:`qpsolvers.Solution`.  Box bounds become inequality rows appended after
G; with m = number of rows of G and n the number of variables the *external
row numbering* used by ``working_set`` (input and ``extras["working_set"]``) is

* ``0 .. m-1``                : rows of G (row i is ``G_i x <= h_i``),
* ``m .. m+n-1``              : lower bounds, row ``m + j`` is ``-x_j <= -lb_j``
  (present only if ``lb`` is given),
* ``m+n_lb .. m+n_lb+n-1``    : upper bounds, row ``m + n_lb + j`` is
  ``x_j <= ub_j`` (present only if ``ub`` is given), where ``n_lb = n`` if
  ``lb`` is given and 0 otherwise.

E.g. with G of 2 rows, n = 3 and both bounds, row 3 is the lower bound of x_1
and row 7 the upper bound of x_2.

Rows with an infinite right-hand side (h_i = +inf, lb_j = -inf, ub_j = +inf) are
dropped internally but keep their number.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as spa
from qpsolvers import Problem, Solution
from scipy.linalg import blas as _blas
from scipy.linalg import lapack as _lapack

__all__ = [
    "STATUSES",
    "ActiveSetResult",
    "solve_active_set",
    "solve_working_set",
    "solve_equality",
    "find_feasible_point",
    "solve_qp",
    "kkt_residuals",
]

STATUSES: tuple[str, ...] = (
    "optimal",
    "iteration_limit",
    "time_limit",
    "infeasible_start",
    "singular",
    "infeasible",
)

_dtrsv = _blas.dtrsv
_dtrmv = _blas.dtrmv
_drot = _blas.drot
_idamax = _blas.idamax
_ddot = _blas.ddot
_daxpy = _blas.daxpy
_dpotrf = _lapack.dpotrf
_dtrtrs = _lapack.dtrtrs
_dgeqrf = _lapack.dgeqrf
_dorgqr = _lapack.dorgqr
_dposv = _lapack.dposv
_perf = time.perf_counter
_INF = math.inf
_tls = threading.local()


def _workspace(
    n: int, cap: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per-thread reusable buffers (Q, R, flat view of R, h_W, Q'L^{-1}q) of the solver.

    Allocating the n x n buffers afresh on every call costs page faults that
    dominate a hot-started solve; they never escape the solver.
    """
    cache = getattr(_tls, "cache", None)
    if cache is None:
        cache = _tls.cache = {}
    key = (n, cap)
    ws = cache.get(key)
    if ws is None:
        if len(cache) >= 8:
            cache.clear()
        Q = np.empty((n, cap), order="F")
        R = np.zeros((cap, cap), order="F")
        ws = (Q, R, R.ravel(order="F"), np.zeros(cap), np.zeros(cap))
        cache[key] = ws
    return ws


@dataclass(slots=True)
class ActiveSetResult:
    """Outcome of :func:`solve_active_set`.

    Attributes
    ----------
    x : (n,) array
        Final iterate.  Always feasible (within ``feas_tol``) except for status
        ``"infeasible_start"`` (a copy of x0, or zeros if phase 1 failed),
        ``"infeasible"`` (zeros) and ``"singular"``.
    y : (p,) array or None
        Equality multipliers (qpsolvers convention
        ``P x + q + A' y + G' z = 0``); ``None`` when there are no equality rows.
        Rows found linearly dependent on the others get ``y_i = 0``.
    z : (m,) array
        Inequality multipliers, ``z >= 0``, zero off the working set.  For a
        non-optimal status they are the (clipped) least-squares estimates
        ``-R^{-1} Q' L^{-1} g`` on the current working set.
    objective : float
        ``1/2 x'Px + q'x`` at ``x``.
    status : str
        One of :data:`STATUSES`.
    working_set : (k,) int array
        Indices of the inequality rows in the final working set, in the order
        they were added (kept guessed rows first).
    iterations : int
        Number of subproblem solves (loop passes).  A full step and the
        optimality test at its end count as one iteration, so a perfect guess
        takes one iteration.
    added, removed : int
        Active-set changes made by the method (guessed rows kept in W0 are not
        counted; rows of the guess that were dropped are not counted either).
    local_solves : int
        Number of degenerate vertices resolved by the NNLS anti-cycling step.
    """

    x: np.ndarray
    y: np.ndarray | None
    z: np.ndarray
    objective: float
    status: str
    working_set: np.ndarray
    iterations: int
    added: int
    removed: int
    local_solves: int = 0

    @property
    def changes(self) -> int:
        """Active-set changes ``added + removed``."""
        return self.added + self.removed


# ---------------------------------------------------------------------------
# Cholesky handling
# ---------------------------------------------------------------------------


def _cholesky(P: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor of P (LAPACK dpotrf); ValueError if P is not PD."""
    if P.ndim != 2 or P.shape[0] != P.shape[1]:
        raise ValueError(f"P must be a square matrix, got shape {P.shape}")
    c, info = _dpotrf(P, lower=1, clean=1)
    if info > 0:
        raise ValueError(
            f"P is not positive definite (Cholesky failed at leading minor {info}); "
            "the active-set solver needs a strictly convex QP"
        )
    if info < 0:  # pragma: no cover - LAPACK argument error
        raise ValueError(f"dpotrf: illegal argument {-info}")
    return c


def _tri_handle(chol: Any, n: int) -> tuple[np.ndarray, int]:
    """Return (T, lower) with T Fortran-contiguous and L = T (lower) or L = T' (upper).

    ``chol`` is the lower factor L (P = L L'), or a ``(c, lower)`` pair as
    returned by :func:`scipy.linalg.cho_factor` (then P = c'c if not lower).
    Only the relevant triangle is ever read.
    """
    if isinstance(chol, tuple):
        c, lower = chol
        c = np.asarray(c, dtype=float)
        if c.shape != (n, n):
            raise ValueError(f"chol must have shape {(n, n)}, got {c.shape}")
        if lower:
            return _tri_handle(c, n)
        # P = U'U with U = c upper, hence L = U'.
        if c.flags.f_contiguous:
            return c, 0
        return np.asfortranarray(c), 0
    L = np.asarray(chol, dtype=float)
    if L.shape != (n, n):
        raise ValueError(f"chol must have shape {(n, n)}, got {L.shape}")
    if L.flags.f_contiguous:
        return L, 1
    if L.flags.c_contiguous:
        return L.T, 0  # F-contiguous upper triangle U = L'
    return np.asfortranarray(L), 1


# ---------------------------------------------------------------------------
# Small dense helpers
# ---------------------------------------------------------------------------


def _qr_columns(V: np.ndarray, dep_tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Thin QR of V (LAPACK dgeqrf/dorgqr) with dependent columns removed.

    No pivoting: the column order is kept.  Returns (Q, R, keep): keep is the
    boolean mask of retained columns (``None`` when all are kept) and
    V[:, keep] = Q triu(R); only the upper triangle of R is meaningful (the
    strictly lower part holds LAPACK's Householder vectors, never read).
    Column j is dependent on columns 0..j-1 when ``|R_jj| <= dep_tol ||V_j||``
    (|R_jj| is its distance to their span).  Dropping a dependent column
    leaves the distances of the later ones unchanged, so all flagged columns
    are removed at once and the remaining ones refactorised.
    """
    nr, kk = V.shape
    nrm = np.einsum("ij,ij->j", V, V)
    qr, tau, _, _ = _dgeqrf(V)
    if kk <= nr:
        d = qr.diagonal()
        keep = d * d > (dep_tol * dep_tol) * nrm
        if keep.all():
            R = qr[:kk, :kk].copy(order="F")
            return _dorgqr(qr, tau, overwrite_a=1)[0], R, None
    else:  # more columns than rows: the trailing ones are dependent
        d = np.zeros(kk)
        d[:nr] = qr.diagonal()
        keep = d * d > (dep_tol * dep_tol) * nrm
    kept = int(keep.sum())
    if kept == 0:
        return np.empty((nr, 0), order="F"), np.empty((0, 0), order="F"), keep
    qr, tau, _, _ = _dgeqrf(V[:, keep])
    R = qr[:kept, :kept].copy(order="F")
    return _dorgqr(qr, tau, overwrite_a=1)[0], R, keep


def _nnls(
    M: np.ndarray, b: np.ndarray, tol: float = 1e-12, maxiter: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Lawson-Hanson non-negative least squares ``min_{l >= 0} ||M l - b||``.

    A column j enters when its normalised dual ``M_j'(b - M l) / (||M_j|| ||b - M l||)``
    exceeds ``tol``; the method stops when no column qualifies or when
    ``||b - M l|| <= 1e-13 (||b|| + ||M||_F ||l||)``; a column that enters and immediately gets a non-positive
    value (its dual was rounding noise) is excluded for the rest of the call,
    which keeps the method finite.  Returns (l, passive mask).
    """
    na = M.shape[1]
    lam = np.zeros(na)
    passive = np.zeros(na, dtype=bool)
    cn = np.sqrt(np.einsum("ij,ij->j", M, M))
    excluded = cn == 0.0
    cn_safe = np.where(excluded, 1.0, cn)
    if maxiter is None:
        maxiter = 3 * na + 10
    res = b.copy()
    bn = math.sqrt(float(b @ b))
    mn = math.sqrt(float(cn @ cn))
    for _ in range(maxiter):
        rn = math.sqrt(float(res @ res))
        # residual at rounding level: b is (numerically) in the cone
        if rn <= 1e-13 * (bn + mn * math.sqrt(float(lam @ lam))):
            break
        score = (M.T @ res) / cn_safe
        score[passive | excluded] = -_INF
        j = int(np.argmax(score))
        if not score[j] > tol * rn:
            break
        passive[j] = True
        entering = j
        for _inner in range(na + 1):
            idx = np.flatnonzero(passive)
            sol = np.linalg.lstsq(M[:, idx], b, rcond=None)[0]
            if (sol > 0.0).all():
                lam[:] = 0.0
                lam[idx] = sol
                break
            if entering >= 0:
                pe = int(np.searchsorted(idx, entering))
                if sol[pe] <= 0.0:
                    passive[entering] = False
                    excluded[entering] = True
                    entering = -1
                    if not passive.any():
                        break
                    continue
            entering = -1
            lp = lam[idx]
            negm = sol <= 0.0
            ratios = lp[negm] / (lp[negm] - sol[negm])
            jj = int(np.argmin(ratios))
            alpha = float(ratios[jj])
            lam[idx] = lp + alpha * (sol - lp)
            lam[idx[negm][jj]] = 0.0
            passive &= lam > 0.0
            lam[~passive] = 0.0
            if not passive.any():
                break
        res = b - M @ lam
    return lam, passive


# ---------------------------------------------------------------------------
# The active-set method
# ---------------------------------------------------------------------------


def _result(
    x: np.ndarray,
    y: np.ndarray | None,
    z: np.ndarray,
    T: np.ndarray,
    low: int,
    q: np.ndarray,
    status: str,
    widx: Sequence[int],
    it: int,
    added: int,
    removed: int,
    local: int,
    u: np.ndarray | None = None,
) -> ActiveSetResult:
    if u is None:
        u = _dtrmv(T, x, lower=low, trans=1 if low else 0)  # u = L' x
    obj = 0.5 * _ddot(u, u) + _ddot(q, x)
    return ActiveSetResult(
        x=x,
        y=y,
        z=z,
        objective=float(obj),
        status=status,
        working_set=np.array(widx, dtype=np.intp),
        iterations=it,
        added=added,
        removed=removed,
        local_solves=local,
    )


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
    dep_tol: float = 1e-10,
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
        working set).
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
    q = np.asarray(q, dtype=float)
    if q.ndim != 1:
        q = q.reshape(-1)
    n = q.shape[0]
    if n == 0:
        raise ValueError("the problem has no variables")
    if G is not None:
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
                        nv = math.sqrt(_ddot(v, v))
                        h1 = None
                        if k:
                            Qk = Q[:, :k]
                            h1 = Qk.T @ v
                            v -= Qk @ h1
                            h2 = Qk.T @ v
                            v -= Qk @ h2
                            h1 += h2
                        rho = math.sqrt(_ddot(v, v))
                        if not rho > dep_tol * nv or k >= kcap:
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


def solve_equality(
    q: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    A: np.ndarray | None,
    b: np.ndarray | None,
    rows: np.ndarray,
    hess_inv: np.ndarray,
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
    S is factorised by LAPACK ``dposv``.

    Parameters
    ----------
    q, G, h, A, b : the QP in qpsolvers' convention (A, b may be None).
    rows : (k,) intp array of rows of G (valid, non-negative indices).
    hess_inv : (n, n) symmetric P^{-1}.

    Returns
    -------
    (x, lambda, d) with lambda = [y; z_rows] in qpsolvers' sign convention
    and d = [b; h_rows], or None when S is not numerically positive definite
    (dependent rows).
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
    HB = B.dot(hess_inv)  # [x_n; C P^{-1}] with x_n = P^{-1} q = -x_u
    if not k:
        return -HB[0], np.empty(0), d
    M = B[1:].dot(HB.T)  # [C x_n | S]
    t = M[:, 0] + d  # = -(C x_u - d)
    _, mu, info = _dposv(M[:, 1:], t)  # mu = -lambda
    if info != 0:
        return None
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
) -> ActiveSetResult | None:
    r"""The optimum of the QP if ``working_set`` is its optimal active set, else None.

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

    Parameters
    ----------
    q, G, h, A, b :
        The QP as in :func:`solve_active_set` (G and h required).
    working_set : sequence of int
        Candidate active inequality rows.  A repeated or dependent row makes S
        singular: the answer is then None.
    hess_inv : (n, n) array
        P^{-1}, precomputed (the paper pre-factorises H off-line).
    feas_tol, dual_tol : float
        As in :func:`solve_active_set`.

    Returns
    -------
    ActiveSetResult with status ``"optimal"``, or None when W is not the
    optimal active set (or the test could not be made reliably).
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
        return None  # more rows than variables: dependent
    sol = solve_equality(q, G, h, A, b, W, hess_inv)
    if sol is None:
        return None
    x, lam, d = sol
    if m:
        g = G.dot(x)
        g -= h
        # argmax is the cheap reduction here (a NaN is its own first maximum)
        if not g[g.argmax()] <= feas_tol:
            return None  # x_W infeasible (or not finite): a row blocks the first step
        if wl and not min(g.take(W).tolist()) >= -feas_tol:
            return None  # a working row does not hold: inaccurate solve
    elif not math.isfinite(float(x.sum())):
        return None
    if me and not float(np.abs(A.dot(x) - b).max()) <= feas_tol * max(1.0, float(np.abs(b).max())):
        return None
    ll = lam.tolist()
    worst = -min(ll[me:]) if wl else 0.0  # most negative inequality multiplier, negated
    if worst > 0.0 and worst > dual_tol * max(max(ll), -min(ll), 1.0):
        return None  # a negative multiplier: W is not optimal
    z = np.zeros(m)
    if wl:
        lz = lam[me:]
        if worst > 0.0:
            np.maximum(lz, 0.0, out=lz)  # within dual_tol of 0
        z[W] = lz
    # 1/2 x'Px + q'x with P x = -q - C'lambda and C x = d
    obj = 0.5 * (_ddot(q, x) - _ddot(lam, d)) if len(ll) else 0.5 * _ddot(q, x)
    return ActiveSetResult(x, lam[:me] if me else None, z, obj, "optimal", W, 1, 0, 0)


def _remove_column(
    Q: np.ndarray, R: np.ndarray, Rf: np.ndarray, ldr: int, hw: np.ndarray, k: int, j: int
) -> None:
    """Delete column j of the thin QR V = Q R (k columns) by Givens rotations.

    R loses column j and becomes upper Hessenberg in columns j..k-2; the
    rotation G_l on rows (l, l+1) that zeros R[l+1, l] is applied to R (rows,
    columns l..k-2) and, as Q G_l', to columns l, l+1 of Q.  The last column of
    Q and the last row of R are then discarded.  hw (right-hand sides h_W of
    the working rows) loses entry j alongside.
    """
    if j < k - 1:
        R[:k, j : k - 1] = R[:k, j + 1 : k]
        hw[j : k - 1] = hw[j + 1 : k]
        for l in range(j, k - 1):
            a = R[l, l]
            bb = R[l + 1, l]
            rr = math.hypot(a, bb)
            if rr == 0.0:
                continue
            c = a / rr
            sn = bb / rr
            R[l, l] = rr
            R[l + 1, l] = 0.0
            cnt = k - 2 - l
            if cnt > 0:
                off = l + (l + 1) * ldr
                _drot(
                    Rf,
                    Rf,
                    c,
                    sn,
                    n=cnt,
                    offx=off,
                    incx=ldr,
                    offy=off + 1,
                    incy=ldr,
                    overwrite_x=1,
                    overwrite_y=1,
                )
            _drot(Q[:, l], Q[:, l + 1], c, sn, overwrite_x=1, overwrite_y=1)


def _resolve_vertex(
    T: np.ndarray,
    low: int,
    G: np.ndarray,
    A: np.ndarray | None,
    x: np.ndarray,
    w: np.ndarray,
    r: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    eq_rows: list[int],
    widx: list[int],
    feas_tol: float,
    dep_tol: float,
    step_tol: float,
) -> tuple[int, list[int], bool, Any] | None:
    r"""Solve the local cone problem at a degenerate point and rebuild W.

    With Act = {i : h_i - G_i x <= feas_tol}, V_act = L^{-1} G_Act' and Pi the
    orthogonal projector onto range(Q_E)^perp (Q_E = equality part of Q, which
    is never modified by removals), the dual of
    ``min 1/2 d'Pd + g'd  s.t.  A d = 0,  G_Act d <= 0`` is the NNLS problem
    ``min_{lambda >= 0} ||Pi V_act lambda + Pi w||``; then
    ``L'd = -Pi (w + V_act lambda)``, ``G_Act d <= 0`` and ``G_i d = 0`` on the
    passive set.  The working set becomes equalities + passive rows (current
    rows first, in their order, then the new ones by index), refactorised from
    scratch.  Returns (k, widx, d_is_zero, certificate) or None on breakdown;
    the certificate (rows, z_rows, y) holds the NNLS multipliers when d = 0.
    """
    n = x.shape[0]
    ke = len(eq_rows)
    act = np.flatnonzero(r <= feas_tol)
    tr = 0 if low else 1
    Va, info = _dtrtrs(T, np.ascontiguousarray(G[act]).T, lower=low, trans=tr)
    if info != 0:
        return None
    if ke:
        QE = Q[:, :ke]
        M = Va - QE @ (QE.T @ Va)
        pw = w - QE @ (QE.T @ w)
    else:
        M = Va
        pw = w.copy()
    lam, passive = _nnls(M, -pw)
    res = pw + M @ lam  # = -L'd
    wmax = float(np.abs(w).max())
    opt = float(np.abs(res).max()) <= step_tol * max(1.0, wmax)
    cert = None
    if opt:
        if ke:
            tE = QE.T @ (w + Va @ lam)
            yE = -_dtrsv(np.asfortranarray(R[:ke, :ke]), tE)
        else:
            yE = np.empty(0)
        cert = (act[passive], lam[passive], yE)
    pas_rows = {int(i) for i in act[passive]}
    new_widx = [i for i in widx if i in pas_rows]
    new_widx += sorted(pas_rows.difference(new_widx))
    # refactorise equalities + new rows
    if A is not None and ke:
        C = np.vstack((A[eq_rows], G[new_widx])) if new_widx else A[eq_rows]
    else:
        C = G[new_widx] if new_widx else np.empty((0, n))
    k = C.shape[0]
    if k:
        V, info = _dtrtrs(T, np.ascontiguousarray(C).T, lower=low, trans=tr)
        if info != 0:
            return None
        Qw, Rw, keep = _qr_columns(V, dep_tol)
        if keep is None:
            kept = new_widx
        elif not keep[:ke].all():
            return None  # equalities were independent before: breakdown
        else:
            kept = [new_widx[j - ke] for j in np.flatnonzero(keep) if j >= ke]
        k = Qw.shape[1]
        Q[:, :k] = Qw
        R[:k, :k] = Rw
        new_widx = kept
    return k, new_widx, opt, cert


# ---------------------------------------------------------------------------
# Phase 1
# ---------------------------------------------------------------------------


def find_feasible_point(
    G: np.ndarray | None,
    h: np.ndarray | None,
    A: np.ndarray | None = None,
    b: np.ndarray | None = None,
    *,
    feas_tol: float = 1e-9,
    margin_cap: float = 1.0,
    n: int | None = None,
) -> tuple[np.ndarray | None, str]:
    r"""Phase 1: a feasible point of ``G x <= h, A x = b`` by an LP (HiGHS).

    Solves the max-margin LP

        max_{x, t}  t   s.t.  G_i x + t ||G_i||_2 <= h_i,   A x = b,
                              0 <= t <= margin_cap

    with :func:`scipy.optimize.linprog` (``method="highs"``), whose x is at
    Euclidean distance >= t from every constraint hyperplane (an interior
    point if one exists, so a start with few degeneracies).  Rows with
    ``h_i = +inf`` are ignored.

    Returns
    -------
    (x, status) : x is None unless status is ``"feasible"``; status is
        ``"feasible"``, ``"infeasible"`` (the LP is infeasible) or
        ``"failed"`` (HiGHS stopped for another reason or its point violates
        the constraints by more than ``feas_tol``).
    """
    from scipy.optimize import linprog

    if n is None:
        if G is not None and G.shape[0]:
            n = G.shape[1]
        elif A is not None and A.shape[0]:
            n = A.shape[1]
        else:
            raise ValueError("find_feasible_point: pass n when there are no constraints")
    m = 0 if G is None else G.shape[0]
    me = 0 if A is None else A.shape[0]
    if m:
        fin = np.isfinite(h)
        Gf, hf = G[fin], h[fin]
        m = Gf.shape[0]
    if m == 0:
        # equalities only: least-squares solution
        if me == 0:
            return np.zeros(n), "feasible"
        x, *_ = np.linalg.lstsq(A, b, rcond=None)
        if np.abs(A @ x - b).max() <= feas_tol * max(1.0, np.abs(b).max()):
            return x, "feasible"
        return None, "infeasible"
    norms = np.sqrt(np.einsum("ij,ij->i", Gf, Gf))
    c = np.zeros(n + 1)
    c[-1] = -1.0
    A_ub = np.hstack((Gf, norms[:, None]))
    A_eq = np.hstack((A, np.zeros((me, 1)))) if me else None
    bounds = [(None, None)] * n + [(0.0, margin_cap)]
    res = linprog(
        c,
        A_ub=A_ub,
        b_ub=hf,
        A_eq=A_eq,
        b_eq=b if me else None,
        bounds=bounds,
        method="highs",
        options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10},
    )
    if res.status == 2:
        return None, "infeasible"
    if res.status != 0 or res.x is None:
        return None, "failed"
    x = np.asarray(res.x[:n], dtype=float)
    ok = (Gf @ x - hf).max() <= feas_tol
    if me:
        ok = ok and np.abs(A @ x - b).max() <= feas_tol * max(1.0, np.abs(b).max())
    return (x, "feasible") if ok else (None, "failed")


# ---------------------------------------------------------------------------
# qpsolvers-style entry point
# ---------------------------------------------------------------------------

_OPTIONS = {
    "hess_inv",
    "chol",
    "chol_inv",
    "max_iter",
    "time_limit",
    "feas_tol",
    "dual_tol",
    "dep_tol",
    "step_tol",
}


def _dense(M: Any, name: str) -> np.ndarray:
    if spa.issparse(M):
        M = M.toarray()
    try:
        arr = np.array(M, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} cannot be converted to a float array: {exc}") from exc
    if np.isnan(arr).any():
        raise ValueError(f"{name} contains NaN")
    return arr


def _vector(v: Any, name: str, n: int | None = None) -> np.ndarray:
    arr = _dense(v, name)
    if arr.ndim == 2 and 1 in arr.shape:
        arr = arr.reshape(-1)
    elif arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a vector, got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name} has length {arr.shape[0]}, expected {n}")
    return arr


def _matrix(M: Any, name: str, n: int) -> np.ndarray:
    arr = _dense(M, name)
    if arr.ndim == 1:
        arr = arr.reshape(1, -1)
    if arr.ndim != 2 or arr.shape[1] != n:
        raise ValueError(f"{name} must have {n} columns, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains inf")
    return arr


def solve_qp(
    P: np.ndarray,
    q: np.ndarray,
    G: np.ndarray | None = None,
    h: np.ndarray | None = None,
    A: np.ndarray | None = None,
    b: np.ndarray | None = None,
    lb: np.ndarray | None = None,
    ub: np.ndarray | None = None,
    initvals: np.ndarray | None = None,
    working_set: Iterable[int] | None = None,
    **options: Any,
) -> Solution:
    r"""Solve ``min 1/2 x'Px + q'x  s.t.  Gx <= h, Ax = b, lb <= x <= ub`` (qpsolvers style).

    Parameters
    ----------
    P, q, G, h, A, b, lb, ub :
        Problem data in qpsolvers' convention (dense or scipy.sparse; a 1-D G
        or A is one row).  P must be symmetric (to 1e-9 relative) positive
        definite.  NaN anywhere, or inf in P, q, G, A, b raises ValueError;
        ``h_i = +inf``, ``lb_j = -inf``, ``ub_j = +inf`` mean "no constraint"
        (the row is dropped), ``h_i = -inf``, ``lb_j = +inf``, ``ub_j = -inf``
        raise ValueError.
    initvals : (n,) array, optional
        Feasible start x0.  Without it a phase-1 point is used: the
        unconstrained minimiser -P^{-1} q if it is feasible, else the
        max-margin LP point of :func:`find_feasible_point`.
    working_set : iterable of int, optional
        Guessed active inequality rows in the external numbering of the module
        docstring (G rows, then lb rows, then ub rows).
    **options :
        ``chol`` (lower L with P = L L'), ``chol_inv`` (L^{-1}), ``max_iter``, ``time_limit``,
        ``feas_tol``, ``dual_tol``, ``dep_tol``, ``step_tol`` (see
        :func:`solve_active_set`); ``hess_inv`` (P^{-1}): the first subproblem on
        ``working_set`` is then tried before any initial point is needed
        (:func:`solve_working_set`), so a right guess costs one equality
        solve; ``verbose`` is accepted and ignored.

    Returns
    -------
    qpsolvers.Solution
        ``x`` (the final, feasible iterate also for ``"iteration_limit"`` /
        ``"time_limit"``; x0 for ``"infeasible_start"``; None when phase 1
        finds no start point: status ``"infeasible"``, or
        ``"infeasible_start"`` if the LP failed otherwise), ``y``, ``z``,
        ``z_box = z_ub - z_lb`` (negative where a lower bound is active),
        ``obj``, ``found`` (True iff status is ``"optimal"``) and ``extras``
        with ``status``, ``working_set`` (external numbering), ``iterations``,
        ``added``, ``removed``, ``local_solves`` and ``phase1`` (how x0 was
        obtained: ``"initvals"``, ``"unconstrained"``, ``"lp"``, or
        ``"working_set"`` when the first subproblem on the guess was optimal and
        no x0 was needed).
    """
    options = dict(options)
    options.pop("verbose", None)
    unknown = set(options) - _OPTIONS
    if unknown:
        raise TypeError(f"unknown option(s) for the active-set solver: {sorted(unknown)}")

    # ---- validation ----------------------------------------------------------
    P = _dense(P, "P")
    if P.ndim == 0:
        P = P.reshape(1, 1)
    elif P.ndim == 1 and P.shape[0] == 1:
        P = P.reshape(1, 1)
    if P.ndim != 2 or P.shape[0] != P.shape[1]:
        raise ValueError(f"P must be a square matrix, got shape {P.shape}")
    if P.shape[0] == 0:
        raise ValueError("the problem has no variables")
    if not np.isfinite(P).all():
        raise ValueError("P contains inf")
    n = P.shape[0]
    q = _vector(q, "q", n)
    if not np.isfinite(q).all():
        raise ValueError("q contains inf")
    pscale = max(1.0, float(np.abs(P).max()))
    if float(np.abs(P - P.T).max()) > 1e-9 * pscale:
        raise ValueError("P is not symmetric")
    if (G is None) != (h is None):
        raise ValueError("G and h must be given together")
    if (A is None) != (b is None):
        raise ValueError("A and b must be given together")
    if G is not None:
        G = _matrix(G, "G", n)
        h = _vector(h, "h", G.shape[0])
        if (h == -np.inf).any():
            raise ValueError("h contains -inf (an infeasible constraint)")
    if A is not None:
        A = _matrix(A, "A", n)
        b = _vector(b, "b", A.shape[0])
        if not np.isfinite(b).all():
            raise ValueError("b contains inf")
    if lb is not None:
        lb = _vector(lb, "lb", n)
        if (lb == np.inf).any():
            raise ValueError("lb contains +inf")
    if ub is not None:
        ub = _vector(ub, "ub", n)
        if (ub == -np.inf).any():
            raise ValueError("ub contains -inf")

    problem = Problem(P, q, G, h, A, b, lb, ub)
    solution = Solution(problem)

    hess_inv = options.pop("hess_inv", None)
    if hess_inv is not None:
        hess_inv = _dense(hess_inv, "hess_inv")
        if hess_inv.shape != (n, n):
            raise ValueError(f"hess_inv must have shape {(n, n)}, got {hess_inv.shape}")
    chol = options.pop("chol", None)
    if chol is None:
        T = _cholesky(0.5 * (P + P.T))
        chol_arg: Any = (T, True)
    else:
        chol_arg = chol
        _tri_handle(chol, n)  # shape check

    # ---- stacked inequality rows: [G (finite h); -I (finite lb); I (finite ub)] ----
    m = 0 if G is None else G.shape[0]
    n_lb = n if lb is not None else 0
    blocks_G, blocks_h, ext = [], [], []
    if G is not None:
        fin = np.flatnonzero(np.isfinite(h))
        blocks_G.append(G[fin])
        blocks_h.append(h[fin])
        ext.append(fin)
    eye = np.eye(n)
    if lb is not None:
        fin = np.flatnonzero(np.isfinite(lb))
        blocks_G.append(-eye[fin])
        blocks_h.append(-lb[fin])
        ext.append(m + fin)
    if ub is not None:
        fin = np.flatnonzero(np.isfinite(ub))
        blocks_G.append(eye[fin])
        blocks_h.append(ub[fin])
        ext.append(m + n_lb + fin)
    if blocks_G:
        Gs = np.vstack(blocks_G)
        hs = np.concatenate(blocks_h)
        ext_of_int = np.concatenate(ext).astype(np.intp)
    else:
        Gs = np.empty((0, n))
        hs = np.empty(0)
        ext_of_int = np.empty(0, dtype=np.intp)
    n_ext = m + n_lb + (n if ub is not None else 0)
    int_of_ext = np.full(n_ext, -1, dtype=np.intp)
    int_of_ext[ext_of_int] = np.arange(ext_of_int.shape[0])

    ws_int: list[int] = []
    if working_set is not None:
        for i in working_set:
            i = int(i)
            if i < 0 or i >= n_ext:
                raise ValueError(f"working_set index {i} out of range [0, {n_ext})")
            if int_of_ext[i] >= 0:
                ws_int.append(int(int_of_ext[i]))

    feas_tol = float(options.get("feas_tol", 1e-9))
    x0 = None
    if initvals is not None:
        x0 = _vector(initvals, "initvals", n)
        if not np.isfinite(x0).all():
            raise ValueError("initvals contains inf")
        phase1 = "initvals"
    res = None
    if hess_inv is not None:
        # a hot start that may need no initial point: the first subproblem on the guess
        res = solve_working_set(
            q, Gs, hs, A, b, working_set=sorted(set(ws_int)), hess_inv=hess_inv,
            feas_tol=feas_tol, dual_tol=float(options.get("dual_tol", 1e-10)),
        )  # fmt: skip
        if res is not None:
            phase1 = "working_set"
    if res is None:
        if x0 is None:
            x0, phase1 = _phase1_point(chol_arg, n, q, Gs, hs, A, b, feas_tol)

        if x0 is None:
            solution.found = False
            solution.extras = {
                "status": phase1,
                "working_set": np.empty(0, dtype=np.intp),
                "iterations": 0,
                "added": 0,
                "removed": 0,
                "local_solves": 0,
                "phase1": phase1,
            }
            return solution

        res = solve_active_set(
            None, q, Gs, hs, A, b, x0=x0, working_set=ws_int, chol=chol_arg, **options
        )

    # ---- map back ---------------------------------------------------------------
    z_all = np.zeros(n_ext)
    z_all[ext_of_int] = res.z
    solution.x = res.x
    solution.y = res.y if res.y is not None else np.empty(0)
    solution.z = z_all[:m] if G is not None else np.empty(0)
    if lb is not None or ub is not None:
        z_box = np.zeros(n)
        if lb is not None:
            z_box -= z_all[m : m + n]
        if ub is not None:
            z_box += z_all[m + n_lb : m + n_lb + n]
        solution.z_box = z_box
    else:
        solution.z_box = np.empty(0)
    solution.obj = res.objective
    solution.found = res.status == "optimal"
    solution.extras = {
        "status": res.status,
        "working_set": ext_of_int[res.working_set] if res.working_set.size else res.working_set,
        "iterations": res.iterations,
        "added": res.added,
        "removed": res.removed,
        "local_solves": res.local_solves,
        "phase1": phase1,
    }
    return solution


def _phase1_point(
    chol_arg: Any,
    n: int,
    q: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    A: np.ndarray | None,
    b: np.ndarray | None,
    feas_tol: float,
) -> tuple[np.ndarray | None, str]:
    """Start point for :func:`solve_qp` without initvals (see its docstring).

    Returns (x0, how) with how in ``"unconstrained"``, ``"lp"`` or, when no
    point was found (x0 None), the status ``"infeasible"`` / ``"infeasible_start"``.
    """
    T, low = _tri_handle(chol_arg, n)
    # unconstrained minimiser x_u = -P^{-1} q = -L^{-T} L^{-1} q
    xu = _dtrsv(T, q, lower=low, trans=0 if low else 1)
    xu = _dtrsv(T, xu, lower=low, trans=1 if low else 0)
    xu *= -1.0
    ok = True
    if G.shape[0]:
        ok = float((G @ xu - h).max()) <= 0.0
    if ok and A is not None and A.shape[0]:
        ok = float(np.abs(A @ xu - b).max()) <= feas_tol * max(1.0, float(np.abs(b).max()))
    if ok:
        return xu, "unconstrained"
    x, st = find_feasible_point(G, h, A, b, feas_tol=feas_tol, n=n)
    if x is None:
        return None, "infeasible" if st == "infeasible" else "infeasible_start"
    return x, "lp"


# ---------------------------------------------------------------------------
# KKT residuals
# ---------------------------------------------------------------------------


def kkt_residuals(
    P: np.ndarray,
    q: np.ndarray,
    G: np.ndarray | None,
    h: np.ndarray | None,
    A: np.ndarray | None,
    b: np.ndarray | None,
    x: np.ndarray,
    y: np.ndarray | None,
    z: np.ndarray | None,
) -> tuple[float, float, float]:
    r"""Max-norm KKT residuals of (x, y, z) for ``min 1/2 x'Px + q'x, Gx <= h, Ax = b``.

    Returns
    -------
    primal : float
        ``max(||[G x - h]^+||_inf, ||A x - b||_inf)``.
    dual : float
        ``max(||P x + q + A' y + G' z||_inf, ||[-z]^+||_inf)`` (stationarity and
        dual feasibility z >= 0, qpsolvers sign convention).
    complementarity : float
        ``||z * (h - G x)||_inf`` (componentwise product; infinite h rows with
        z = 0 count as 0).
    """
    P = np.asarray(P, dtype=float)
    q = np.asarray(q, dtype=float).reshape(-1)
    x = np.asarray(x, dtype=float).reshape(-1)
    grad = P @ x + q
    primal = 0.0
    comp = 0.0
    dual_feas = 0.0
    if G is not None and np.size(G):
        G = np.atleast_2d(np.asarray(G, dtype=float))
        h = np.asarray(h, dtype=float).reshape(-1)
        z = np.zeros(G.shape[0]) if z is None else np.asarray(z, dtype=float).reshape(-1)
        slack = h - G @ x
        primal = max(primal, float(np.max(np.maximum(-slack, 0.0))))
        grad = grad + G.T @ z
        with np.errstate(invalid="ignore"):
            prod = np.where(z == 0.0, 0.0, z * slack)
        comp = float(np.max(np.abs(prod)))
        dual_feas = float(np.max(np.maximum(-z, 0.0)))
    if A is not None and np.size(A):
        A = np.atleast_2d(np.asarray(A, dtype=float))
        b = np.asarray(b, dtype=float).reshape(-1)
        y = np.zeros(A.shape[0]) if y is None else np.asarray(y, dtype=float).reshape(-1)
        primal = max(primal, float(np.max(np.abs(A @ x - b))))
        grad = grad + A.T @ y
    dual = max(float(np.max(np.abs(grad))) if grad.size else 0.0, dual_feas)
    return primal, dual, comp
