"""The paper report: ``paper/report.md`` and Figs. 1-4 of Dimitrov et al. (ICRA 2008).

Fig. 1 is the only figure that runs the core: two short reference rollouts
(nominal, perturbed) up to the paper's window 132.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from walkqp.bench.files import write_text
from walkqp.report import figures as F
from walkqp.report.claims import _mode, claims
from walkqp.report.markdown import _Doc, _fmt, header_lines, md_table
from walkqp.report.scenario import _active_points, _draw_changes
from walkqp.report.tables import (
    HIGH,
    PAPER_DIR,
    PAPER_WINDOW,
    ScenarioTables,
    bool_column,
    entry_rows,
    load_tables,
    read_scenario_toml,
)

# ====================================================================== paper report


def _scenario_source(out_dir: Path, name: str) -> tuple[dict[str, Any] | None, str]:
    run_copy = out_dir / name / "scenario.toml"
    data = read_scenario_toml(run_copy) if run_copy.is_file() else {}
    if data:
        return data, f"`{name}/scenario.toml` of this run"
    from walkqp.mpc.scenario import SCENARIO_DIR

    data = read_scenario_toml(SCENARIO_DIR / f"{name}.toml")
    return (data or None), f"the built-in `{name}` scenario (not in this run)"


def preview_window_data(nominal, perturbed, window: int = PAPER_WINDOW) -> F.PreviewWindow:
    """Fig. 1's data from two reference rollouts (:class:`walkqp.mpc.closedloop.Rollout`).

    The polygons, the ZMP profile, the active rows and the guess are those of
    ``window`` of ``nominal``; the guess G is formed from window ``window - 1``
    (Section III-C) and the feasible initial point from G (III-D).  The
    triangles are the predicted ZMP of the same window of ``perturbed``
    (``None`` if not given).
    """
    from walkqp.solver.hotstart import feasible_point, geometry_table, guess_active_set

    rec = nominal.windows[window]
    qp = rec.qp
    lay = qp.layout
    N = lay.n_samples
    phases = nominal.timeline.phases

    def zmp(q, U: np.ndarray) -> np.ndarray:
        pred = q.precomputed.pred
        n = q.layout.n_samples
        return np.column_stack(
            [
                pred.Pzs @ q.state[:, 0] + pred.Pzu @ U[:n],
                pred.Pzs @ q.state[:, 1] + pred.Pzu @ U[n:],
            ]
        )

    def segment(r: int) -> np.ndarray:
        poly = phases[int(lay.row_polygon[r])].polygon
        e = int(lay.row_edge[r])
        return np.vstack([poly.vertices[e], poly.vertices[(e + 1) % poly.n_edges]])

    def unique_segments(
        rows: Iterable[int],
    ) -> tuple[list[np.ndarray], list[str], list[np.ndarray]]:
        seen: dict[tuple, np.ndarray] = {}
        names: dict[tuple, list[int]] = {}
        normals: dict[tuple, np.ndarray] = {}
        for r in rows:
            s = segment(int(r))
            key = tuple(np.round(s, 9).ravel())
            seen.setdefault(key, s)
            names.setdefault(key, []).append(int(r))
            normals.setdefault(
                key, phases[int(lay.row_polygon[r])].polygon.normals[int(lay.row_edge[r])]
            )
        labels = [", ".join(map(str, v)) for v in names.values()]
        return list(seen.values()), labels, list(normals.values())

    polygons = [
        (phases[int(p)].polygon.vertices, phases[int(p)].kind)
        for p in dict.fromkeys(lay.sample_polygon.tolist())
    ]
    geo = geometry_table(nominal.timeline)
    prev = nominal.windows[window - 1] if window > 0 else None
    guess = (
        guess_active_set(prev.qp, prev.active, qp, geo) if prev is not None else np.zeros(0, int)
    )
    x0, kept = feasible_point(qp, guess, geo)
    zf = zmp(qp, x0)
    on_guess = np.unique(lay.row_sample[kept]) if len(kept) else np.zeros(0, int)
    rest = np.setdiff1d(np.arange(N), on_guess)
    others = np.unique(np.round(zf[rest], 9), axis=0) if rest.size else np.zeros((0, 2))
    pushed = None
    n_pushed = None
    if (
        perturbed is not None
        and len(perturbed.windows) > window
        and perturbed.windows[window].x is not None
    ):
        pw = perturbed.windows[window]
        pushed = zmp(pw.qp, pw.x)
        n_pushed = None if pw.active is None else len(pw.active)
    active_edges, active_labels, active_normals = unique_segments(
        rec.active if rec.active is not None else []
    )
    return F.PreviewWindow(
        polygons=polygons,
        zmp=zmp(qp, rec.x),
        zmp_pushed=pushed,
        active_edges=active_edges,
        active_labels=active_labels,
        active_normals=active_normals,
        guessed_edges=unique_segments(kept)[0],
        feasible_points=zf[on_guess],
        other_points=others,
        window=window,
        n_active=None if rec.active is None else len(rec.active),
        n_active_pushed=n_pushed,
        n_rows=qp.n_ineq,
    )


def _fig1(out_dir: Path, doc: _Doc, base: Path) -> None:
    from walkqp.mpc.closedloop import rollout
    from walkqp.mpc.scenario import parse_scenario

    srcs = {}
    scs = {}
    for name in ("nominal", "perturbed"):
        data, src = _scenario_source(out_dir, name)
        if data is None:
            srcs[name] = src
            continue
        pushes = data.get("pushes", [])
        srcs[name] = src
        scs[name] = data, pushes
    if "nominal" not in scs:
        doc.skip("Fig. 1", "no nominal scenario definition is available")
        return
    pushes = scs.get("perturbed", ({}, []))[1]
    window = (
        int(pushes[0]["window"])
        if pushes and isinstance(pushes[0], dict) and "window" in pushes[0]
        else PAPER_WINDOW
    )
    ros = {}
    try:
        for name, (data, _p) in scs.items():
            d = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
            run = d.setdefault("run", {})
            run["windows"] = max(int(run.get("windows", 0) or 0), window + 1)
            sc = parse_scenario(d, srcs[name])
            ros[name] = rollout(sc.replace_run(windows=window + 1))
    except Exception as exc:  # noqa: BLE001
        doc.skip("Fig. 1", f"the reference rollouts failed ({type(exc).__name__}: {exc})")
        return
    nom = ros["nominal"]
    if len(nom.windows) <= window or nom.windows[window].x is None:
        doc.skip(
            "Fig. 1",
            f"the nominal rollout ended before window {window} ({nom.status}: {nom.message})",
        )
        return
    per = ros.get("perturbed")
    try:
        data = preview_window_data(nom, per, window)
    except Exception as exc:  # noqa: BLE001
        doc.skip("Fig. 1", f"its data could not be computed ({type(exc).__name__}: {exc})")
        return
    rec = nom.windows[window]
    g_prev = nom.windows[window - 1]
    from walkqp.solver.hotstart import geometry_table, guess_active_set

    guess = guess_active_set(g_prev.qp, g_prev.active, rec.qp, geometry_table(nom.timeline))
    act = [] if rec.active is None else rec.active.tolist()
    pact = (
        []
        if per is None or per.windows[window].active is None
        else per.windows[window].active.tolist()
    )
    cap = (
        f"Fig. 1 - window {window}: {rec.qp.n_ineq} inequality rows, {rec.qp.n_vars} variables; "
        f"active rows without push {act} (m^a = {len(act)}), with push {pact} (m^a = {len(pact)}); "
        f"guess G from window {window - 1}: {guess.tolist()}"
    )
    doc.figure(base, "fig1_preview_window.png", cap, lambda p: F.fig_preview_window(data, p))
    doc.add(
        f"Fig. 1 is recomputed with the core (two reference rollouts with quadprog up to window {window}) from "
        + " and ".join(srcs[n] for n in ("nominal", "perturbed") if n in srcs)
        + ".",
        "",
    )
    if per is None:
        doc.add("*The perturbed scenario is unavailable: Fig. 1 has no triangles.*", "")


def _paper_report(
    out_dir: Path, env: dict[str, Any], env_problem: str, rollouts: bool
) -> list[Path]:
    base = out_dir / PAPER_DIR
    doc = _Doc()
    doc.add(
        "# The paper's claims and figures",
        "",
        "Dimitrov, Wieber, Ferreau, Diehl, *On the implementation of model predictive control for on-line walking "
        "pattern generation*, ICRA 2008, against this run.",
        "",
        "[index](../README.md)",
        "",
    )
    doc.add("## Run", "", *header_lines(env, env_problem))
    doc.add("## Claims", "")
    try:
        cl = claims(out_dir)
        body = [
            [r.claim, r.paper, _fmt(r.measured), r.verdict, r.spread or "", r.source]
            for r in cl.itertuples(index=False)
        ]
        doc.add(
            md_table(
                ["claim", "paper", "this run", "agrees", "spread", "computed from"], body, "llrcll"
            ),
            "",
        )
        nc = int((cl["verdict"] == "n/a").sum())
        if nc:
            doc.add(f"{nc} claim(s) could not be computed from this run (see *computed from*).", "")
    except Exception as exc:  # noqa: BLE001
        doc.skip("Claims table", f"it could not be computed ({type(exc).__name__}: {exc})")
    tabs = {n: load_tables(out_dir, n) for n in ("nominal", "perturbed", "variable")}
    nom, per, var = tabs["nominal"], tabs["perturbed"], tabs["variable"]

    def why(st: ScenarioTables, table: str) -> str:
        return (
            f"scenario {st.name} is not in this run"
            if not st.folder.is_dir()
            else f"{st.name}/{st.problems.get(table, table)}"
        )

    doc.add("## Figures", "")
    # Fig. 1
    if rollouts:
        _fig1(out_dir, doc, base)
    else:
        doc.skip(
            "Fig. 1",
            "the reference rollouts were not requested (write_report(..., rollouts=False))",
        )
    # Fig. 2
    panels = []
    for st, label in ((nom, "nominal (no push)"), (per, "perturbed")):
        if st.reference is not None:
            w, r = _active_points(st.reference)
            push = st.push_windows[0] if st.push_windows else None
            panels.append(
                F.ActivePanel(f"{label}: active rows of the reference solution", w, r, push)
            )
    missing2 = [why(st, "reference") for st in (nom, per) if st.reference is None]
    if panels:
        doc.figure(
            base,
            "fig2_active_constraints.png",
            "Fig. 2 - indices of the active constraints per window (reference.csv), push window marked",
            lambda p: F.fig_active_constraints(panels, p),
        )
    if missing2:
        doc.add(
            f"*Fig. 2: {'panel(s) missing' if panels else 'skipped'}, {'; '.join(missing2)}.*", ""
        )
    # Fig. 3
    entries3 = (("walkqp", "guess"), ("quadprog", "cold"), ("daqp", "cold"))
    panels3: dict[str, tuple[F.TimeCurve | None, F.TimeCurve | None]] = {}
    notes3 = []
    for b, v in entries3:
        curves = []
        for st, lab in ((nom, "constant sampling"), (var, "variable sampling")):
            rows = entry_rows(st.windows, b, v)
            if rows is None:
                curves.append(None)
                notes3.append(
                    why(st, "windows")
                    if st.windows is None
                    else f"no {b}/{v}/{HIGH} rows in {st.name}/windows.csv"
                )
                continue
            ok = rows[bool_column(rows["success"])]
            nv = _mode(st.reference["n_vars"])[0] if st.reference is not None else math.nan
            size = "" if math.isnan(nv) else f", {nv:.0f} variables"
            curves.append(
                F.TimeCurve(
                    f"{lab} ({st.name}{size})",
                    ok["window"].to_numpy(int),
                    ok["time_median_s"].to_numpy(float),
                )
            )
        if any(c is not None for c in curves):
            panels3[f"{b}/{v} ({HIGH})"] = (curves[0], curves[1])
    if panels3:
        doc.figure(
            base,
            "fig3_time_constant_variable.png",
            f"Fig. 3 - QP time per window, constant (red) against variable (blue) sampling, successful windows, settings {HIGH}",
            lambda p: F.fig_time_constant_variable(panels3, p),
        )
    if notes3:
        doc.add(
            f"*Fig. 3: {'curves missing' if panels3 else 'skipped'}: {'; '.join(dict.fromkeys(notes3))}.*",
            "",
        )
    # Fig. 4
    cold, guess = (
        entry_rows(nom.windows, "walkqp", "cold"),
        entry_rows(nom.windows, "walkqp", "guess"),
    )
    if cold is not None or guess is not None:
        doc.figure(
            base,
            "fig4_active_set_changes.png",
            f"Fig. 4 - active-set changes per window without guess (walkqp cold), with guess (walkqp guess), {HIGH}, and the number of active constraints (nominal/reference.csv)",
            lambda p: _draw_changes(
                p, cold, guess, nom.reference, "Fig. 4 - active-set changes to convergence, nominal"
            ),
        )
        if cold is None or guess is None:
            doc.add(
                f"*Fig. 4: the walkqp/{'cold' if cold is None else 'guess'} curve is missing.*", ""
            )
    else:
        doc.skip(
            "Fig. 4",
            why(nom, "windows")
            if nom.windows is None
            else f"no walkqp cold/guess {HIGH} rows in nominal/windows.csv",
        )
    return [*doc.written, write_text(base / "report.md", doc.text())]
