""":func:`solve_qp`, the solver's qpsolvers-style entry point for general QPs.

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

from collections.abc import Iterable
from typing import Any

import numpy as np
import scipy.sparse as spa
from qpsolvers import Problem, Solution

from walkqp.solver.activeset import solve_active_set
from walkqp.solver.dependence import DEP_TOL
from walkqp.solver.equality import first_iteration
from walkqp.solver.linalg import _cholesky, _tri_handle
from walkqp.solver.phase1 import _phase1_point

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
        (:func:`walkqp.solver.equality.first_iteration`), so a right guess costs
        one equality solve; ``verbose`` is accepted and ignored.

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
        no x0 was needed, ``"working_set_point"`` when its solution x_W was
        feasible with a negative multiplier and the method went on from x_W,
        :func:`walkqp.solver.equality.first_iteration`).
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
        ws_sorted = sorted(set(ws_int))
        res, start = first_iteration(
            q, Gs, hs, A, b, working_set=ws_sorted, hess_inv=hess_inv,
            feas_tol=feas_tol, dual_tol=float(options.get("dual_tol", 1e-10)),
            dep_tol=float(options.get("dep_tol", DEP_TOL)),
        )  # fmt: skip
        if res is not None:
            phase1 = "working_set"
        elif start is not None and x0 is None:
            # x_W: feasible with the guessed rows active, only a multiplier negative
            x0, phase1, ws_int = start, "working_set_point", ws_sorted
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
