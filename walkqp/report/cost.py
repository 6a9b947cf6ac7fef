"""What each entry of a run cost: the harness CPU time its solves took, over every scenario.

An entry is a (backend, variant, formulation, settings profile).  Its cost in
one scenario is the sum over its rows of ``harness_s * repeats``: the harness
clock around each adapter call (:mod:`walkqp.backends.harness`, the median
of the window's repeats) times the number of repeats the window got.  That is
the time the solver itself held a core; the harness's own cost per row (the
pipe, the row's metrics) is not in it.  Rows of a combination given up on
(``status == "skipped"``) cost nothing and are counted apart.

:func:`entry_costs` is the table ``results/entry_cost.csv`` (one row per entry,
the costliest first) and :func:`cost_lines` its section of ``README.md``: what
a solver set's entries cost is what decides which of them ``make bench`` can
afford (issue 20, item 6).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from walkqp.report.markdown import md_table

#: the columns of :func:`entry_costs`
COST_COLUMNS = [
    "backend",
    "variant",
    "settings",
    "scenarios",
    "rows",
    "skipped_rows",
    "success_rate",
    "harness_cpu_s",
    "share",
]


def entry_costs(windows: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """One row per entry: its harness CPU seconds over the scenarios' ``windows`` tables.

    Parameters
    ----------
    windows : scenario name -> its windows table (as :func:`walkqp.report.tables.load_tables`
        reads it: ``variant`` names the formulation too).

    Returns
    -------
    The :data:`COST_COLUMNS` table, costliest entry first; ``share`` is the entry's
    fraction of the run's total harness CPU time.
    """
    parts = []
    for name, w in windows.items():
        if w is None or w.empty or "harness_s" not in w:
            continue
        h = pd.to_numeric(w["harness_s"], errors="coerce").fillna(0.0)
        r = pd.to_numeric(w.get("repeats", 1), errors="coerce").fillna(1.0)
        status = w["status"].astype(str) if "status" in w else pd.Series("", index=w.index)
        ok = w["success"].astype(str).str.lower().isin(("true", "1")) if "success" in w else False
        parts.append(
            pd.DataFrame(
                {
                    "backend": w["backend"].astype(str),
                    "variant": w["variant"].astype(str),
                    "settings": w["settings"].astype(str),
                    "scenario": name,
                    "cpu": (h * r).to_numpy(),
                    "skipped": (status == "skipped").to_numpy(),
                    "success": np.asarray(ok, dtype=bool),
                }
            )
        )
    if not parts:
        return pd.DataFrame(columns=COST_COLUMNS)
    d = pd.concat(parts, ignore_index=True)
    g = (
        d.groupby(["backend", "variant", "settings"], sort=False)
        .agg(
            scenarios=("scenario", "nunique"),
            rows=("cpu", "size"),
            skipped_rows=("skipped", "sum"),
            success_rate=("success", "mean"),
            harness_cpu_s=("cpu", "sum"),
        )
        .reset_index()
    )
    total = float(g["harness_cpu_s"].sum())
    g["share"] = g["harness_cpu_s"] / total if total > 0 else np.nan
    g = g.sort_values(
        ["harness_cpu_s", "backend", "variant", "settings"], ascending=[False, True, True, True]
    )
    return g[COST_COLUMNS].reset_index(drop=True)


def cost_lines(costs: pd.DataFrame, scenarios: Sequence[str], top: int = 12) -> list[str]:
    """The README section: the run's total harness CPU time and its ``top`` costliest entries."""
    if costs.empty:
        return []
    total = float(costs["harness_cpu_s"].sum())
    head = costs.head(top)
    body = [
        [
            r.backend,
            r.variant,
            r.settings,
            f"{r.harness_cpu_s:.1f} s",
            f"{100 * r.share:.1f} %",
            f"{100 * r.success_rate:.1f} %",
            int(r.skipped_rows),
        ]
        for r in head.itertuples()
    ]
    return [
        "## What each entry cost",
        "",
        f"Harness CPU time of the solves (the harness clock around each adapter call times its "
        f"repeats, summed over the rows of {', '.join(scenarios)}): {total:.0f} s for "
        f"{len(costs)} entries. The {len(head)} costliest (every entry in "
        "[entry_cost.csv](entry_cost.csv)):",
        "",
        md_table(
            ["backend", "variant", "settings", "harness CPU", "share", "success", "skipped rows"],
            body,
            "lllrrrr",
        ),
        "",
    ]
