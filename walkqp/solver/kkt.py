"""KKT residuals of a QP solution: primal feasibility, stationarity, complementarity."""

from __future__ import annotations

import numpy as np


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
