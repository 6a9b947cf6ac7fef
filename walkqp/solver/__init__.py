"""Stage 2 of the data flow: the home-grown primal active-set solver and the paper's hot start.

================  ===========================================================
module            what it holds
================  ===========================================================
``activeset``     :func:`solve_active_set`, N&W Alg. 16.3 from a feasible x0 and W0
``linalg``        range-space QR updates of the working set (add, remove)
``degenerate``    exact resolution of degenerate vertices (anti-cycling)
``equality``      the equality subproblem and the first iteration on a guess
``phase1``        a feasible point of a general QP (an LP)
``result``        :class:`ActiveSetResult` and the status values
``frontend``      :func:`solve_qp`, the qpsolvers-style entry point
``kkt``           KKT residuals
``hotstart``      the sliding active-set guess (III-C) and the feasible point (III-D)
``guessmap``      the same guess precomputed per pair of window layouts (look-ups)
================  ===========================================================

The solver knows nothing of walking: it takes (P, q, G, h, A, b) and optional
precomputed factors.  Only :mod:`hotstart` and :mod:`guessmap` read the window
layout of :mod:`walkqp.mpc`.
"""

from walkqp.solver.activeset import solve_active_set
from walkqp.solver.equality import solve_equality, solve_working_set
from walkqp.solver.frontend import solve_qp
from walkqp.solver.kkt import kkt_residuals
from walkqp.solver.phase1 import find_feasible_point
from walkqp.solver.result import STATUSES, ActiveSetResult

__all__ = [
    "STATUSES",
    "ActiveSetResult",
    "find_feasible_point",
    "kkt_residuals",
    "solve_active_set",
    "solve_equality",
    "solve_qp",
    "solve_working_set",
]
