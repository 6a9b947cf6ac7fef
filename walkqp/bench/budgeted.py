"""What the controller applies when a solver's budget ends, and how good that was.

In closed loop under a :class:`walkqp.backends.budget.Budget` every window ends
with a plan the controller applies (its first jerk of each axis), one of:

``solution``
    the backend found the optimum within its budget;
``iterate``
    the budget stopped it (or it gave up without declaring the window
    infeasible: :data:`ITERATE_STATUSES`) and it handed back its last iterate: the home-grown
    primal method's feasible point with its working set (III-D, carried on to
    the next window's guess as III-C says), a dual method's iterate (the
    minimum over the constraints added so far), an interior-point or ADMM
    iterate;
``fallback``
    it handed back nothing, or too late (a time budget enforced from outside,
    on a backend without a time limit of its own): the controller applies the
    previous plan shifted by one sample (:func:`walkqp.backends.warmstart.shift_primal`).

Per step the row records, for the applied plan x,

* ``zmp_violation_applied_m = max(0, max_{i: k_i = 1} (G_i x - h_i))``, the
  ZMP constraints (5) of the first sample, the one the applied jerk decides;
* ``zmp_violation_plan_m = max(0, max_i (G_i x - h_i))`` over the whole
  preview (rows have unit normals, so both are distances in metres);
* ``objective_gap_applied = (f(x) - f*) / max(1, |f*|)`` with ``f`` the
  objective (11) and ``f*`` the exact optimum of the window (quadprog);
* ``com_deviation_m = ||c(t) - c_ref(t)||``, the CoM against the unbudgeted
  reference rollout at the window's time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from walkqp.backends.budget import TIME_SLACK, Budget, budget_ignored, enforcement
from walkqp.backends.contract import SolveOutcome
from walkqp.backends.warmstart import shift_primal
from walkqp.bench.metrics import objective
from walkqp.mpc.qp import WindowQP

#: Statuses that mean "stopped by a limit" (the vocabulary of the adapters).
STOP_STATUSES = ("iteration_limit", "time_limit", "timeout")

#: Statuses whose x is an iterate the controller may apply: stopped by a limit, or
#: a solver's own "not solved (yet)".  A backend that declares the window
#: infeasible, unbounded or numerically broken (OSQP's "primal infeasible
#: inaccurate" after a few ADMM iterations on these feasible QPs) hands back a
#: certificate or garbage, not an estimate: the controller falls back.
ITERATE_STATUSES = (*STOP_STATUSES, "failed", "inaccurate")

#: The block of columns appended to :data:`walkqp.bench.rows.COLUMNS`, with their
#: value for a row without a budget (replay, or closed loop without ``--budget``).
BUDGET_DEFAULTS: dict[str, Any] = {
    "budget": "none",
    "budget_enforced": "none",
    "budget_hit": False,
    "budget_ignored": False,
    "applied": "",
    "zmp_violation_applied_m": math.nan,
    "zmp_violation_plan_m": math.nan,
    "objective_gap_applied": math.nan,
    "com_deviation_m": math.nan,
}
BUDGET_COLUMNS = list(BUDGET_DEFAULTS)


@dataclass
class Applied:
    """The plan the controller applies at one step and why."""

    x: np.ndarray
    applied: str  # solution, iterate, fallback
    budget_hit: bool
    budget_ignored: bool
    enforced: str
    message: str = ""


def fallback_plan(
    qp: WindowQP, plan: np.ndarray | None, plan_qp: WindowQP | None
) -> tuple[np.ndarray, str]:
    """The previous applied plan shifted by one sample; zero jerks if there is none."""
    if plan is not None:
        prev = SolveOutcome(
            x=plan, y=None, z=None, status="optimal", found=True, solve_s=0.0, build_s=None,
            wall_s=0.0, iterations=None, active_set_changes=None, n_active=None, working_set=None,
        )  # fmt: skip
        x = shift_primal(qp, prev, plan_qp)
        if x is not None:
            return x, "previous plan shifted by one sample"
    return np.zeros(qp.n_vars), "no previous plan: zero jerks"


def choose_applied(
    qp: WindowQP,
    out: SolveOutcome,
    budget: Budget,
    backend: str,
    plan: np.ndarray | None,
    plan_qp: WindowQP | None,
) -> Applied:
    """What the controller applies given the outcome ``out`` of a budgeted solve.

    ``plan`` / ``plan_qp``: the plan applied at the previous step and its
    window (for the fallback).  A time budget T is a deadline: an answer whose
    ``solve_s`` exceeds T (a backend without a time limit: ``outside``) or
    ``(1 + TIME_SLACK) T`` (a natively limited one, whose clock is read once
    per iteration) arrived too late and the fallback is applied.
    """
    enforced = enforcement(backend, budget)
    ignored = budget_ignored(budget, out.iterations, out.solve_s)
    notes = []
    if ignored:
        if budget.kind == "iterations":
            notes.append(f"budget {budget.label} ignored: {out.iterations} iterations reported")
        else:
            notes.append(f"budget {budget.label} ignored: the solve took {out.solve_s:.3g} s")
    late = False
    if budget.kind == "time" and math.isfinite(out.solve_s):
        deadline = budget.value * (1.0 if enforced == "outside" else 1.0 + TIME_SLACK)
        late = out.solve_s > deadline
    # qpsolvers reports some backends' limit as a bare "failed" without a count
    # (DAQP, HiGHS): under a budget the backend honours, that is the budget
    unknown = out.status == "failed" and out.iterations is None and enforced == "native"
    hit = (not out.found and (out.status in STOP_STATUSES or unknown)) or late
    x_out = None if out.x is None else np.asarray(out.x, dtype=float)
    usable = x_out is not None and x_out.shape == (qp.n_vars,) and bool(np.all(np.isfinite(x_out)))
    if out.found and usable and not late:
        return Applied(x_out, "solution", hit, ignored, enforced, "; ".join(notes))
    if usable and not late and out.status in ITERATE_STATUSES:
        notes.append(f"applied the {out.status} iterate")
        return Applied(x_out, "iterate", hit, ignored, enforced, "; ".join(notes))
    x, why = fallback_plan(qp, plan, plan_qp)
    if late:
        notes.append(f"the answer came after {out.solve_s:.3g} s, over the {budget.label} deadline")
    elif usable:
        notes.append(f"the backend declared {out.status}: its x is no iterate to apply")
    else:
        notes.append(f"no iterate ({out.status})")
    notes.append(f"fallback: {why}")
    return Applied(x, "fallback", hit, ignored, enforced, "; ".join(notes))


def carried(out: SolveOutcome, ap: Applied) -> SolveOutcome:
    """The outcome handed to the next window's warm or hot start.

    The solution itself, or a copy of the outcome with ``x`` = the applied plan
    and ``found`` True, so that warm starts shift it on as they shift a
    solution; an iterate keeps its working set (the home-grown guess slides
    it, III-C), a fallback has none.
    """
    if ap.applied == "solution":
        return out
    return replace(
        out,
        x=np.array(ap.x, dtype=float),
        found=True,
        status="optimal",
        working_set=out.working_set if ap.applied == "iterate" else None,
        z=out.z if ap.applied == "iterate" else None,
        y=out.y if ap.applied == "iterate" else None,
        info={**out.info, "carried": ap.applied},
    )


def zmp_violations(qp: WindowQP, x: np.ndarray) -> tuple[float, float]:
    """(first sample, whole preview) ``max(0, max(G x - h))`` in metres."""
    if qp.n_ineq == 0:
        return 0.0, 0.0
    r = qp.G @ x - qp.h
    first = np.asarray(qp.layout.row_sample) == 0
    v_first = float(np.max(r[first])) if np.any(first) else 0.0
    return max(0.0, v_first), max(0.0, float(np.max(r)))


def step_fields(
    qp: WindowQP, ap: Applied, budget: Budget, ref_x: np.ndarray | None
) -> dict[str, Any]:
    """The budget columns of a row (CoM deviation filled in after the rollout)."""
    v1, vp = zmp_violations(qp, ap.x)
    gap = math.nan
    if ref_x is not None:
        f_ref = objective(qp, ref_x)
        gap = (objective(qp, ap.x) - f_ref) / max(1.0, abs(f_ref))
    return {
        "budget": budget.label,
        "budget_enforced": ap.enforced,
        "budget_hit": bool(ap.budget_hit),
        "budget_ignored": bool(ap.budget_ignored),
        "applied": ap.applied,
        "zmp_violation_applied_m": v1,
        "zmp_violation_plan_m": vp,
        "objective_gap_applied": float(gap),
        "com_deviation_m": math.nan,
    }
