"""One row per solve (``windows.csv``) and the summary per combination (``summary.csv``).

A row keeps the median and the minimum of the repeats' solve times, as the
adapter reports them, and the median of the harness's own clock around each
call (``harness_s``, :mod:`walkqp.backends.harness`).  A solve slower than
the time limit is a failure even when it found the solution (qpbenchmark's
runtime rule), slower by either clock: the rule is applied to the median over
repeats of ``max(solve_s, harness_s)``.  ``time_flag`` says when the adapter's
own account of the call is far below the harness's (its time columns are not
to be trusted).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from walkqp.backends.harness import (
    busy_time,
    claimed_time,
    limit_time,
    median_finite,
    time_flag,
)
from walkqp.bench.budgeted import BUDGET_COLUMNS, BUDGET_DEFAULTS
from walkqp.bench.metrics import evaluate
from walkqp.bench.plan import Combination
from walkqp.mpc.forms import CONDENSED
from walkqp.mpc.qp import WindowQP

COLUMNS = [
    "scenario",
    "window",
    "backend",
    "variant",
    "settings",
    "status",
    "found",
    "success",
    "time_median_s",
    "time_min_s",
    "wall_s",
    "build_s",
    "iterations",
    "active_set_changes",
    "n_active",
    "objective",
    "objective_error",
    "primal_residual",
    "dual_residual",
    "duality_gap",
    "zmp_violation_m",
    "mode",
    "repeats",
    "reason",
    # the control step (issue: the step, not just the solve)
    "round",
    "window_build_s",
    "step_s",
    # the harness clock (walkqp.backends.harness): kept together, at the end
    "harness_s",
    "time_flag",
    # real-time budgets (walkqp.bench.budgeted): what the controller applied
    *BUDGET_COLUMNS,
    # the form of the window QP the backend was handed (walkqp.mpc.forms)
    "formulation",
]


SUMMARY_COLUMNS = [
    "backend",
    "variant",
    "settings",
    "n_windows",
    "success_rate",
    "time_median_s",
    "time_p95_s",
    "time_max_s",
    "time_shgeom_s",
    "iterations_mean",
    "iterations_max",
    "objective_error_max",
    "rounds",
    "time_p99_s",
    "window_build_median_s",
    "step_median_s",
    "step_p99_s",
    "harness_median_s",
    "formulation",
]


#: Shift of the shifted geometric mean of solve times, in seconds.  qpbenchmark
#: uses 10 s for problems that take seconds; here solves take 10 us to 10 ms, and
#: a 10 s shift would turn the mean into an arithmetic one.  10 us is the order of
#: the fastest solves: ratios above it count geometrically, noise below it does not.
SHGEOM_SHIFT_S = 1e-5


# ------------------------------------------------------------------ rows


def make_row(
    sc_name: str,
    qp: WindowQP,
    combo: Combination,
    outs: list[Any],
    ref_x: np.ndarray | None,
    mode: str,
    note: str = "",
    time_limit: float = math.inf,
    round_: int = 0,
    window_build_s: float = math.nan,
    budget_fields: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One table row from the repeated outcomes of a window (the last is kept).

    A solve whose median time ``median_r max(solve_s_r, harness_s_r)`` over
    the repeats r exceeds ``time_limit`` is not a success (qpbenchmark's
    runtime rule), even if the backend found the solution: its status becomes
    ``time_limit`` and the reason says how long it took and by which clock.
    ``harness_s`` is the median of the harness clock; ``time_flag`` is
    :func:`walkqp.backends.harness.time_flag` of the medians of the adapter's
    own account (:func:`~walkqp.backends.harness.claimed_time`) and of the
    harness clock less the thread's run-queue wait
    (:func:`~walkqp.backends.harness.busy_time`).

    ``window_build_s`` is the time to build the window this backend consumes
    from the new state (:mod:`walkqp.bench.buildtime`); ``step_s`` =
    ``window_build_s`` + the median solve time is the controller's step.

    ``budget_fields`` fills the budget columns (:data:`BUDGET_DEFAULTS` when
    absent: no budget, nothing applied).
    """
    out = outs[-1]
    m = evaluate(qp, out, ref_x, settings_profile=combo.settings) if out.x is not None else None
    reason = "; ".join(r for r in (out.reason, note) if r)
    times = [o.solve_s for o in outs]
    status, success = out.status, bool(m.success) if m is not None else False
    t_med = median_finite(times)
    h_med = median_finite([getattr(o, "harness_s", math.nan) for o in outs])
    t_lim = median_finite([limit_time(o) for o in outs])
    flag = time_flag(
        median_finite([claimed_time(o) for o in outs]), median_finite([busy_time(o) for o in outs])
    )
    if out.found and math.isfinite(t_lim) and t_lim > time_limit:
        clock = "" if t_lim == t_med else ", by the harness clock"
        reason = "; ".join(
            r
            for r in (
                f"solved in {t_lim:.3g} s{clock}, over the {time_limit:g} s time limit ({status})",
                reason,
            )
            if r
        )
        status, success = "time_limit", False
    return {
        "scenario": sc_name,
        "window": qp.index,
        "backend": combo.backend,
        "variant": combo.variant,
        "settings": combo.settings,
        "status": status,
        "found": bool(out.found and out.x is not None),
        "success": success,
        "time_median_s": t_med,
        "time_min_s": float(np.nanmin(times)) if any(math.isfinite(t) for t in times) else math.nan,
        "wall_s": median_finite([o.wall_s for o in outs]),
        "build_s": median_finite([o.build_s for o in outs if o.build_s is not None])
        if any(o.build_s is not None for o in outs)
        else math.nan,
        "iterations": out.iterations if out.iterations is not None else math.nan,
        "active_set_changes": out.active_set_changes
        if out.active_set_changes is not None
        else math.nan,
        "n_active": out.n_active if out.n_active is not None else math.nan,
        "objective": m.objective if m else math.nan,
        "objective_error": m.objective_error if m else math.nan,
        "primal_residual": m.primal_residual if m else math.nan,
        "dual_residual": m.dual_residual if m else math.nan,
        "duality_gap": m.duality_gap if m else math.nan,
        "zmp_violation_m": m.zmp_violation_m if m else math.nan,
        "mode": mode,
        "repeats": len(outs),
        "reason": reason,
        "round": int(round_),
        "window_build_s": float(window_build_s),
        "step_s": float(window_build_s) + t_med,
        "harness_s": h_med,
        "time_flag": flag,
        **{**BUDGET_DEFAULTS, **(budget_fields or {})},
        "formulation": getattr(combo, "formulation", CONDENSED),
    }


def summarize(df: pd.DataFrame, time_limit: float = 1.0) -> pd.DataFrame:
    """Per (backend, variant, settings, formulation): success, time statistics, iterations.

    Rows without a ``formulation`` column (tables that predate it) are the
    condensed form.

    Times are the per-window medians over repeats.  ``time_shgeom_s`` is the
    shifted geometric mean ``exp(mean(log(t + s))) - s`` with s =
    :data:`SHGEOM_SHIFT_S`, a failed window counting as ``time_limit`` (as
    qpbenchmark counts failures at its time limit).  Median, p95 and max are
    over the successful windows (every round of a timed backend: ``rounds``
    says how many), as are the step statistics (``window_build_s`` + solve)
    and ``harness_median_s``, the median of the rows' harness clock.
    """
    rows = []
    if df.empty:
        return pd.DataFrame(columns=SUMMARY_COLUMNS)
    # closed loop under several budgets: one summary row per budget, too
    by_budget = "budget" in df and df["budget"].nunique() > 1
    df = with_formulation(df)
    keys = ["backend", "variant", "settings", "formulation"] + (["budget"] if by_budget else [])
    for key, g in df.groupby(keys, sort=False):
        b, v, s, f = key[:4]
        ok = g[g["success"].astype(bool)]
        t_ok = ok["time_median_s"].astype(float)
        t_all = np.where(g["success"].astype(bool), g["time_median_s"].astype(float), time_limit)
        t_all = np.where(np.isfinite(t_all), t_all, time_limit)
        it = pd.to_numeric(g["iterations"], errors="coerce")
        err = pd.to_numeric(g["objective_error"], errors="coerce")
        rows.append(
            {
                "backend": b,
                "variant": v,
                "settings": s,
                "n_windows": int(g["window"].nunique()) if "window" in g else len(g),
                "success_rate": float(g["success"].astype(bool).mean()),
                "time_median_s": float(t_ok.median()) if len(t_ok) else math.nan,
                "time_p95_s": float(t_ok.quantile(0.95)) if len(t_ok) else math.nan,
                "time_max_s": float(t_ok.max()) if len(t_ok) else math.nan,
                "time_shgeom_s": float(
                    np.exp(np.mean(np.log(t_all + SHGEOM_SHIFT_S))) - SHGEOM_SHIFT_S
                ),
                "iterations_mean": float(it.mean()) if it.notna().any() else math.nan,
                "iterations_max": float(it.max()) if it.notna().any() else math.nan,
                "objective_error_max": float(err.max()) if err.notna().any() else math.nan,
                **step_statistics(g, ok),
                "harness_median_s": _harness_median(ok),
                "formulation": f,
                **({"budget": key[4]} if by_budget else {}),
            }
        )
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS + (["budget"] if by_budget else []))


def with_formulation(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with a ``formulation`` column: ``"condensed"`` where a table predates it or left it empty."""
    if "formulation" in df and not df["formulation"].isna().any():
        return df
    df = df.copy()
    col = df["formulation"] if "formulation" in df else pd.Series(index=df.index, dtype=object)
    df["formulation"] = col.fillna(CONDENSED).replace("", CONDENSED)
    return df


def step_statistics(rows: pd.DataFrame, ok: pd.DataFrame) -> dict[str, float]:
    """The round count, p99 solve time and the step statistics of one entry.

    ``rows`` are all its windows, ``ok`` the successful ones.  The step is the
    controller's whole update, ``step_s = window_build_s + solve``: its median
    and p99 are over the successful windows, the build's median over all.
    Columns a table predates give NaN.
    """

    def col(name: str, g: pd.DataFrame) -> pd.Series:
        if name not in g:
            return pd.Series([], dtype=float)
        return pd.to_numeric(g[name], errors="coerce").dropna()

    t, step, build = col("time_median_s", ok), col("step_s", ok), col("window_build_s", rows)
    return {
        "rounds": int(pd.to_numeric(rows["round"]).nunique()) if "round" in rows else 1,
        "time_p99_s": float(t.quantile(0.99)) if len(t) else math.nan,
        "window_build_median_s": float(build.median()) if len(build) else math.nan,
        "step_median_s": float(step.median()) if len(step) else math.nan,
        "step_p99_s": float(step.quantile(0.99)) if len(step) else math.nan,
    }


def _harness_median(ok: pd.DataFrame) -> float:
    """Median harness time of the successful rows (NaN for tables without the column)."""
    if "harness_s" not in ok:
        return math.nan
    h = pd.to_numeric(ok["harness_s"], errors="coerce").dropna()
    return float(h.median()) if len(h) else math.nan
