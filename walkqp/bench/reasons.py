"""Why a row failed, in words and numbers: the ``rule`` and ``reason`` columns of a row.

A row has ``success = False`` for exactly one of these causes, checked in this
order (:func:`explain`); its ``rule`` column holds the cause's name (one of
:data:`RULES`) and its ``reason`` says the measured value and the threshold:

``crash``
    the adapter raised (status ``error``) or its worker process died
    (``crash``): the reason carries the exception or the exit signal.
``given up``
    not solved: the combination was over the time limit on each of its first
    K windows (``--give-up-after K``, status ``skipped``).
``time limit``
    the backend stopped at its own time limit (``timeout``), or it answered
    but the median over repeats of ``max(solve_s, harness_s)`` was over the
    run's limit (qpbenchmark's runtime rule, by the adapter's clock).
``harness clock``
    as ``time limit``, but only by the harness's clock: the adapter's own
    account of the call (``max(wall_s, solve_s + build_s)``) was within the
    limit (:mod:`walkqp.backends.harness`).
``no answer``
    no usable ``x`` within the time limit (over it, the rule is ``time limit``) (``found`` False: infeasible, iteration limit, non-finite
    entries, ...): the residuals cannot be computed; ``primal_residual``,
    ``dual_residual`` and ``duality_gap`` are ``inf`` and the reason says so.
``ZMP violation``, ``primal residual``
    ``r_p = max(0, max(G x - h), max|A x - b|) >= tol.primal``
    (:mod:`walkqp.bench.metrics`); named ``ZMP violation`` (in metres: the
    rows of ``G`` have unit edge normals) when the inequality rows, the ZMP
    constraints (5) of the window, reach the tolerance, else ``primal
    residual`` (the equality rows, e.g. the fixed jerks (16c) of fast sampling).
``dual residual``
    ``r_d = ||P x + q + A'y + G'z||_inf >= tol.dual``.
``duality gap``
    ``r_g = |x'Px + q'x + b'y + h'z| >= tol.gap``.
``objective error``
    without multipliers (the dual residual and the gap cannot be computed,
    and the reason says so) the rule compares the objective with the exact
    reference's: ``|f(x) - f*| / max(1, |f*|) >= tol.gap``.

When several checks of the solution fail, the reason lists each (the rule is
the first).  The thresholds are qpbenchmark's tolerances of the row's
settings profile (:data:`walkqp.bench.metrics.TOLERANCES`), e.g.
``duality gap 1.3e-06 > 1e-09 (high_accuracy)``.
"""

from __future__ import annotations

import math

import pandas as pd

from walkqp.bench.metrics import SolutionMetrics, Tolerance

__all__ = ["RULES", "explain", "failure_notes", "solution_checks", "threshold_text"]

#: the causes of a failed row, in the order :func:`explain` checks them
RULES = (
    "crash",
    "given up",
    "time limit",
    "harness clock",
    "no answer",
    "ZMP violation",
    "primal residual",
    "dual residual",
    "duality gap",
    "objective error",
)

_CRASH = ("error", "crash")
_TIMEOUT = ("timeout", "time_limit")
_SKIPPED = ("skipped",)

NOT_COMPUTABLE = "dual residual and duality gap not computable: the backend returned no multipliers"


def threshold_text(name: str, value: float, limit: float, profile: str, unit: str = "") -> str:
    """``"duality gap 1.3e-06 > 1e-09 (high_accuracy)"``: a failed ``value < limit`` check."""
    if not math.isfinite(value) and not math.isinf(value):
        return f"{name} not computable ({profile} tolerance {limit:g}{unit})"
    op = ">" if value > limit else ">="
    return f"{name} {value:.2g}{unit} {op} {limit:g}{unit} ({profile})"


def solution_checks(m: SolutionMetrics, tol: Tolerance, profile: str) -> list[tuple[str, str]]:
    """``(rule, text)`` of every check of ``m.success_rule`` that ``m`` fails.

    Empty when every check passes (or ``m`` has no solution: see :func:`explain`).
    """
    if not m.found:
        return []
    out: list[tuple[str, str]] = []
    if not m.primal_residual < tol.primal:
        zmp = m.zmp_violation_m
        if math.isfinite(zmp) and zmp >= tol.primal:
            text = threshold_text("ZMP violation", zmp, tol.primal, profile, " m")
            if m.primal_residual > zmp:
                text += f", primal residual {m.primal_residual:.2g}"
            out.append(("ZMP violation", text))
        else:
            rp = threshold_text("primal residual", m.primal_residual, tol.primal, profile)
            out.append(("primal residual", rp))
    if m.success_rule == "kkt":
        for rule, value, limit in (
            ("dual residual", m.dual_residual, tol.dual),
            ("duality gap", m.duality_gap, tol.gap),
        ):
            if not value < limit:
                out.append((rule, threshold_text(rule, value, limit, profile)))
    elif m.success_rule == "primal+objective" and not m.objective_error < tol.gap:
        text = threshold_text("objective error", m.objective_error, tol.gap, profile)
        out.append(("objective error", f"{text} against the reference ({NOT_COMPUTABLE})"))
    return out


def explain(
    status: str,
    found: bool,
    metrics: SolutionMetrics | None,
    tol: Tolerance,
    profile: str,
    *,
    over_limit: str = "",
    by_harness: bool = False,
    backend_reason: str = "",
    late: str = "",
) -> tuple[str, str]:
    """``(rule, reason)`` of a failed row (see the module docstring); ``("", "")`` if none.

    Parameters
    ----------
    status : the row's status before the time-limit rule (the backend's).
    found : whether the backend handed back a solution (``found`` and ``x``).
    metrics : :func:`walkqp.bench.metrics.evaluate` of the outcome, or None
        without ``x``.
    tol, profile : the tolerances and the name of the settings profile.
    over_limit : the time-limit rule's text when the solve was over the limit
        (``"solved in 0.031 s, over the 0.02 s time limit"``), else ``""``.
    by_harness : the limit was exceeded only by the harness clock.
    backend_reason : the backend's own text (exception, status message).
    late : for an outcome without a solution, the text saying it took longer
        than the run's limit (``"stopped after 0.0515 s, over the 0.02 s time
        limit"``), else ``""``: such a row's rule is ``time limit`` (a solver
        stopped by its own time limit often reports a plain failure).
    """
    own = f": {backend_reason}" if backend_reason else ""
    if status in _CRASH:
        return "crash", f"crash ({status}){own}"
    if status in _SKIPPED:
        return "given up", f"given up{own}"
    checks = solution_checks(metrics, tol, profile) if metrics is not None and found else []
    if over_limit:
        rule = "harness clock" if by_harness else "time limit"
        extra = "; ".join(t for _, t in checks)
        return rule, "; ".join(t for t in (over_limit, extra) if t)
    if status in _TIMEOUT:
        return "time limit", f"time limit ({status}){own}; no answer, residuals not computable"
    if metrics is None or not metrics.found:
        if metrics is None:
            what = "no solution returned, residuals not computable"
        elif status == "non_finite":
            what = "residuals not computable from a non-finite x"
        elif found:
            what = "x is not a finite vector of the window's size, residuals not computable"
        else:
            what = "the backend did not accept its last iterate, residuals not computed"
        if late:
            return "time limit", f"{late}: no answer ({status}){own}; {what}"
        return "no answer", f"no answer ({status}){own}; {what}"
    if checks:
        return checks[0][0], "; ".join(t for _, t in checks)
    return "", ""


def _entries(df: pd.DataFrame) -> pd.Series:
    """``"backend (variant, settings[, formulation F][, budget B])"`` per row."""
    text = df["backend"].astype(str) + " (" + df["variant"].astype(str) + ", "
    text += df["settings"].astype(str)
    if "formulation" in df:
        f = df["formulation"].astype(str)
        text += (", " + f).where(~f.isin(("condensed", "", "nan")), "")
    if "budget" in df:
        b = df["budget"].astype(str)
        text += b.where(b.isin(("none", "", "nan")), ", budget " + b).where(
            ~b.isin(("none", "", "nan")), ""
        )
    return text + ")"


def failure_notes(df: pd.DataFrame, scenario: str) -> list[str]:
    """One note per rule that failed rows of a scenario's table: counts per combination.

    ``"perturbed: duality gap on 300 rows: qpalm (cold, high_accuracy) 300 of 300;
    first qpalm (cold, high_accuracy) window 0: duality gap 1.3e-06 > 1e-09
    (high_accuracy)"``.  Rules in :data:`RULES` order; a row without a rule
    (a table of an older version) counts as ``unexplained``.
    """
    if df.empty:
        return []
    ok = df["success"].astype(bool)
    bad = df[~ok].copy()
    if bad.empty:
        return []
    rules = bad["failed_rule"] if "failed_rule" in bad else pd.Series("", index=bad.index)
    bad["_rule"] = [r if isinstance(r, str) and r else "unexplained" for r in rules]
    entries = _entries(df)
    bad["_entry"] = entries[~ok]
    totals = entries.value_counts()
    order = {r: i for i, r in enumerate(RULES)}
    notes = []
    for rule in sorted(bad["_rule"].unique(), key=lambda r: (order.get(r, len(RULES)), r)):
        g = bad[bad["_rule"] == rule]
        counts = g.groupby("_entry", sort=False).size()
        per = ", ".join(f"{e} {n} of {int(totals[e])}" for e, n in counts.items())
        first = g.iloc[0]
        why = first["reason"] if isinstance(first["reason"], str) and first["reason"] else "-"
        notes.append(
            f"{scenario}: {rule} on {len(g)} rows: {per}; first {first['_entry']} window "
            f"{int(first['window'])}: {why}"
        )
    return notes
