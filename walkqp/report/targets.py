"""The project's speed targets against this run, each ratio with its spread.

Every target is a ratio of per-window medians (or a p99 against a median),
high_accuracy, over the successful windows of one scenario, taken side by
side in one run; its spread comes from :func:`walkqp.report.spread.ratio`
(min-max over rounds when both entries ran in rounds, else a paired
bootstrap interval over windows) and the row says which.  The *step* is the
controller's whole update: the window built from the new state plus the
solve (``step_s``).  "The fastest other backend" is the non-walkqp
(backend, variant, formulation) with the smallest median of the compared
quantity (a hot variant where the target says so), among entries that
solved at least half the windows: a backend on the sparse or a partially
condensed form counts with the build of that form (:mod:`walkqp.mpc.forms`).

Targets (the control-step issue and issue 20's fair headline):

- walkqp guess step <= 0.1 x the fastest step of any other (backend, variant,
  formulation) (its window build + its solve) on the constant-sampling
  scenarios, <= 0.3 x on the others (variable sampling, turning, free
  footsteps: issue 21);
- the dense window build <= 0.25 x the fastest native hot solve (nominal);
- walkqp guess <= 1.2 x oracle (every scenario); oracle <= 1.5 x floor (nominal);
- worst case: walkqp guess p99 <= the fastest other backend's hot median (every scenario);
- variable sampling, turning feet and free footsteps: the guess needs zero active-set changes
  in >= 95 % of windows (variable, turning, free-steps);
- and the previous round's: guess <= 0.2 x the fastest qpsolvers entry, < 1 x the fastest
  factorized native dense solver (nominal).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pandas as pd

from walkqp.backends import QPSOLVERS_BACKENDS
from walkqp.report.spread import NOT_COMPUTED, Ratio, fastest, ratio
from walkqp.report.tables import BUILTIN, HIGH, base_variant, entry_rows, load_tables
from walkqp.report.verdicts import _check, _Claim

CONSTANT = ("nominal", "perturbed", "fast")
VARIABLE = ("variable", "variable-perturbed")
#: scenarios whose guess must need zero active-set changes in >= 95 % of windows
ZERO_CHANGE = ("variable", "turning", "free-steps")


def _claim(
    name: str,
    target: str,
    r: Ratio,
    what: str,
    where: str,
    ok: Callable[[float], bool],
) -> _Claim:
    c = _Claim(name, target)
    if r.ok:
        c.measured = r.value
        c.spread = r.text()
        c.lo, c.hi = r.lo, r.hi
        c.source = (
            f"{where}/windows.csv, {HIGH}, successful windows: {what} "
            f"({r.a * 1e3:.3g} ms / {r.b * 1e3:.3g} ms)"
        )
    else:
        c.source = f"not computed: {what} missing in {where}/windows.csv"
    _check(c, ok)
    return c


def _qpsolvers_only(w: pd.DataFrame) -> pd.DataFrame:
    base = w["variant"].map(base_variant)
    return w[w["backend"].isin(QPSOLVERS_BACKENDS) & base.isin(("cold", "warm"))]


def _native_dense(w: pd.DataFrame) -> pd.DataFrame:
    keys = list(zip(w["backend"], w["variant"], strict=True))
    return w[[k in (("quadprog", "hot"), ("pyqpmad", "hot")) for k in keys]]


def speed_targets(out_dir: str | Path) -> list[_Claim]:
    """One claim row per (target, scenario) this run can compute (see the module docstring)."""
    out: list[_Claim] = []
    for name in BUILTIN:
        w = load_tables(Path(out_dir), name).windows
        if w is None or w.empty:
            continue
        G, O, F = "walkqp/guess", "walkqp/oracle", "walkqp/floor"
        hot = fastest(w, "time_median_s", variants=("hot",))
        step_other = fastest(w, "step_s")
        limit = 0.1 if name in CONSTANT else 0.3
        out.append(
            _claim(
                "Step (build + solve) walkqp guess / fastest other (backend, variant, formulation)"
                f" step ({name})",
                f"<= {limit} (project target)",
                ratio(w, G, step_other, "step_s") if step_other else NOT_COMPUTED,
                f"median step_s, {G} / {step_other or 'no other entry'}",
                name,
                lambda m, lim=limit: m <= lim,
            )
        )
        out.append(
            _claim(
                f"Median time walkqp guess / oracle ({name})",
                "<= 1.2 (project target)",
                ratio(w, G, O),
                f"median time_median_s, {G} / {O}",
                name,
                lambda m: m <= 1.2,
            )
        )
        out.append(
            _claim(
                f"Worst case: walkqp guess p99 / fastest other backend's hot median ({name})",
                "<= 1 (project target)",
                ratio(w, G, hot, quantile_a=0.99) if hot else NOT_COMPUTED,
                f"p99 of {G} time_median_s / median of {hot or 'no hot entry'}",
                name,
                lambda m: m <= 1.0,
            )
        )
        if name in ZERO_CHANGE:
            out.append(_zero_change_claim(w, name))
        if name != "nominal":
            continue
        if hot and "window_build_s" in w:
            out.append(_build_claim(w, hot))
        out.append(
            _claim(
                "Median time walkqp oracle / bare equality solve on the true active set (nominal)",
                "<= 1.5 (project target)",
                ratio(w, O, F),
                f"median time_median_s, {O} / {F}",
                name,
                lambda m: m <= 1.5,
            )
        )
        qps = fastest(_qpsolvers_only(w), "time_median_s")
        out.append(
            _claim(
                "Median time walkqp guess / fastest qpsolvers entry (nominal)",
                "<= 0.2 (project target)",
                ratio(w, G, qps) if qps else NOT_COMPUTED,
                f"median time_median_s, {G} / {qps or 'no qpsolvers entry'}",
                name,
                lambda m: m <= 0.2,
            )
        )
        nat = fastest(_native_dense(w), "time_median_s")
        out.append(
            _claim(
                "Median time walkqp guess / fastest factorized native dense solver (nominal)",
                "< 1 (project target)",
                ratio(w, G, nat) if nat else NOT_COMPUTED,
                f"median time_median_s, {G} / {nat or 'no native dense entry'}",
                name,
                lambda m: m < 1.0,
            )
        )
    return out


def _zero_change_claim(w: pd.DataFrame, name: str) -> _Claim:
    """The share of windows the guess solves with no active-set change (a count: no spread)."""
    c = _Claim(
        f"Windows with zero active-set changes with the guess (%, {name})", ">= 95 (project target)"
    )
    rows = entry_rows(w, "walkqp", "guess")
    ch = (
        pd.to_numeric(rows["active_set_changes"], errors="coerce").dropna()
        if rows is not None
        else pd.Series(dtype=float)
    )
    if len(ch):
        c.measured = float(100.0 * (ch == 0).mean())
        c.source = (
            f"{name}/windows.csv: active_set_changes of walkqp/guess/{HIGH}, {len(ch)} rows "
            f"(every round), share equal to 0 ({int((ch != 0).sum())} rows with changes)"
        )
    else:
        c.source = f"not computed: walkqp/guess has no active_set_changes in {name}/windows.csv"
    _check(c, lambda m: m >= 95.0)
    return c


def _build_claim(w: pd.DataFrame, hot: str) -> _Claim:
    """Dense build against the fastest hot solve, both from ``hot``'s rows (same windows, rounds)."""
    pair = w.copy()
    b, v = hot.split("/")
    rows = pair[(pair["backend"] == b) & (pair["variant"] == v)]
    build = rows.assign(variant=v + "#build", time_median_s=rows["window_build_s"])
    r = ratio(pd.concat([pair, build]), f"{b}/{v}#build", hot)
    return _claim(
        "Dense window build / fastest native hot solve (nominal)",
        "<= 0.25 (project target)",
        r,
        f"median window_build_s / median time_median_s of {hot}",
        "nominal",
        lambda m: m <= 0.25,
    )
