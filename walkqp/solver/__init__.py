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
``dependence``    the one rule (explicit tolerance) deciding that a working row is dependent
``sampled``       :class:`SampledRows`, G = E (I_2 (x) Pzu) without the dense G
``compiled``      the first subproblem on W in the walking structure (numba)
``structured``    the whole method in that structure, compiled (same rules, iterates)
``feasible``      the feasible point (III-D, eq. 14), compiled
``resume``        after a missed guess: U0 (x_W or eq. 14) and the method in one compiled call
``hotstart``      the sliding active-set guess (III-C) and the feasible point (III-D)
``guessmap``      the same guess precomputed per pair of window layouts (look-ups)
``freestruct``    a free-footstep window's first subproblem in its row structure (numba)
================  ===========================================================

The Python solver knows nothing of walking: it takes (P, q, G, h, A, b) and
optional precomputed factors.  :mod:`compiled` and :mod:`structured` read a
window's row structure (sample, normal per row) and the blocks its sampling
sequence precomputes; :mod:`hotstart`, :mod:`guessmap` and :mod:`feasible` read the window
layout of :mod:`walkqp.mpc`.
"""

from walkqp.solver.activeset import solve_active_set
from walkqp.solver.equality import first_iteration, solve_equality, solve_working_set
from walkqp.solver.frontend import solve_qp
from walkqp.solver.kkt import kkt_residuals
from walkqp.solver.phase1 import find_feasible_point
from walkqp.solver.result import STATUSES, ActiveSetResult

__all__ = [
    "STATUSES",
    "ActiveSetResult",
    "find_feasible_point",
    "first_iteration",
    "kkt_residuals",
    "solve_active_set",
    "solve_equality",
    "solve_qp",
    "solve_working_set",
]
