"""What the primal active-set method returns.

Status values
-------------
``"optimal"``, ``"iteration_limit"``, ``"time_limit"``, ``"infeasible_start"``
(x0 violates the constraints by more than ``feas_tol``), ``"singular"`` (the
working-set system broke down numerically; never reported as optimal) and, for
phase 1 only, ``"infeasible"`` (the LP found the constraints infeasible).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from walkqp.solver.linalg import _ddot, _dtrmv

STATUSES: tuple[str, ...] = (
    "optimal",
    "iteration_limit",
    "time_limit",
    "infeasible_start",
    "singular",
    "infeasible",
)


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
