"""Settings profiles: one accuracy target mapped onto each backend's own options.

``high_accuracy`` asks every backend for 1e-9 (primal, dual, gap), ``default``
leaves each backend at its own defaults; :data:`NATIVE_TIME_LIMIT` says which
backends take the per-solve time limit natively.
"""

from __future__ import annotations

import math
from typing import Any

#: Absolute tolerance of each settings profile (qpbenchmark's test sets);
#: ``default`` leaves every backend at its own defaults.
#: other names users give backends (package names, short names)
_ALIASES = {"qpmad": "pyqpmad", "highspy": "highs", "proxsuite": "proxqp"}

PROFILES: dict[str, float | None] = {
    "default": None,
    "low_accuracy": 1e-3,
    "mid_accuracy": 1e-6,
    "high_accuracy": 1e-9,
}


#: Names of the per-solve time limit setting of the backends that have one.
NATIVE_TIME_LIMIT: dict[str, str] = {
    "clarabel": "time_limit",
    "daqp": "time_limit",
    "gurobi": "TimeLimit",
    "sip": "time_limit",
    "highs": "time_limit",
    "osqp": "time_limit",
    "qpalm": "time_limit",
    "scs": "time_limit_secs",
    "qpoases": "time_limit",
}


#: Settings of every profile that keep a backend on one thread, as the runner
#: keeps BLAS and OpenMP (Gurobi otherwise starts one thread per core).
SINGLE_THREAD: dict[str, dict[str, Any]] = {"gurobi": {"Threads": 1}}


def _accuracy_settings(backend: str, eps: float) -> dict[str, Any]:
    """Backend parameter names for an absolute tolerance ``eps``.

    Follows qpbenchmark's ``SolverSettings.set_eps_abs`` / ``set_eps_rel``
    (relative tolerances set to 0), plus OSQP solution polishing, CVXOPT /
    ECOS ``abstol``/``reltol`` (gap tolerances; qpbenchmark only sets
    ``feastol``) and HiGHS without QP regularization, see the table in
    :func:`solver_settings`.
    """
    table: dict[str, dict[str, Any]] = {
        "clarabel": {"tol_feas": eps, "tol_gap_abs": eps, "tol_gap_rel": 0.0},
        "cvxopt": {"feastol": eps, "abstol": eps, "reltol": eps},
        "daqp": {"primal_tol": eps, "dual_tol": eps},
        "ecos": {"feastol": eps, "abstol": eps, "reltol": eps},
        "highs": {
            "dual_feasibility_tolerance": eps,
            "primal_feasibility_tolerance": eps,
            # HiGHS' QP solver adds a proximal term (default 1e-7) that biases
            # the solution when P has eigenvalues ~1e-6 (the jerk weight):
            # objective errors ~1e-5 on window QPs, exact without it.
            "qp_regularization_value": 0.0,
        },
        "osqp": {"eps_abs": eps, "eps_rel": 0.0, _osqp_polish_key(): True},
        "piqp": {
            "eps_abs": eps,
            "eps_rel": 0.0,
            "check_duality_gap": True,
            "eps_duality_gap_abs": eps,
            "eps_duality_gap_rel": 0.0,
        },
        "proxqp": {
            "eps_abs": eps,
            "eps_rel": 0.0,
            "check_duality_gap": True,
            "eps_duality_gap_abs": eps,
            "eps_duality_gap_rel": 0.0,
        },
        "qpalm": {"eps_abs": eps, "eps_rel": 0.0},
        "scs": {"eps_abs": eps, "eps_rel": 0.0},
        # Gurobi: its minimum FeasibilityTol / OptimalityTol is 1e-9
        "gurobi": {
            "FeasibilityTol": max(eps, 1e-9),
            "OptimalityTol": max(eps, 1e-9),
            "BarConvTol": eps,
        },
        "kvxopt": {"feastol": eps, "abstol": eps, "reltol": eps},
        "qtqp": {"tol_feas": eps, "tol_gap_abs": eps, "tol_gap_rel": 0.0},
        "sip": {"eps_abs": eps, "eps_rel": 0.0},
        # HPIPM: its IPM's residual tolerances in SPEED mode with 50 iterations (SPEED
        # stops at 15; ROBUST's iterative refinement took 4x the time for the same
        # optimum on nominal windows 0-29).  Complementarity eps / 100: the duality gap
        # sums t lam over ~400 rows (at eps 7 of perturbed's windows 0-99, at eps / 10 4 of
        # its even windows, had a gap over 1e-9; none at eps / 100).  Where HPIPM's
        # complementarity floors above it (1.5e-11, fast windows 0 and 160) with the
        # other residuals met, the adapter takes the iterate (hpipm.COMP_STALL)
        "hpipm": {
            "mode": "speed",
            "iter_max": 50,
            "tol_stat": eps,
            "tol_eq": eps,
            "tol_ineq": eps,
            "tol_comp": eps * 1e-2,
        },
        # Active-set solvers without a tolerance that matters here:
        "quadprog": {},
        "pyqpmad": {},
    }
    return dict(table.get(backend, {}))


def _osqp_polish_key() -> str:
    try:
        from importlib.metadata import version

        major = int(version("osqp").split(".")[0])
    except Exception:  # noqa: BLE001 - not installed or odd version string
        major = 1
    return "polishing" if major >= 1 else "polish"


def solver_settings(
    backend: str,
    settings_profile: str = "default",
    time_limit: float | None = None,
    extra_settings: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Keyword settings passed to a backend for a profile and a time limit.

    =========  ===============================================================
    backend    ``high_accuracy`` (eps = 1e-9; ``mid``: 1e-6, ``low``: 1e-3)
    =========  ===============================================================
    clarabel   tol_feas, tol_gap_abs = eps; tol_gap_rel = 0
    cvxopt     feastol, abstol, reltol = eps
    daqp       primal_tol, dual_tol = eps
    ecos       feastol, abstol, reltol = eps
    highs      dual_feasibility_tolerance, primal_feasibility_tolerance = eps;
               qp_regularization_value = 0
    osqp       eps_abs = eps; eps_rel = 0; polishing = True
    piqp       eps_abs, eps_duality_gap_abs = eps; eps_rel,
               eps_duality_gap_rel = 0; check_duality_gap = True
    proxqp     same names as piqp
    qpalm      eps_abs = eps; eps_rel = 0
    scs        eps_abs = eps; eps_rel = 0
    gurobi     FeasibilityTol, OptimalityTol = max(eps, 1e-9); BarConvTol = eps
    kvxopt     feastol, abstol, reltol = eps (as cvxopt)
    qtqp       tol_feas, tol_gap_abs = eps; tol_gap_rel = 0
    sip        eps_abs = eps; eps_rel = 0
    hpipm      mode = speed; iter_max = 50; tol_stat, tol_eq, tol_ineq = eps;
               tol_comp = eps / 100
    quadprog   (none)
    pyqpmad    (none)
    =========  ===============================================================

    ``time_limit`` (seconds) is added under :data:`NATIVE_TIME_LIMIT`'s name
    for the backends that have one (clarabel, daqp, highs, osqp, qpalm, sip:
    ``time_limit``; scs: ``time_limit_secs``; gurobi: ``TimeLimit``) when it
    is finite and positive.
    Every profile adds :data:`SINGLE_THREAD` (gurobi: ``Threads = 1``).
    ``extra_settings`` override everything.
    """
    if settings_profile not in PROFILES:
        raise ValueError(
            f"unknown settings profile {settings_profile!r}; valid profiles: {', '.join(PROFILES)}"
        )
    eps = PROFILES[settings_profile]
    out: dict[str, Any] = {} if eps is None else _accuracy_settings(backend, eps)
    out.update(SINGLE_THREAD.get(backend, {}))
    if (
        time_limit is not None
        and math.isfinite(time_limit)
        and time_limit > 0
        and backend in NATIVE_TIME_LIMIT
    ):
        out[NATIVE_TIME_LIMIT[backend]] = float(time_limit)
    out.update(extra_settings or {})
    return out


def has_native_time_limit(backend: str, variant: str = "cold") -> bool:
    """Whether the adapter enforces the per-solve time limit by itself.

    Backends without one (cvxopt, ecos, piqp, proxqp, quadprog, pyqpmad and
    user callables) should be run through :class:`walkqp.backends.isolation.IsolatedAdapter`.
    """
    backend = _ALIASES.get(backend, backend)
    return backend in NATIVE_TIME_LIMIT
