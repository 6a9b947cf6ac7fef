"""Phase 1: a feasible initial point of a general QP (an LP solved by HiGHS).

The walking windows never need it: their feasible point comes from the
geometry (III-D, :func:`walkqp.solver.hotstart.feasible_point`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from walkqp.solver.linalg import _dtrsv, _tri_handle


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

    with :func:`scipy.optimize.linprog` (``method="highs"``, then ``"highs-ipm"`` if
    that stops for another reason than infeasibility), whose x is at
    Euclidean distance >= t from every constraint hyperplane (an interior
    point if one exists, so a start with few degeneracies).  Rows with
    ``h_i = +inf`` are ignored.

    Returns
    -------
    (x, status) : x is None unless status is ``"feasible"``; status is
        ``"feasible"``, ``"infeasible"`` (the LP is infeasible) or
        ``"failed"`` (both methods stopped for another reason, or their points
        violate the constraints by more than ``feas_tol``).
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
    for method in _LP_METHODS:
        res = linprog(
            c,
            A_ub=A_ub,
            b_ub=hf,
            A_eq=A_eq,
            b_eq=b if me else None,
            bounds=bounds,
            method=method,
            options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10},
        )
        if res.status == 2:
            return None, "infeasible"
        if res.status != 0 or res.x is None:
            continue  # e.g. HiGHS's simplex ending in model status "Unknown": the next method
        x = np.asarray(res.x[:n], dtype=float)
        ok = (Gf @ x - hf).max() <= feas_tol
        if me:
            ok = ok and np.abs(A @ x - b).max() <= feas_tol * max(1.0, np.abs(b).max())
        if ok:
            return x, "feasible"
    return None, "failed"


#: HiGHS's choice (dual simplex here), then its interior-point method: on some
#: feasible LPs with free variables the simplex stops with model status "Unknown"
#: (seen on a random 20-variable, 34-row margin LP) where the IPM solves it
_LP_METHODS = ("highs", "highs-ipm")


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
