"""Range-space linear algebra of the primal active-set method (factorization updates).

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
  declared *linearly dependent* on the working set by the rule of
  :mod:`walkqp.solver.dependence`, ``||v_perp||^2 <= (dep_tol^2 + 64 eps) ||v||^2``,
  and is then never added.
* **Removing** column j: the column is deleted from R, which becomes upper
  Hessenberg; Givens rotations (BLAS ``drot``) on rows j..k-1 of R restore the
  triangle and the same rotations are applied to columns j..k-1 of Q.
* Q and R live in per-thread buffers reused across calls (no allocation of
  n x n arrays in the hot loop); with ``chol_inv = L^{-1}`` every solve with L
  becomes a BLAS product.
* The initial working set (equality rows first, then the guessed rows in the
  order given) is factorised in one go with LAPACK ``dgeqrf``/``dorgqr``;
  ``R_jj^2 <= (dep_tol^2 + 64 eps) ||V_j||^2`` (the same rule) flags column j as
  dependent on the previous ones, and such columns are dropped (the guess is not
  trusted).
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np
from scipy.linalg import blas as _blas
from scipy.linalg import lapack as _lapack

from walkqp.solver.dependence import independent_pivots, threshold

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


def _qr_columns(V: np.ndarray, dep_tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Thin QR of V (LAPACK dgeqrf/dorgqr) with dependent columns removed.

    No pivoting: the column order is kept.  Returns (Q, R, keep): keep is the
    boolean mask of retained columns (``None`` when all are kept) and
    V[:, keep] = Q triu(R); only the upper triangle of R is meaningful (the
    strictly lower part holds LAPACK's Householder vectors, never read).
    Column j is dependent on columns 0..j-1 when ``R_jj^2 <= thr ||V_j||^2`` with
    ``thr = dep_tol^2 + 64 eps`` (|R_jj| is its distance to their span; the rule
    and its rounding floor are :mod:`walkqp.solver.dependence`'s).  Dropping a dependent column
    leaves the distances of the later ones unchanged, so all flagged columns
    are removed at once and the remaining ones refactorised.
    """
    nr, kk = V.shape
    nrm = np.einsum("ij,ij->j", V, V)
    thr = threshold(dep_tol)
    qr, tau, _, _ = _dgeqrf(V)
    if kk <= nr:
        d = qr.diagonal()
        keep = independent_pivots(d * d, nrm, thr)
        if keep.all():
            R = qr[:kk, :kk].copy(order="F")
            return _dorgqr(qr, tau, overwrite_a=1)[0], R, None
    else:  # more columns than rows: the trailing ones are dependent
        d = np.zeros(kk)
        d[:nr] = qr.diagonal()
        keep = independent_pivots(d * d, nrm, thr)
    kept = int(keep.sum())
    if kept == 0:
        return np.empty((nr, 0), order="F"), np.empty((0, 0), order="F"), keep
    qr, tau, _, _ = _dgeqrf(V[:, keep])
    R = qr[:kept, :kept].copy(order="F")
    return _dorgqr(qr, tau, overwrite_a=1)[0], R, keep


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
