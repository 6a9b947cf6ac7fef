"""The report of one scenario: ``<scenario>/report.md`` and its figures (solver comparison)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from walkqp.bench.files import write_text
from walkqp.report import figures as F
from walkqp.report.forms import entry_medians, fastest_table_markdown, formulation_order
from walkqp.report.markdown import _Doc, _fmt, header_lines, md_table, summary_markdown
from walkqp.report.tables import (
    FIGURE_DIR,
    HIGH,
    ScenarioTables,
    bool_column,
    entry_rows,
    int_list,
    read_table,
    settings_order,
    summarize_windows,
)


def first_plans(footsteps: pd.DataFrame) -> pd.DataFrame | None:
    """The first plan of each free footstep (``planned_x``, ``planned_y`` of ``footsteps.csv``).

    A free-footstep rollout's footsteps table (:func:`walkqp.bench.export.footsteps_table`)
    gives each step where it landed (``x``, ``y``) and where the first window that saw it
    free planned it; the figure draws those plans as outlines beside the placed feet.
    None for a predefined plan (no such columns, or none filled).
    """
    if "planned_x" not in footsteps or "planned_y" not in footsteps:
        return None
    plans = footsteps.dropna(subset=["planned_x", "planned_y"])
    if plans.empty:
        return None
    out = plans.assign(x=plans["planned_x"].astype(float), y=plans["planned_y"].astype(float))
    return out.drop(columns=["planned_x", "planned_y"]).reset_index(drop=True)


def _active_points(reference: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    ws, rs = [], []
    for w, a in zip(reference["window"], reference["active"], strict=True):
        rows = int_list(a)
        ws += [int(w)] * len(rows)
        rs += rows
    return np.asarray(ws, dtype=int), np.asarray(rs, dtype=int)


def _window_time(reference: pd.DataFrame | None, window: int) -> float | None:
    if reference is None:
        return None
    at = reference[reference["window"] == window]
    return float(at["t"].iloc[0]) if len(at) else None


def _accuracy_entries(windows: pd.DataFrame) -> pd.DataFrame:
    """Per entry: median time over all windows, worst finite error over the windows that returned a solution."""

    def worst(col: pd.Series) -> float:
        v = pd.to_numeric(col, errors="coerce").abs()
        v = v[np.isfinite(v)]
        return float(v.max()) if len(v) else math.nan

    out = []
    for (b, v, s), g in windows.groupby(["backend", "variant", "settings"], sort=False):
        t = pd.to_numeric(g["time_median_s"], errors="coerce")
        found = g[bool_column(g["found"])] if "found" in g else g
        out.append({
            "backend": b, "variant": v, "settings": s,
            "time_median_s": float(t.median()) if t.notna().any() else math.nan,
            "objective_error": worst(found["objective_error"]),
            "primal_residual": worst(found["primal_residual"]),
        })  # fmt: skip
    return pd.DataFrame(
        out,
        columns=[
            "backend",
            "variant",
            "settings",
            "time_median_s",
            "objective_error",
            "primal_residual",
        ],
    )


def _profile_matrix(windows: pd.DataFrame) -> pd.DataFrame:
    w = windows.copy()
    w["label"] = [F.entry_label(b, v) for b, v in zip(w["backend"], w["variant"], strict=True)]
    w["t"] = np.where(
        bool_column(w["success"]), pd.to_numeric(w["time_median_s"], errors="coerce"), np.nan
    )
    m = w.pivot_table(index="window", columns="label", values="t", aggfunc="first", dropna=False)
    labels = list(dict.fromkeys(w["label"]))
    all_windows = sorted(set(w["window"]))
    return m.reindex(index=all_windows, columns=labels)


# ====================================================================== scenario report


def _scenario_report(
    out_dir: Path, st: ScenarioTables, env: dict[str, Any], env_problem: str
) -> list[Path]:
    folder = st.folder
    doc = _Doc()
    desc = st.scenario.get("description", "")
    doc.add(f"# Scenario `{st.name}`", "")
    if desc:
        doc.add(desc, "")
    doc.add("[index](../README.md) - [paper claims and figures](../paper/report.md)", "")
    doc.add("## Run", "", *header_lines(env, env_problem))
    problems = [f"- {why}" for t, why in st.problems.items()]
    if problems:
        doc.add(
            "Tables that could not be used (the sections that need them are skipped):",
            "",
            *problems,
            "",
        )

    ref = st.reference
    if ref is not None:
        status = ref["status"].astype(str).value_counts()
        st_txt = ", ".join(f"{k}: {v}" for k, v in status.items())
        planned = (
            st.scenario.get("run", {}).get("windows")
            if isinstance(st.scenario.get("run"), dict)
            else None
        )
        n = len(ref)
        lines = [
            f"- reference rollout: {n} windows"
            + (f" of {planned} planned" if planned and planned != n else "")
            + f" ({st_txt})",
            f"- QP size: {_range(ref['n_vars'])} variables, {_range(ref['n_ineq'])} inequality rows, {_range(ref['n_eq'])} equality rows",
            f"- active constraints at the reference solution: {_range(ref['n_active'])} per window",
        ]
        if "sampling_id" in ref:
            lines.append(f"- sampling sequences used: {ref['sampling_id'].nunique()}")
        if st.push_windows:
            lines.append(f"- pushes before window(s): {', '.join(map(str, st.push_windows))}")
        doc.add("## Reference rollout", "", *lines, "")
    windows = st.windows
    summary = st.summary
    summary_note = ""
    if summary is None and windows is not None:
        summary = summarize_windows(windows)
        summary_note = f"*summary.csv unusable ({st.problems.get('summary')}): the table below is computed from windows.csv.*\n"

    # --- summary tables
    doc.add("## Solvers", "")
    if summary is not None:
        if summary_note:
            doc.add(summary_note)
        for s in settings_order(summary["settings"]):
            doc.add(f"### Settings `{s}`", "", summary_markdown(summary, s))
    else:
        doc.skip(
            "Summary table",
            st.problems.get("summary", "summary.csv missing") + " and windows.csv is unusable",
        )
    if windows is not None and "formulation" in windows:
        doc.add(
            "### Fastest entry per formulation",
            "",
            "The window QP in the form each backend was handed (condensed: U only, eq. 12; "
            "sparse: multiple shooting; partial:M: blocks of M stages).  Step = the build of "
            "that form from the new state + the solve.  Entries that solved fewer than half "
            "the most-solved entry's windows, and walkqp's oracle and floor, are left out.",
            "",
        )
        for s in settings_order(windows["settings"]):
            doc.add(f"Settings `{s}`:", "", fastest_table_markdown(windows, s), "")
    if windows is not None:
        fails = windows[~windows["success"]]
        if len(fails):
            doc.add(
                "### Failed windows",
                "",
                "Each failed row's `failed_rule` names the check it failed and its `reason` the "
                "measured value against the settings profile's threshold (`walkqp.bench.reasons`).",
                "",
            )
            body = []
            for (b, v, s), g in fails.groupby(["backend", "variant", "settings"], sort=False):
                statuses = ", ".join(
                    f"{k} x{c}" for k, c in g["status"].astype(str).value_counts().items()
                )
                rule = g["failed_rule"] if "failed_rule" in g else pd.Series("", index=g.index)
                rule = rule.where(rule.notna() & (rule.astype(str) != ""), "unexplained")
                rules = ", ".join(f"{k} x{c}" for k, c in rule.astype(str).value_counts().items())
                reasons = [str(r) for r in g["reason"] if isinstance(r, str) and r.strip()]
                first = reasons[0][:100] if reasons else "-"
                body.append([f"{b}/{v}", s, len(g), statuses, rules, first])
            doc.add(
                md_table(
                    ["entry", "settings", "windows", "status", "rule", "first reason"],
                    body,
                    "llrlll",
                ),
                "",
            )

    rl_path = folder / "rollouts.csv"
    if rl_path.is_file():
        rl, why = read_table(rl_path)
        doc.add("### Closed-loop rollouts", "")
        if rl is not None:
            kinds = {c: ("e" if c.endswith("_m") else "g") for c in rl.columns}
            body = [
                [
                    _fmt(v, kinds[c]) if not isinstance(v, str) else v
                    for c, v in zip(rl.columns, r, strict=True)
                ]
                for r in rl.itertuples(index=False)
            ]
            doc.add(
                "Each entry drives its own rollout (its solutions are applied).",
                "",
                md_table(
                    list(rl.columns),
                    body,
                    "".join("l" if rl[c].dtype == object else "r" for c in rl.columns),
                ),
                "",
            )
        else:
            doc.skip("Closed-loop rollouts table", why)

    bl_path = folder / "baseline.csv"
    if bl_path.is_file():
        bl, why = read_table(bl_path)
        doc.add("### Baseline: ZMP preview control (Kajita et al. 2003)", "")
        if bl is not None:
            body = [
                [_fmt(v, "e") if isinstance(v, float) else str(v) for v in r]
                for r in bl.itertuples(index=False)
            ]
            doc.add(
                "The infinite-horizon LQR with preview that LMPC replaces, on the same footstep plan "
                "and pushes: it has no constraints, so a push can drive its ZMP out of the support "
                "polygon, while LMPC keeps it inside (the paper's motivation, Section I).",
                "",
                md_table(list(bl.columns), body, "l" + "r" * (len(bl.columns) - 1)),
                "",
            )
            if (folder / FIGURE_DIR / "baseline.png").is_file():
                doc.add(f"![ZMP of preview control and LMPC]({FIGURE_DIR}/baseline.png)", "")
        else:
            doc.skip("Baseline table", why)

    # --- figures
    fig = FIGURE_DIR
    doc.add("## Figures", "")
    if windows is not None:
        for s in settings_order(windows["settings"]):
            sub = windows[windows["settings"] == s]
            doc.figure(
                folder,
                f"{fig}/times_{s}.png",
                f"QP time per window, settings {s} (one panel per backend; log scale)",
                lambda p, sub=sub, s=s: F.fig_solver_times(
                    sub, p, title=f"{st.name}: QP time per window ({s})"
                ),
            )
        for s in settings_order(windows["settings"]):
            m = _profile_matrix(windows[windows["settings"] == s])
            doc.figure(
                folder,
                f"{fig}/profile_{s}.png",
                f"Performance profile, settings {s}: fraction of windows solved within tau times the fastest entry on that window (failures never count)",
                lambda p, m=m, s=s: F.fig_performance_profile(
                    m, p, title=f"{st.name}: performance profile ({s})"
                ),
            )
        if "formulation" in windows:
            for s in settings_order(windows["settings"]):
                e = entry_medians(windows, s)
                order = {f: i for i, f in enumerate(formulation_order(e["formulation"]))}
                e = e.assign(_k=e["formulation"].map(order)).sort_values("_k", kind="stable")
                doc.figure(
                    folder,
                    f"{fig}/forms_{s}.png",
                    f"Median solve and step time per backend, grouped by the form of the window QP, settings {s} (log scale)",
                    lambda p, e=e, s=s: F.fig_forms(
                        e, p, title=f"{st.name}: solve and step per formulation ({s})"
                    ),
                )
        acc = _accuracy_entries(windows)
        doc.figure(
            folder,
            f"{fig}/accuracy.png",
            "Accuracy against time: worst finite objective error and primal residual over the windows that returned a solution, against the median time over all windows; one marker per backend/variant/settings",
            lambda p: F.fig_accuracy_time(acc, p, title=f"{st.name}: accuracy against time"),
        )
        cold, guess = entry_rows(windows, "walkqp", "cold"), entry_rows(windows, "walkqp", "guess")
        if cold is not None or guess is not None:
            doc.figure(
                folder,
                f"{fig}/active_set_changes.png",
                f"Active-set changes per window of the primal active-set solver without (cold) and with guess, {HIGH}, and the reference number of active constraints",
                lambda p: _draw_changes(
                    p, cold, guess, ref, f"{st.name}: active-set changes per window ({HIGH})"
                ),
            )
        else:
            doc.skip("Active-set changes", f"no walkqp cold/guess rows with settings {HIGH}")
    else:
        doc.skip("Solver figures", st.problems.get("windows", "windows.csv unusable"))
    if ref is not None:
        wins, rows = _active_points(ref)
        push = st.push_windows[0] if st.push_windows else None
        panel = F.ActivePanel("active rows of the reference solution", wins, rows, push)
        doc.figure(
            folder,
            f"{fig}/active_constraints.png",
            "Active constraints (row indices) per window of the reference rollout"
            + (f", push before window {push}" if push is not None else ""),
            lambda p: F.fig_active_constraints(
                [panel], p, title=f"{st.name}: active constraints per window"
            ),
        )
    else:
        doc.skip("Active constraints", st.problems.get("reference", "reference.csv unusable"))
    if st.trajectory is not None and st.footsteps is not None:
        robot = st.scenario.get("robot", {}) if isinstance(st.scenario.get("robot"), dict) else {}
        fl, fw, mg = (
            float(robot.get(k, d))
            for k, d in (("foot_length", 0.2172), ("foot_width", 0.138), ("margin", 0.0))
        )
        size_note = "" if robot else " (scenario.toml unusable: HRP-2 default foot size)"
        # free footsteps: the plan the controller was given, drawn as outlines (an optional
        # planned_footsteps.csv, else the first plan of each free step in footsteps.csv)
        planned, _why = (
            read_table(folder / "planned_footsteps.csv", ("index", "side", "x", "y"))
            if (folder / "planned_footsteps.csv").is_file()
            else (first_plans(st.footsteps), "")
        )
        plan_note = ", planned footsteps dotted" if planned is not None else ""
        doc.figure(
            folder,
            f"{fig}/walk_plane.png",
            f"Footsteps ({fl:g} x {fw:g} m{', margin ' + format(mg, 'g') + ' m' if mg else ''}){size_note}{plan_note}, CoM and ZMP in the ground plane",
            lambda p: F.fig_walk_plane(
                st.footsteps, st.trajectory, fl, fw, p, margin=mg, title=st.name, planned=planned
            ),
        )
        events: dict[str, float] = {}
        t0 = float(ref["t"].iloc[0]) if ref is not None else None
        if t0 is not None and t0 > 0:
            events["first recorded window"] = t0
        for w in st.push_windows:
            tw = _window_time(ref, w)
            if tw is not None:
                events[f"push (window {w})"] = tw
        doc.figure(
            folder,
            f"{fig}/walk_time.png",
            "CoM and ZMP x and y against time, support phases shaded",
            lambda p: F.fig_walk_time(st.trajectory, p, events=events, title=st.name),
        )
    else:
        doc.skip(
            "Walk figures",
            "; ".join(
                st.problems.get(t, "") for t in ("trajectory", "footsteps") if t in st.problems
            ),
        )
    return [*doc.written, write_text(folder / "report.md", doc.text())]


def _range(values: pd.Series) -> str:
    v = pd.to_numeric(values, errors="coerce").dropna()
    if not len(v):
        return "-"
    lo, hi = v.min(), v.max()
    return _fmt(lo, "int") if lo == hi else f"{_fmt(lo, 'int')}-{_fmt(hi, 'int')}"


def _draw_changes(
    path: Path,
    cold: pd.DataFrame | None,
    guess: pd.DataFrame | None,
    ref: pd.DataFrame | None,
    title: str,
) -> Path:
    base = cold if cold is not None else guess
    assert base is not None
    w = base["window"].to_numpy(int)

    def on(rows: pd.DataFrame | None) -> np.ndarray | None:
        if rows is None:
            return None
        s = pd.to_numeric(rows.set_index("window")["active_set_changes"], errors="coerce")
        return s.reindex(w).to_numpy(float)

    wa = na = None
    if ref is not None:
        ref = ref[(ref["window"] >= w.min()) & (ref["window"] <= w.max())]  # the benchmarked range
        wa = ref["window"].to_numpy(int)
        na = pd.to_numeric(ref["n_active"], errors="coerce").to_numpy(float)
    return F.fig_active_set_changes(
        w, on(cold), on(guess), na, path, title=title, windows_active=wa
    )
