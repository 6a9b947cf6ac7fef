"""Closed loop per backend: each combination drives its own rollout.

Closed-loop mode: each combination drives its own rollout (its solution is
applied, the state it produces is the next window's state, pushes happen as
the scenario says); rows are as in replay, with the objective error measured
against an exact solve of that same window, plus one rollout summary per
combination (see :func:`closed_loop`); with per-step budgets, one rollout per
combination and budget (:mod:`walkqp.bench.budgeted`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from walkqp.backends.budget import NO_BUDGET, Budget, enforcement
from walkqp.bench.budgeted import carried, choose_applied, step_fields, zmp_violations
from walkqp.bench.journal import Journal
from walkqp.bench.plan import Combination, RunConfig
from walkqp.bench.progress import _progress
from walkqp.bench.rows import make_row
from walkqp.bench.solving import open_adapter
from walkqp.mpc.closedloop import Rollout, StepResult, quadprog_solver, rollout
from walkqp.mpc.qp import WindowQP
from walkqp.mpc.scenario import Scenario


@dataclass
class RolloutSummary:
    """One closed-loop rollout of one combination (under one budget)."""

    backend: str
    variant: str
    settings: str
    status: str
    windows_completed: int
    first_failure: float
    failure_reason: str
    max_zmp_violation_m: float
    max_com_deviation_m: float
    budget: str = "none"
    budget_enforced: str = "none"
    fell: bool = False
    steps_solution: int = 0
    steps_iterate: int = 0
    steps_fallback: int = 0
    budget_hits: int = 0
    budget_ignored: int = 0
    max_zmp_violation_applied_m: float = math.nan
    max_zmp_violation_plan_m: float = math.nan
    max_objective_gap_applied: float = math.nan
    formulation: str = "condensed"


def _budgeted(combo: Combination, budget: Budget) -> Combination:
    if not budget.active:
        return combo
    return Combination(
        combo.backend,
        combo.variant,
        combo.settings,
        {**combo.extra, "budget": budget},
        combo.formulation,
    )


def closed_loop(
    sc: Scenario,
    ro_ref: Rollout,
    combos: Sequence[Combination],
    cfg: RunConfig,
    journal: Journal,
    keep: dict[tuple[str, str, str, str], dict[str, list]] | None = None,
) -> list[RolloutSummary]:
    """Each combination drives its own rollout (``--mode closed-loop``), under each budget.

    The violation is measured on the applied trajectory: the largest distance
    of the ZMP outside the support polygon at every control period, and on
    each window's predicted samples (the rows' zmp_violation_m).  The CoM
    deviation is against the reference rollout at the same times.

    With budgets (``cfg.budgets``, :class:`walkqp.backends.budget.Budget`)
    every combination runs once per budget, the adapter getting it through
    its native option; a solve stopped by it never ends the rollout: the
    controller applies the solution, the iterate or the fallback
    (:func:`walkqp.bench.budgeted.choose_applied`) and carries it on to the
    next window; so it does under the budget ``none`` (unlimited: the
    backend's own limits only) when it is one of ``cfg.budgets``.  Without
    ``cfg.budgets`` a failed solve ends the rollout, as before.  The rows of a rollout are written once it ends (their CoM
    deviation needs its trajectory).  ``keep``, when given, receives each
    rollout's trajectory under the key (backend, variant, settings, budget).
    """
    summaries = []
    ref_com = np.column_stack([ro_ref.trajectory["com_x"], ro_ref.trajectory["com_y"]])
    budgets: list[Budget] = list(cfg.budgets) or [NO_BUDGET]
    # with budgets (``none`` among them) the controller always applies what it has
    policy = bool(cfg.budgets)
    runs = [(b, c) for b in budgets for c in combos]
    bar = _progress(sc.run.windows * len(runs), f"{sc.name} (closed loop)", cfg.progress)
    for budget, combo0 in runs:
        combo = _budgeted(combo0, budget)
        runner = open_adapter(combo, cfg, None, None, ro_ref.builder)
        if hasattr(runner, "forms"):  # a formed combination: its frames before the rollout
            runner.forms.precompute_all()
        state: dict[str, Any] = {
            "prev": None, "prev_qp": None, "plan": None, "plan_qp": None, "first": True,
        }  # fmt: skip
        rows: list[dict[str, Any]] = []
        steps: list[dict[str, Any]] = []  # budget fields of every step, settling included

        def solve(
            qp: WindowQP,
            _combo: Combination = combo,
            _runner: Any = runner,
            _state: dict = state,
            _budget: Budget = budget,
            _rows: list = rows,
            _steps: list = steps,
        ) -> StepResult:
            outs = _runner.solve_many(
                qp, _state["prev"], _state["prev_qp"], cfg.repeat, cfg.repeat_budget_s,
                first=_state.pop("first", False),  # a settling window: kernels may compile
            )  # fmt: skip
            out = outs[-1]
            form_build = getattr(_runner, "last_build_s", None)
            _runner.commit(qp, out)
            if not policy:
                _state["prev"], _state["prev_qp"] = (out, qp) if out.found else (None, None)
                ap = None
            else:
                ap = choose_applied(
                    qp, out, _budget, _combo.backend, _state["plan"], _state["plan_qp"]
                )
                _state["prev"], _state["prev_qp"] = carried(out, ap), qp
                _state["plan"], _state["plan_qp"] = ap.x, qp
            if ap is not None and qp.index < 0:  # settling: counted in the summary, no row
                _steps.append(step_fields(qp, ap, _budget, None))
            if qp.index >= 0:
                ref = quadprog_solver(qp)
                fields = note = None
                if ap is not None:
                    fields, note = step_fields(qp, ap, _budget, ref.x), ap.message
                    _steps.append(fields)
                elif out.found and out.x is not None:
                    fields = {"applied": "solution"}
                    fields.update(zip(("zmp_violation_applied_m", "zmp_violation_plan_m"),
                                      zmp_violations(qp, np.asarray(out.x, float)), strict=True))  # fmt: skip
                _rows.append(
                    make_row(
                        sc.name,
                        qp,
                        _combo,
                        outs,
                        ref.x,
                        "closed-loop",
                        note or "",
                        cfg.time_limit,
                        budget_fields=fields,
                    )  # fmt: skip
                )
                _rows[-1]["_form_build_s"] = form_build
                if bar is not None:
                    bar.update(1)
            if ap is not None:
                return StepResult(ap.x, "optimal", out.working_set)
            if not out.found or out.x is None:
                return StepResult(
                    None, "failed" if out.status == "optimal" else out.status, None, out.reason
                )
            return StepResult(np.asarray(out.x, float), "optimal", out.working_set)

        try:
            runner.reset()
            ro = rollout(sc, solve, keep_qps=False)
        finally:
            runner.close()
        tr = ro.trajectory
        if keep is not None:
            key = (combo.backend, combo.variant, combo.settings, budget.label)
            if combo.formulation != "condensed":
                key = (
                    combo.backend,
                    combo.variant,
                    f"{combo.settings}, {combo.formulation}",
                    key[3],
                )
            keep[key] = tr
        t = np.array(tr["t"])
        z = np.column_stack([tr["zmp_x"], tr["zmp_y"]])
        viol = 0.0
        for k in range(1, len(t)):
            poly = ro.timeline.phases[int(ro.timeline.phase_index(t[k]))].polygon
            viol = max(viol, float(poly.distance_outside(z[k])))
        com = np.column_stack([tr["com_x"], tr["com_y"]])
        n = min(len(com), len(ref_com))
        dev = float(np.max(np.linalg.norm(com[:n] - ref_com[:n], axis=1))) if n else math.nan
        settle = sc.settle_windows
        for r in rows:
            i = settle + int(r["window"])
            if i < n:
                r["com_deviation_m"] = float(np.linalg.norm(com[i] - ref_com[i]))
            if r.get("_form_build_s") is not None:  # the form's build from the window's state
                r["window_build_s"] = float(r["_form_build_s"])
                r["step_s"] = r["window_build_s"] + r["time_median_s"]
            elif i < len(ro.build_times):  # the rollout timed each window's (dense) build
                r["window_build_s"] = float(ro.build_times[i])
                r["step_s"] = r["window_build_s"] + r["time_median_s"]
            journal.add(r)
        first_fail = next(
            (
                w.qp.index if w.qp is not None else i
                for i, w in enumerate(ro.windows)
                if w.status != "optimal"
            ),
            math.nan,
        )
        summaries.append(
            RolloutSummary(
                combo.backend,
                combo.variant,
                combo.settings,
                ro.status,
                sum(w.status == "optimal" for w in ro.windows),
                first_fail,
                ro.message,
                viol,
                dev,
                **_budget_summary(steps, budget, combo.backend, ro.status),
                formulation=combo.formulation,
            )
        )
    if bar is not None:
        bar.close()
    return summaries


def _budget_summary(
    rows: list[dict[str, Any]], budget: Budget, backend: str, status: str
) -> dict[str, Any]:
    """The budget fields of a rollout summary from its steps (settling windows included)."""

    def biggest(col: str) -> float:
        vals = [float(r[col]) for r in rows if math.isfinite(float(r[col]))]
        return max(vals) if vals else math.nan

    applied = [r["applied"] for r in rows]
    return {
        "budget": budget.label,
        "budget_enforced": enforcement(backend, budget),
        "fell": status == "fall",
        "steps_solution": applied.count("solution"),
        "steps_iterate": applied.count("iterate"),
        "steps_fallback": applied.count("fallback"),
        "budget_hits": sum(bool(r["budget_hit"]) for r in rows),
        "budget_ignored": sum(bool(r["budget_ignored"]) for r in rows),
        "max_zmp_violation_applied_m": biggest("zmp_violation_applied_m"),
        "max_zmp_violation_plan_m": biggest("zmp_violation_plan_m"),
        "max_objective_gap_applied": biggest("objective_gap_applied"),
    }
