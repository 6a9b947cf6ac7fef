"""The Hessian factor that dense hot adapters keep per sampling sequence.

``P = R' R`` with ``R`` upper triangular: ``R^-1 = L^-T`` from the lower
Cholesky factor that the window builder precomputes once per sequence.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from walkqp.mpc.qp import WindowQP


def _inverse_upper_factor(qp: WindowQP) -> np.ndarray:
    """``R^{-1}`` with ``P = R^T R``, ``R`` upper triangular (``R^{-1} = L^{-T}``)."""
    import scipy.linalg as sla

    L = qp.chol
    if L is None or np.asarray(L).shape != qp.P.shape:
        L = np.linalg.cholesky(qp.P)
    L = np.asarray(L, dtype=float)
    Linv = sla.solve_triangular(L, np.eye(L.shape[0]), lower=True)
    return np.triu(Linv.T)


class _HessianCache:
    """One Hessian-dependent object per sampling sequence (checked against P)."""

    def __init__(self) -> None:
        self.key: int | None = None
        self.P: np.ndarray | None = None
        self.value: Any = None

    def matches(self, qp: WindowQP) -> bool:
        if self.key != qp.sampling_id or self.P is None:
            return False
        return qp.P is self.P or (qp.P.shape == self.P.shape and np.array_equal(qp.P, self.P))

    def store(self, qp: WindowQP, value: Any) -> None:
        self.key, self.P, self.value = qp.sampling_id, qp.P, value

    def clear(self) -> None:
        self.key = self.P = self.value = None
