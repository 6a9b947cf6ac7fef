"""Degeneracy and anti-cycling: exact resolution of a degenerate vertex.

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
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from walkqp.solver.linalg import _INF, _dtrsv, _dtrtrs, _qr_columns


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
