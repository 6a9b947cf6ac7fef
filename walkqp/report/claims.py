"""The paper's claims next to this run's numbers, and the project's speed targets.

:func:`claims` returns one row per claim of Dimitrov et al. (ICRA 2008), with
the figure this run measured, where it comes from and whether it holds.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from walkqp.report.realtime import realtime_claim
from walkqp.report.tables import (
    HIGH,
    PAPER_WINDOW,
    ScenarioTables,
    entry_rows,
    int_list,
    load_tables,
    median_success_time,
)
from walkqp.report.targets import speed_targets
from walkqp.report.verdicts import _check, _Claim

# ====================================================================== claims


def _mode(values: pd.Series) -> tuple[float, str]:
    v = pd.to_numeric(values, errors="coerce").dropna()
    if not len(v):
        return math.nan, "no values"
    counts = v.value_counts()
    extra = (
        ""
        if len(counts) == 1
        else f" (most common of {len(counts)} values {sorted(int(x) for x in counts.index)})"
    )
    return float(counts.index[0]), extra


def claims(out_dir: str | Path) -> pd.DataFrame:
    """The paper's claims next to what the run in ``out_dir`` measured.

    Returns
    -------
    DataFrame with columns ``claim`` (what), ``paper`` (the paper's value or
    statement, text), ``measured`` (float, NaN when it cannot be computed from
    this run), ``source`` (the table and rule it was computed from, or why it
    was not) and ``verdict`` (``yes``/``no``/``n/a``: does the measurement agree).
    """
    out_dir = Path(out_dir)
    tabs = {n: load_tables(out_dir, n) for n in ("nominal", "perturbed", "variable")}
    nom, per, var = tabs["nominal"], tabs["perturbed"], tabs["variable"]
    push = (per.push_windows or [PAPER_WINDOW])[0]
    rows: list[_Claim] = []

    def missing(st: ScenarioTables, table: str) -> str:
        if not st.folder.is_dir():
            return f"not computed: scenario {st.name} is not in this run"
        return f"not computed: {st.name}/{st.problems.get(table, table + '.csv unusable')}"

    # --- problem sizes (Sections III-A, III-E)
    for st, paper, what in (
        (nom, 150, "constant sampling, nominal"),
        (var, 64, "variable sampling, variable"),
    ):
        c = _Claim(f"QP variables per window ({what})", str(paper))
        if st.reference is not None:
            c.measured, extra = _mode(st.reference["n_vars"])
            c.source = f"{st.name}/reference.csv: n_vars{extra}"
        else:
            c.source = missing(st, "reference")
        _check(c, lambda m, p=paper: m == p)
        rows.append(c)

    c = _Claim(
        "Inequality rows of a window with 8 double-support samples (nominal)",
        "316 = 67 x 4 + 8 x 6",
    )
    if nom.reference is not None:
        sixes = np.array([int_list(r).count(6) for r in nom.reference["rows_per_sample"]])
        sel = nom.reference[sixes == 8]
        if len(sel):
            c.measured, extra = _mode(sel["n_ineq"])
            c.source = f"nominal/reference.csv: n_ineq of the {len(sel)} windows whose rows_per_sample holds eight 6s (first: window {int(sel['window'].iloc[0])}){extra}"
        else:
            c.source = "not computed: no nominal window has 8 double-support samples (eight 6s in rows_per_sample)"
    else:
        c.source = missing(nom, "reference")
    _check(c, lambda m: m == 316)
    rows.append(c)

    # --- active constraints at the paper's window (Fig. 1)
    for st, paper, what in ((nom, 5, "no push, nominal"), (per, 12, "with push, perturbed")):
        c = _Claim(f"Active constraints m^a at window {push} ({what})", str(paper))
        if st.reference is not None:
            at = st.reference[st.reference["window"] == push]
            if len(at):
                c.measured = float(pd.to_numeric(at["n_active"], errors="coerce").iloc[0])
                c.source = f"{st.name}/reference.csv: n_active at window {push}"
            else:
                c.source = f"not computed: {st.name}/reference.csv has no window {push} (the run has {len(st.reference)} windows)"
        else:
            c.source = missing(st, "reference")
        _check(c, lambda m, p=paper: m == p)
        rows.append(c)

    # --- the guess (Section IV, Fig. 4)
    guess = entry_rows(nom.windows, "walkqp", "guess")
    cold = entry_rows(nom.windows, "walkqp", "cold")
    c1 = _Claim("Windows with zero active-set changes with the guess (%, nominal)", "> 95")
    c2 = _Claim("Most active-set changes with the guess in one window (nominal)", "1")
    if guess is not None:
        # every window has a previous one: the runner primes the first replayed
        # window with an untimed solve of the window before it
        ch = pd.to_numeric(guess["active_set_changes"], errors="coerce").dropna()
        if len(ch):
            c1.measured = float(100.0 * np.mean(ch.to_numpy() == 0))
            c2.measured = float(ch.max())
            at = guess.loc[ch.index[ch == ch.max()], "window"].astype(int).tolist()
            where = ", ".join(map(str, at[:5])) + (", ..." if len(at) > 5 else "")
            src = (
                f"nominal/windows.csv: active_set_changes of walkqp/guess/{HIGH}, {len(ch)} windows "
                "(the first is guessed from the window before it, solved untimed)"
            )
            c1.source = src + f", share equal to 0 ({int((ch != 0).sum())} windows with changes)"
            c2.source = src + f", maximum (at window {where})"
        else:
            c1.source = c2.source = (
                "not computed: walkqp/guess has no active_set_changes in nominal/windows.csv"
            )
    else:
        why = (
            missing(nom, "windows")
            if nom.windows is None
            else f"not computed: no walkqp/guess/{HIGH} rows in nominal/windows.csv"
        )
        c1.source = c2.source = why
    _check(c1, lambda m: m > 95.0)
    _check(c2, lambda m: m <= 1)
    rows += [c1, c2]

    c = _Claim(
        "Windows where the changes without guess equal m^a (%, nominal)",
        "100 (the counts coincide)",
    )
    if cold is not None and nom.reference is not None:
        ref = nom.reference[["window", "n_active"]].copy()
        ref["n_active_ref"] = pd.to_numeric(ref["n_active"], errors="coerce")
        m = cold[["window", "active_set_changes"]].merge(
            ref[["window", "n_active_ref"]], on="window"
        )
        m = m.dropna(subset=["active_set_changes", "n_active_ref"])
        if len(m):
            c.measured = float(
                100.0
                * np.mean(
                    m["active_set_changes"].to_numpy(float) == m["n_active_ref"].to_numpy(float)
                )
            )
            c.source = f"nominal/windows.csv walkqp/cold/{HIGH} active_set_changes = nominal/reference.csv n_active, {len(m)} windows"
        else:
            c.source = "not computed: no window has both counts"
    else:
        c.source = (
            missing(nom, "windows")
            if nom.windows is None
            else (
                missing(nom, "reference")
                if nom.reference is None
                else f"not computed: no walkqp/cold/{HIGH} rows in nominal/windows.csv"
            )
        )
    _check(c, lambda m: m >= 99.999)
    rows.append(c)

    # --- Fig. 3: variable vs constant sampling with the dual solvers
    for solver in ("quadprog", "daqp"):
        c = _Claim(
            f"Median QP time variable / constant sampling ({solver}, cold)",
            "< 1 (variable clearly faster, Fig. 3)",
        )
        a, b = entry_rows(var.windows, solver, "cold"), entry_rows(nom.windows, solver, "cold")
        if a is not None and b is not None:
            ta, tb = median_success_time(a), median_success_time(b)
            if ta == ta and tb == tb and tb > 0:
                c.measured = ta / tb
                c.source = (
                    f"variable/windows.csv / nominal/windows.csv: median time_median_s of the successful "
                    f"{solver}/cold/{HIGH} windows ({ta * 1e3:.3g} ms / {tb * 1e3:.3g} ms)"
                )
            else:
                c.source = f"not computed: {solver}/cold/{HIGH} has no successful window in one of the runs"
        else:
            gone = [st for st, r in ((var, a), (nom, b)) if r is None]
            c.source = "; ".join(
                missing(st, "windows")
                if st.windows is None
                else f"not computed: no {solver}/cold/{HIGH} rows in {st.name}/windows.csv"
                for st in gone
            )
        _check(c, lambda m: m < 1.0)
        rows.append(c)

    # --- the hot start in time
    c = _Claim(
        "Median QP time walkqp cold / guess (nominal)", "> 1 (the hot start saves work, Sec. IV)"
    )
    if cold is not None and guess is not None:
        ta, tb = median_success_time(cold), median_success_time(guess)
        if ta == ta and tb == tb and tb > 0:
            c.measured = ta / tb
            c.source = (
                f"nominal/windows.csv: median time_median_s of the successful walkqp/cold/{HIGH} / "
                f"walkqp/guess/{HIGH} windows ({ta * 1e3:.3g} ms / {tb * 1e3:.3g} ms)"
            )
        else:
            c.source = "not computed: walkqp cold or guess has no successful window"
    else:
        c.source = (
            missing(nom, "windows")
            if nom.windows is None
            else f"not computed: walkqp cold/guess {HIGH} rows missing in nominal/windows.csv"
        )
    _check(c, lambda m: m > 1.0)
    rows.append(c)
    rows += speed_targets(out_dir)
    rows.append(_Claim(**realtime_claim(out_dir)))

    return pd.DataFrame(
        [vars(r) for r in rows],
        columns=["claim", "paper", "measured", "source", "verdict", "spread"],
    )
