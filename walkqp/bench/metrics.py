"""Accuracy metrics of one solution of a window QP.

For a window QP ``min 1/2 x'Px + q'x  s.t.  Gx <= h, Ax = b`` and the outcome of
an adapter (:class:`walkqp.backends.SolveOutcome`), :func:`evaluate` computes:

objective
    ``f(x) = 1/2 x'Px + q'x``.
objective_error
    ``|f(x) - f*| / max(1, |f*|)`` against the reference objective ``f*``
    (given, or computed as ``f(reference_x)``); NaN without reference.
primal_residual, dual_residual, duality_gap
    qpbenchmark's optimality conditions, computed by qpsolvers'
    ``Solution.primal_residual()``, ``dual_residual()`` and
    ``duality_gap()`` on a :class:`qpsolvers.Solution` built from the
    outcome::

        r_p = max(0, max(G x - h), max|A x - b|)
        r_d = || P x + q + A'y + G'z ||_inf
        r_g = | x'Px + q'x + b'y + h'z |

    qpsolvers returns ``inf`` for the dual residual and the gap when the
    multipliers are missing; here they are reported as NaN instead (a
    missing value, not an infinitely bad one).  A failed outcome (``found``
    False or no ``x``) gets ``inf`` residuals and NaN objective values.
zmp_violation_m
    The largest violation of the ZMP constraints in metres,
    ``max(0, max_i (G_i x - h_i) / s_i)``.  Each ZMP row is
    ``(a_x Pu_k, a_y Pu_k) U <= c`` for an edge normal ``(a_x, a_y)``, so a row
    violation divided by ``s_i = ||(a_x, a_y)||`` is a distance.  ``row_scale``
    gives ``s_i`` per row (default 1: rows already have unit normals).
    Equality rows are not included.
success
    qpbenchmark's rule: ``found and r_p < tol.primal and r_d < tol.dual and
    r_g < tol.gap`` with the tolerances of the settings profile
    (:data:`TOLERANCES`, qpbenchmark's values: ``default`` 1 / 1 / 1,
    ``low_accuracy`` 1e-3, ``mid_accuracy`` 1e-6, ``high_accuracy`` 1e-9; the
    ``runtime`` tolerance, 10 s, is the time limit and is not checked here).
    When multipliers are missing (dual residual or gap NaN) the rule falls
    back to ``found and r_p < tol.primal and objective_error < tol.gap``
    (``success_rule == "primal+objective"``), or to ``found and r_p <
    tol.primal`` when there is no reference either (``"primal"``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from walkqp.mpc.qp import WindowQP

__all__ = [
    "Tolerance",
    "TOLERANCES",
    "SolutionMetrics",
    "objective",
    "relative_objective_error",
    "zmp_violation",
    "evaluate",
]


@dataclass(frozen=True)
class Tolerance:
    """Solution validation tolerances (qpbenchmark's ``Tolerance``)."""

    primal: float
    dual: float
    gap: float
    runtime: float


#: qpbenchmark's tolerances per settings profile.
TOLERANCES: dict[str, Tolerance] = {
    "default": Tolerance(primal=1.0, dual=1.0, gap=1.0, runtime=10.0),
    "low_accuracy": Tolerance(primal=1e-3, dual=1e-3, gap=1e-3, runtime=10.0),
    "mid_accuracy": Tolerance(primal=1e-6, dual=1e-6, gap=1e-6, runtime=10.0),
    "high_accuracy": Tolerance(primal=1e-9, dual=1e-9, gap=1e-9, runtime=10.0),
}


@dataclass
class SolutionMetrics:
    """Metrics of one outcome; see the module docstring for the formulas."""

    objective: float
    objective_error: float
    primal_residual: float
    dual_residual: float
    duality_gap: float
    zmp_violation_m: float
    success: bool
    success_rule: str
    found: bool

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def objective(qp: WindowQP, x: np.ndarray) -> float:
    """``1/2 x'Px + q'x``."""
    x = np.asarray(x, dtype=float)
    return float(0.5 * x @ (qp.P @ x) + qp.q @ x)


def relative_objective_error(f: float, f_ref: float) -> float:
    """``|f - f_ref| / max(1, |f_ref|)``."""
    return float(abs(f - f_ref) / max(1.0, abs(f_ref)))


def zmp_violation(
    qp: WindowQP, x: np.ndarray, row_scale: np.ndarray | float | None = None
) -> float:
    """``max(0, max_i (G_i x - h_i) / row_scale_i)`` in metres."""
    if qp.n_ineq == 0:
        return 0.0
    viol = qp.G @ np.asarray(x, dtype=float) - qp.h
    if row_scale is not None:
        scale = np.broadcast_to(np.asarray(row_scale, dtype=float), viol.shape)
        if np.any(scale <= 0):
            raise ValueError("row_scale must be positive")
        viol = viol / scale
    return float(max(0.0, np.max(viol)))


#: the qpsolvers Problem of the last few windows evaluated (every combination's row of a
#: window is evaluated against the same one): ``id(qp) -> (qp, problem)``
_PROBLEMS: dict[int, tuple[WindowQP, Any]] = {}


def _problem(qp: WindowQP) -> Any:
    """``qpsolvers.Problem`` of ``qp`` (its matrices as they are), made once per window object."""
    import qpsolvers

    hit = _PROBLEMS.get(id(qp))
    if hit is not None and hit[0] is qp:
        return hit[1]
    problem = qpsolvers.Problem(**qp.problem())
    if len(_PROBLEMS) >= 8:
        _PROBLEMS.clear()
    _PROBLEMS[id(qp)] = (qp, problem)
    return problem


def _qpsolvers_solution(qp: WindowQP, x: np.ndarray, y: Any, z: Any) -> Any:
    import qpsolvers

    sol = qpsolvers.Solution(_problem(qp))
    sol.found = True
    sol.x = np.asarray(x, dtype=float)
    sol.y = None if y is None else np.asarray(y, dtype=float).reshape(-1)
    sol.z = None if z is None else np.asarray(z, dtype=float).reshape(-1)
    if qp.n_eq == 0 and sol.y is not None and sol.y.size == 0:
        sol.y = None
    return sol


def evaluate(
    qp: WindowQP,
    outcome: Any,
    reference_x: np.ndarray | None = None,
    reference_objective: float | None = None,
    *,
    row_scale: np.ndarray | float | None = None,
    settings_profile: str = "default",
    tolerance: Tolerance | None = None,
) -> SolutionMetrics:
    """Metrics of ``outcome`` (anything with ``x``, ``y``, ``z``, ``found``).

    Parameters
    ----------
    qp : the window QP.
    outcome : a :class:`walkqp.backends.SolveOutcome` (or duck-typed).
    reference_x, reference_objective : the reference solution / objective
        (``reference_objective`` wins when both are given).
    row_scale : per-row norm of the edge normal of each ``G`` row (or a
        scalar), to express the ZMP violation in metres; default 1.
    settings_profile : selects the tolerances in :data:`TOLERANCES`.
    tolerance : explicit tolerances, overriding the profile's.
    """
    if tolerance is None:
        if settings_profile not in TOLERANCES:
            raise ValueError(
                f"unknown settings profile {settings_profile!r}; valid profiles: "
                f"{', '.join(TOLERANCES)}"
            )
        tolerance = TOLERANCES[settings_profile]
    f_ref = reference_objective
    if f_ref is None and reference_x is not None:
        f_ref = objective(qp, reference_x)
    x = getattr(outcome, "x", None)
    found = bool(getattr(outcome, "found", False)) and x is not None
    if found:
        x = np.asarray(x, dtype=float).reshape(-1)
        found = x.shape == (qp.n_vars,) and bool(np.all(np.isfinite(x)))
    if not found:
        return SolutionMetrics(
            objective=math.nan,
            objective_error=math.nan,
            primal_residual=math.inf,
            dual_residual=math.inf,
            duality_gap=math.inf,
            zmp_violation_m=math.nan,
            success=False,
            success_rule="not_found",
            found=False,
        )
    f = objective(qp, x)
    err = math.nan if f_ref is None else relative_objective_error(f, float(f_ref))
    y = getattr(outcome, "y", None)
    z = getattr(outcome, "z", None)
    if y is not None and np.asarray(y).size != qp.n_eq:
        y = None
    if z is not None and np.asarray(z).size != qp.n_ineq:
        z = None
    sol = _qpsolvers_solution(qp, x, y, z)
    r_p = float(sol.primal_residual())
    r_d = float(sol.dual_residual())
    r_g = float(sol.duality_gap())
    missing_y = qp.n_eq > 0 and y is None
    missing_z = qp.n_ineq > 0 and z is None
    if missing_y or missing_z or not math.isfinite(r_d):
        r_d = math.nan
    if missing_y or missing_z or not math.isfinite(r_g):
        r_g = math.nan
    if not (math.isnan(r_d) or math.isnan(r_g)):
        rule = "kkt"
        success = r_p < tolerance.primal and r_d < tolerance.dual and r_g < tolerance.gap
    elif not math.isnan(err):
        rule = "primal+objective"
        success = r_p < tolerance.primal and err < tolerance.gap
    else:
        rule = "primal"
        success = r_p < tolerance.primal
    return SolutionMetrics(
        objective=f,
        objective_error=err,
        primal_residual=r_p,
        dual_residual=r_d,
        duality_gap=r_g,
        zmp_violation_m=zmp_violation(qp, x, row_scale),
        success=bool(success),
        success_rule=rule,
        found=True,
    )
