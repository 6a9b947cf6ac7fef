r"""The one rule by which every path of the solver calls a working row dependent.

A row c of ``C = [A; G_W]`` (or a candidate row) has, in the metric of P^{-1}
(Section III-C: the subproblem is solved in ``u = L'x`` with ``P = L L'``, and
the row becomes ``v = L^{-1} c'``), a squared norm ``d = c P^{-1} c' = ||v||^2``
(the diagonal entry ``S_cc`` of the Schur complement ``S = C P^{-1} C'``) and a
squared distance ``s2`` to the span of the rows before it.  ``s2`` is what each
path computes in its own way:

* the dense Schur-complement solve (:func:`walkqp.solver.equality.solve_equality`)
  and the compiled kernels (:mod:`walkqp.solver.compiled`,
  :mod:`walkqp.solver.structured`): the Cholesky pivot of S,
  ``s2 = S_cc - s' S_prev^{-1} s = U_cc^2``;
* the QR-updated method (:mod:`walkqp.solver.activeset`, :func:`linalg._qr_columns`,
  :mod:`walkqp.solver.degenerate`): ``s2 = R_cc^2`` of ``V = Q R``, or
  ``||v_perp||^2`` after Gram-Schmidt against Q.

**The rule.**  The row is dependent iff its squared relative distance is at most

    s2 / d  <=  dep_tol^2 + DEP_FLOOR,      DEP_FLOOR = 64 eps  (about 1.4e-14),

i.e. iff its relative distance (the sine of its angle to the span) is at most
``sqrt(dep_tol^2 + 64 eps)``: about 1.2e-7 at the default ``dep_tol = 1e-10``.

**Why the floor.**  S (or V) is itself computed with rounding: its entries carry
relative errors of a few eps, whichever BLAS kernel computes them, and the pivot
of an exactly dependent row is then not 0 but a few eps d, of either sign.  A
test on the sign of the pivot alone (LAPACK ``dposv``'s ``info``) thus depends on
rounding luck: the same repeated row is refused under one OpenBLAS kernel and
accepted, with a pivot of ~1e-16 d, under another (issue 22).  Measured on
random QPs (n up to 150, cond(P) up to 1e12, repeated rows and linear
combinations, OpenBLAS kernels Prescott, Sandybridge, Haswell, Zen), the
computed ``s2/d`` of a dependent row stays below 12 eps: the floor of 64 eps
is above that noise with a margin, and far below the squared relative distance
of a genuinely independent row at relative distance 1e-6 (1e-12, 70 times the
floor), which is accepted.  ``dep_tol`` stays the caller's knob above the floor
(the floor only matters for ``dep_tol < 1.2e-7``).  Every path uses the same
quantity and the same threshold, so the dense and structured paths reach the
same verdict up to rounding of ``s2`` itself (a few eps d, far from the
threshold unless a row sits at relative distance 1.2e-7 to within 1e-8).

**Where it applies.**  The rule decides *admission*: a guessed working set
(the first subproblem, dense or compiled), the initial working set of the
method, and each row a step would add.  A working set already admitted by it
is refactorised in the iterations of the compiled method after a row is
dropped; there the pivots, in exact arithmetic, are no smaller than at
admission (removing rows only enlarges the distances of the others), so a
refactorisation only checks that its pivots are positive and finite (a NaN
guard, :func:`walkqp.solver.compiled._cholesky` with ``thr = 0``), as the
QR-updated method never re-tests its factor.  Phase 1
(:func:`walkqp.solver.phase1.find_feasible_point`) makes no dependence verdict:
its equality-only case is a least-squares solve whose result is accepted on its
residual, whatever the rank.
"""

from __future__ import annotations

import numpy as np

#: the default relative-distance tolerance dep_tol of every solver entry point
DEP_TOL = 1e-10
#: the rounding floor of a squared relative distance (module docstring)
DEP_FLOOR = 64.0 * float(np.finfo(float).eps)


def threshold(dep_tol: float = DEP_TOL) -> float:
    """The squared relative distance at or below which a row is dependent:
    ``dep_tol^2 + DEP_FLOOR`` (module docstring)."""
    if not dep_tol >= 0.0:
        raise ValueError(f"dep_tol must be a non-negative number, got {dep_tol!r}")
    return dep_tol * dep_tol + DEP_FLOOR


#: :func:`threshold` at the default dep_tol, for the compiled guess kernels (no dep_tol argument)
DEFAULT_THRESHOLD = threshold(DEP_TOL)


def independent(s2: float, d: float, thr: float) -> bool:
    """Whether a row of squared norm ``d`` at squared distance ``s2`` from the span of
    the rows before it is independent of them: ``s2 > thr * d`` with ``thr =``
    :func:`threshold` (``False`` for a NaN, a zero norm or a negative pivot)."""
    return s2 > thr * d


def independent_pivots(s2: np.ndarray, d: np.ndarray, thr: float) -> np.ndarray:
    """:func:`independent` elementwise (boolean array), for the dense factorisations."""
    return s2 > thr * d
