"""The forms of the window QP in a scenario report: the fastest entry per formulation.

An entry is (backend, variant, formulation) (:mod:`walkqp.mpc.forms`).  Per
formulation and settings profile the table names the entry with the
smallest median solve time and the one with the smallest median step
(``step_s`` = the build of the form that backend consumes + its solve), over
the successful windows, among the entries that solved at least half of the
most-solved entry's windows (as :func:`walkqp.report.spread.fastest` picks
"the fastest other backend"); walkqp's oracle and floor, which start from the
known active set, are left out.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from walkqp.report.markdown import md_table
from walkqp.report.tables import CONDENSED, base_variant, bool_column


def formulation_order(names: pd.Series | list[str]) -> list[str]:
    """condensed, sparse, then partial:M by M, then any other name sorted."""

    def key(f: str) -> tuple[int, int, str]:
        if f == CONDENSED:
            return (0, 0, f)
        if f == "sparse":
            return (1, 0, f)
        if f.startswith("partial:") and f.split(":", 1)[1].isdigit():
            return (2, int(f.split(":", 1)[1]), f)
        return (3, 0, f)

    return sorted(dict.fromkeys(str(f) for f in names), key=key)


def entry_medians(windows: pd.DataFrame, settings: str) -> pd.DataFrame:
    """Per (backend, variant, formulation) of one profile: medians of solve and step, success.

    Columns backend, variant (without its form), formulation, n_ok, success_rate,
    time_median_s, step_median_s.
    """
    w = windows[windows["settings"] == settings]
    out = []
    cols = [
        "backend", "variant", "formulation", "n_ok", "success_rate", "time_median_s",
        "step_median_s",
    ]  # fmt: skip
    if w.empty:
        return pd.DataFrame(columns=cols)
    forms = w["formulation"] if "formulation" in w else pd.Series(CONDENSED, index=w.index)
    w = w.assign(formulation=forms.fillna(CONDENSED).astype(str))
    for (b, v, f), g in w.groupby(["backend", "variant", "formulation"], sort=False):
        ok = g[bool_column(g["success"])]
        t = pd.to_numeric(ok["time_median_s"], errors="coerce").dropna()
        step = (
            pd.to_numeric(ok["step_s"], errors="coerce").dropna()
            if "step_s" in ok
            else pd.Series([], dtype=float)
        )
        out.append(
            {
                "backend": b,
                "variant": base_variant(v),
                "formulation": f,
                "n_ok": int(ok["window"].nunique()),
                "success_rate": float(bool_column(g["success"]).mean()),
                "time_median_s": float(t.median()) if len(t) else math.nan,
                "step_median_s": float(step.median()) if len(step) else math.nan,
            }
        )
    return pd.DataFrame(out, columns=cols)


def _fair(e: pd.DataFrame) -> pd.DataFrame:
    real = e[~((e["backend"] == "walkqp") & e["variant"].isin(("oracle", "floor")))]
    real = real[real["n_ok"] > 0]
    if real.empty:
        return real
    return real[real["n_ok"] >= 0.5 * real["n_ok"].max()]


def fastest_per_formulation(windows: pd.DataFrame, settings: str) -> pd.DataFrame:
    """One row per formulation: the fastest entry by median solve and by median step."""
    e = _fair(entry_medians(windows, settings))
    rows = []
    for f in formulation_order(e["formulation"]) if len(e) else []:
        g = e[e["formulation"] == f]
        row: dict[str, object] = {"formulation": f, "entries": len(g)}
        for col, name in (("time_median_s", "solve"), ("step_median_s", "step")):
            h = g[np.isfinite(g[col])]
            if len(h):
                r = h.loc[h[col].idxmin()]
                row[f"fastest_{name}"] = f"{r['backend']}/{r['variant']}"
                row[f"{name}_median_s"] = float(r[col])
            else:
                row[f"fastest_{name}"] = "-"
                row[f"{name}_median_s"] = math.nan
        rows.append(row)
    cols = ["formulation", "entries", "fastest_solve", "solve_median_s", "fastest_step",
            "step_median_s"]  # fmt: skip
    return pd.DataFrame(rows, columns=cols)


def fastest_table_markdown(windows: pd.DataFrame, settings: str) -> str:
    """:func:`fastest_per_formulation` as a markdown table (times in ms)."""
    t = fastest_per_formulation(windows, settings)
    if t.empty:
        return "*no successful entry*\n"

    def ms(x: float) -> str:
        return f"{x * 1e3:.3g}" if math.isfinite(x) else "-"

    body = [
        [r.formulation, r.entries, r.fastest_solve, ms(r.solve_median_s), r.fastest_step,
         ms(r.step_median_s)]
        for r in t.itertuples(index=False)
    ]  # fmt: skip
    head = ["formulation", "entries", "fastest solve", "median solve (ms)", "fastest step",
            "median step (ms)"]  # fmt: skip
    return md_table(head, body, "lrlrlr")
