"""The generic adapter: any qpsolvers backend, ``cold`` and (where it works) ``warm``.

``cold``
    Every window from scratch through :func:`qpsolvers.solve_problem`.
``warm``
    The same call with ``initvals`` = the previous solution shifted by one
    sample (:func:`walkqp.backends.warmstart.shift_primal`).  Registered only
    for backends whose qpsolvers wrapper really forwards ``initvals``; the
    evidence, read in each wrapper and checked on window QPs, is
    :data:`WARM_START_EVIDENCE`.

No ``hot`` here: a qpsolvers call rebuilds the solver every time.  ``solve_s``
and ``build_s`` are qpsolvers' ``Solution.solve_time`` and ``build_time``.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from walkqp.backends.base import BaseAdapter
from walkqp.backends.contract import SolveOutcome
from walkqp.backends.warmstart import shift_primal
from walkqp.mpc.qp import WindowQP

#: qpsolvers backends handled by :class:`QpsolversAdapter`.
QPSOLVERS_BACKENDS: tuple[str, ...] = (
    "clarabel",
    "cvxopt",
    "daqp",
    "ecos",
    "highs",
    "osqp",
    "piqp",
    "proxqp",
    "qpalm",
    "quadprog",
    "pyqpmad",
    "scs",
    "gurobi",
    "kvxopt",
    "qtqp",
    "sip",
)


#: Whether each qpsolvers 4.13 wrapper really forwards ``initvals``, with the
#: evidence read in ``qpsolvers/solvers/<name>_.py`` (and checked on window
#: QPs: iterations or times change with ``initvals``).
WARM_START_EVIDENCE: dict[str, tuple[bool, str]] = {
    "osqp": (True, "solver.warm_start(x=initvals) after setup (x only, y left at 0)"),
    "proxqp": (
        True,
        "kwargs['x'] = initvals -> proxqp.dense.solve(..., x=...) (WARM_START, y=z=0)",
    ),
    "cvxopt": (True, "initvals={'x': ...} -> coneqp copies x; s and z start at ones"),
    "scs": (True, "data['x'] = initvals -> scs.solve() warm_start=True with x (y, s None)"),
    "daqp": (
        True,
        "daqp.solve(..., primal_start=initvals): initial active set from the nearly "
        "active rows at x (the 'ignored by DAQP' warning of the wrapper is stale)",
    ),
    "qpalm": (
        False,
        "wrapper bug: kwargs['x'] = initvals is then setattr() on qpalm.Settings, which "
        "has no 'x', and the AttributeError is swallowed; Solver.warm_start is never called",
    ),
    "pyqpmad": (
        False,
        "initvals only fills the output buffer 'primal'; qpmad (Goldfarb-Idnani) starts "
        "from the unconstrained minimum whatever it holds",
    ),
    "clarabel": (False, "warns 'warm-start values are ignored'"),
    "ecos": (False, "warns 'warm-start values are ignored by this wrapper'"),
    "highs": (False, "warns 'warm-start values are not available for this solver'"),
    "piqp": (False, "warns 'warm-start values are ignored by PIQP'"),
    "quadprog": (False, "warns 'warm-start values are ignored by quadprog'"),
    "gurobi": (False, "warns 'warm-start values are ignored by this wrapper'"),
    "kvxopt": (True, "initvals={'x': ...} -> coneqp copies x (the cvxopt wrapper's code)"),
    "qtqp": (False, "initvals never reach QTQP.solve (warns 'ignored' when verbose)"),
    "sip": (True, "initial_primal = initvals -> sip.Solver.solve(initial_primal)"),
}


def _qpsolvers_iterations(backend: str, extras: dict) -> tuple[int | None, int | None]:
    """(iterations, active_set_changes) from a qpsolvers Solution's extras."""
    try:
        if backend in ("osqp", "proxqp", "piqp", "qpalm"):
            return int(extras["info"].iter), None
        if backend == "quadprog":
            it = extras["iterations"]
            iact = np.asarray(extras.get("iact", []))
            drops = int(it[1])
            return int(it[0]), int(np.count_nonzero(iact > 0)) + 2 * drops
        if backend in ("cvxopt", "kvxopt"):
            return int(extras["iterations"]), None
        if backend == "sip":
            return int(extras["sip_output"].num_iterations), None
        if backend in ("ecos", "scs"):
            return int(extras["iter"]), None
        if backend == "pyqpmad":
            n = int(extras["num_iterations"])
            return n, n
    except (KeyError, TypeError, AttributeError, ValueError, IndexError):
        pass
    return None, None


#: Gurobi's status codes as words (https://docs.gurobi.com/projects/optimizer/en/current/reference/numericcodes/statuscodes.html)
_GUROBI_STATUS = {
    2: "optimal",
    3: "infeasible",
    4: "infeasible or unbounded",
    5: "unbounded",
    7: "iteration limit",
    9: "time limit",
    12: "numeric error",
    13: "suboptimal (inaccurate)",
}


def _raw_status(backend: str, extras: dict) -> str:
    try:
        if backend in ("osqp", "proxqp", "piqp", "qpalm"):
            return str(extras["info"].status)
        if backend == "gurobi":  # Gurobi's numeric status codes (GRB.Status)
            code = extras["status"]
            return _GUROBI_STATUS.get(int(code), f"gurobi status {code}")
        if backend in ("clarabel", "cvxopt", "kvxopt", "scs", "qtqp"):
            return str(extras["status"])
        if backend == "sip":
            return str(extras["sip_output"].exit_status)
        if backend == "ecos":
            return f"{extras.get('exitFlag')}: {extras.get('infostring', '')}"
    except (KeyError, TypeError, AttributeError):
        pass
    return ""


def classify_status(raw: str) -> str:
    """Normalise a backend status text to the outcome vocabulary."""
    s = raw.lower()
    if "iter" in s:
        return "iteration_limit"
    if "time" in s:
        return "timeout"
    if "infeas" in s:
        return "infeasible"
    if "inaccurate" in s or "almost" in s or "closest" in s:
        return "inaccurate"
    if "numer" in s:
        return "numerical_error"
    return "failed"


class QpsolversAdapter(BaseAdapter):
    """``cold`` / ``warm`` adapter through :func:`qpsolvers.solve_problem`."""

    def __init__(self, backend: str, variant: str, settings: dict[str, Any] | None = None) -> None:
        if variant not in ("cold", "warm"):
            raise ValueError(f"qpsolvers adapters have variants cold, warm; got {variant!r}")
        super().__init__(backend, variant, settings)
        import qpsolvers  # noqa: F401 - fail early if missing

    def _solve(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome:
        import qpsolvers

        initvals = shift_primal(qp, previous, previous_qp) if self.variant == "warm" else None
        problem = qpsolvers.Problem(**qp.problem())
        kwargs = dict(self.solver_kwargs)
        t0 = time.perf_counter_ns()
        sol = qpsolvers.solve_problem(
            problem, solver=self.backend, initvals=initvals, verbose=False, **kwargs
        )
        t1 = time.perf_counter_ns()
        info: dict[str, Any] = {"warm_started": initvals is not None}
        if sol.solve_time is not None:
            solve_s = float(sol.solve_time)
            info["solve_s_source"] = "qpsolvers"
        else:
            solve_s = (t1 - t0) * 1e-9
            info["solve_s_source"] = "wrapper_wall"
        extras = sol.extras if isinstance(sol.extras, dict) else {}
        iters, changes = _qpsolvers_iterations(self.backend, extras)
        raw = _raw_status(self.backend, extras)
        if raw:
            info["raw_status"] = raw
        found = bool(sol.found)
        z = None if sol.z is None else np.array(sol.z, dtype=float)
        working_set = None
        if found and z is not None and self.backend in ("quadprog", "daqp", "pyqpmad"):
            working_set = np.flatnonzero(z != 0.0)  # exact zeros off the working set
        return SolveOutcome(
            x=None if sol.x is None else np.array(sol.x, dtype=float),
            y=None if sol.y is None else np.array(sol.y, dtype=float),
            z=z,
            status="optimal" if found else classify_status(raw),
            found=found,
            solve_s=solve_s,
            build_s=None if sol.build_time is None else float(sol.build_time),
            wall_s=math.nan,
            iterations=iters,
            active_set_changes=changes,
            n_active=None,
            working_set=working_set,
            reason="" if found else (raw or "backend reported no solution"),
            info=info,
        )
