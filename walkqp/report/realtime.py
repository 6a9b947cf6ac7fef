"""Report, claim and check of the real-time budget study (``results/realtime/``).

:func:`write_realtime_report` turns the study's tables (``rollouts.csv``,
``com_paths.csv``; :mod:`walkqp.studies.realtime`) into ``report.md`` and three
figures; :func:`realtime_claim` is the paper report's row "a primal active-set
method stopped early returns a feasible point"; :func:`verify_realtime` checks a
study folder (CI: ``python -m walkqp.report.realtime DIR``).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import pandas as pd

from walkqp.bench.files import write_text
from walkqp.report.figures.realtime import (
    FEASIBLE_M,
    budget_order,
    fig_com_path,
    fig_fall_rate_budget,
    fig_violation_budget,
)

FIGURES = ("realtime_violation.png", "realtime_falls.png", "realtime_com_path.png")
TABLES = ("rollouts.csv", "com_paths.csv")
#: the columns a study's rollouts.csv must have
REQUIRED_ROLLOUT_COLUMNS = (
    "scenario", "backend", "variant", "budget", "status", "fell", "first_failure",
    "steps_solution", "steps_iterate", "steps_fallback", "budget_ignored",
    "max_zmp_violation_applied_m", "max_zmp_violation_plan_m",
)  # fmt: skip


def _fmt(v: float) -> str:
    if v is None or not math.isfinite(float(v)):
        return "-"
    v = float(v)
    return "0" if v == 0 else f"{v:.2g}"


def _table(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def _entries(df: pd.DataFrame) -> list[tuple[str, str]]:
    return list(dict.fromkeys(zip(df["backend"], df["variant"], strict=True)))


def violation_by_entry(rollouts: pd.DataFrame) -> pd.DataFrame:
    """Per backend/variant: the largest applied and planned ZMP violation over all budgets and scenarios."""
    g = rollouts.groupby(["backend", "variant"], sort=False)
    return pd.DataFrame(
        {
            "max_zmp_violation_applied_m": g["max_zmp_violation_applied_m"].max(),
            "max_zmp_violation_plan_m": g["max_zmp_violation_plan_m"].max(),
            "steps_iterate": g["steps_iterate"].sum(),
            "steps_fallback": g["steps_fallback"].sum(),
            "rollouts": g.size(),
            "falls": g["fell"].apply(lambda s: int(s.astype(str).str.lower().eq("true").sum())),
        }
    ).reset_index()


def realtime_claim(out_dir: str | Path) -> dict[str, Any]:
    """The claim row: walkqp's largest applied ZMP violation over all budgets, next to the others'.

    ``measured`` is the largest ``max_zmp_violation_applied_m`` of the
    ``walkqp`` rollouts of ``out_dir/realtime/rollouts.csv`` (every variant,
    budget and scenario); verdict ``yes`` when it is at most 1e-9 m.  The source
    gives the same figure for every other backend/variant.
    """
    claim = {
        "claim": "A primal active-set method stopped early returns a feasible point "
        "(largest ZMP violation of walkqp's applied controls, all budgets, m)",
        "paper": "feasible iterates (III-C, III-D): 0",
        "measured": math.nan,
        "source": "",
        "verdict": "n/a",
    }
    path = Path(out_dir) / "realtime" / "rollouts.csv"
    if not path.is_file():
        claim["source"] = "not computed: no realtime/rollouts.csv (run make realtime)"
        return claim
    ro = pd.read_csv(path)
    v = violation_by_entry(ro)
    mine = v[v["backend"] == "walkqp"]
    if not len(mine):
        claim["source"] = "not computed: realtime/rollouts.csv has no walkqp rollout"
        return claim
    worst = float(mine["max_zmp_violation_applied_m"].max())
    others = v[v["backend"] != "walkqp"]
    budgets = ", ".join(budget_order(ro["budget"]))
    claim["measured"] = worst
    claim["source"] = (
        f"realtime/rollouts.csv: max of max_zmp_violation_applied_m over {int(mine['rollouts'].sum())} "
        f"walkqp rollouts (budgets {budgets}); others: "
        + ", ".join(
            f"{r.backend}/{r.variant} {_fmt(r.max_zmp_violation_applied_m)}"
            for r in others.itertuples()
        )
    )
    claim["verdict"] = "yes" if worst <= FEASIBLE_M else "no"
    return claim


def write_realtime_report(folder: str | Path, meta: dict[str, Any] | None = None) -> list[Path]:
    """``report.md`` and the figures of a study folder, from its tables."""
    folder = Path(folder)
    ro = pd.read_csv(folder / "rollouts.csv")
    com = pd.read_csv(folder / "com_paths.csv") if (folder / "com_paths.csv").is_file() else None
    meta = dict(meta or {})
    if meta:
        write_text(folder / "study.json", json.dumps(meta, indent=2) + "\n")
    elif (folder / "study.json").is_file():
        meta = json.loads((folder / "study.json").read_text())
    paths = [
        fig_violation_budget(ro, folder / FIGURES[0]),
        fig_fall_rate_budget(ro, folder / FIGURES[1]),
        fig_com_path(com if com is not None else pd.DataFrame(), folder / FIGURES[2]),
    ]
    order = budget_order(ro["budget"])
    scen = list(dict.fromkeys(ro["scenario"]))
    fell = ro["status"].astype(str) != "complete"
    ro = ro.assign(_fell=fell)
    lines = [
        "# Real-time budgets in closed loop",
        "",
        "Each backend drives its own closed loop with at most K iterations per control period "
        "(its native iteration option). When the budget ends the controller applies the solution, "
        "the backend's last iterate, or, when the backend hands back nothing, the previous plan "
        "shifted by one sample (fallback), and carries it on to the next window. "
        f"Scenarios: {', '.join(scen)}; budgets: {', '.join(order)} (`none` = unlimited).",
        "",
    ]
    if meta:
        lines += [
            f"Run: {meta.get('windows')} recorded windows per rollout after the settling windows, "
            f"solver set `{meta.get('solvers')}`, {meta.get('jobs')} processes, "
            f"{meta.get('elapsed_s')} s wall"
            + (f", {meta['cpu_s']} s CPU" if "cpu_s" in meta else "")
            + (" (quick)." if meta.get("quick") else "."),
            "",
        ]
    claim = realtime_claim(folder.parent) if folder.name == "realtime" else None
    v = violation_by_entry(ro)
    lines += [
        "## Does a solver stopped early hand the controller a feasible control?",
        "",
        "Largest ZMP violation of the applied first sample and of the whole planned preview, "
        "over every budget and scenario (m; rows have unit normals). Steps: how many controls "
        "were the backend's iterate, how many the fallback.",
        "",
        _table(
            [
                "backend/variant",
                "applied (m)",
                "plan (m)",
                "iterate steps",
                "fallback steps",
                "falls / rollouts",
            ],  # fmt: skip
            [
                [
                    f"{r.backend}/{r.variant}",
                    _fmt(r.max_zmp_violation_applied_m),
                    _fmt(r.max_zmp_violation_plan_m),
                    str(int(r.steps_iterate)),
                    str(int(r.steps_fallback)),
                    f"{int(r.falls)} / {int(r.rollouts)}",
                ]  # fmt: skip
                for r in v.itertuples()
            ],
        ),
        "",
    ]
    if claim is not None and claim["verdict"] != "n/a":
        lines += [f"Claim (paper III-C/III-D): walkqp's largest applied violation "
                  f"{_fmt(claim['measured'])} m -> **{claim['verdict']}** (threshold 1e-9 m).", ""]  # fmt: skip
    lines += ["## Falls", "", "Per budget: the scenarios in which the rollout ended early, "
              "with the first failing window (`s` = during the settling windows).", ""]  # fmt: skip
    rows = []
    for b, var in _entries(ro):
        g = ro[(ro["backend"] == b) & (ro["variant"] == var)]
        cells = [f"{b}/{var}"]
        for bud in order:
            gb = g[g["budget"] == bud]
            if not len(gb):
                cells.append("-")
                continue
            bad = gb[gb["_fell"]]
            where = ", ".join(
                f"{r.scenario}@{'s' if not math.isfinite(float(r.first_failure)) else int(r.first_failure)}"
                for r in bad.itertuples()
            )
            cells.append(f"{len(bad)}/{len(gb)}" + (f" ({where})" if where else ""))
        rows.append(cells)
    lines += [_table(["backend/variant", *order], rows), ""]
    ign = ro[ro["budget_ignored"] > 0]
    lines += ["## Budgets not honoured", "",
              "Rollouts with steps whose reported iteration count exceeds the budget "
              "(`budget_ignored` rows in windows.csv): the budget was not met, whatever the "
              "backend's option says.", ""]  # fmt: skip
    if len(ign):
        agg = ign.groupby(["backend", "variant", "budget_enforced"], sort=False)
        lines += [
            _table(
                ["backend/variant", "enforced", "budgets", "steps over budget"],
                [
                    [
                        f"{b}/{var}",
                        enf,
                        ", ".join(budget_order(g["budget"])),
                        str(int(g["budget_ignored"].sum())),
                    ]  # fmt: skip
                    for (b, var, enf), g in agg
                ],
            ),
            "",
        ]
    else:
        lines += ["None.", ""]
    steps_path = folder / "windows.csv"
    if steps_path.is_file():
        st = pd.read_csv(steps_path, usecols=["backend", "variant", "budget", "iterations"])
        blind = [
            f"{b}/{var}"
            for (b, var), g in st.groupby(["backend", "variant"], sort=False)
            if g["iterations"].isna().all()
        ]
        if blind:
            lines += [
                "Not checkable (no iteration count reported, so an ignored budget cannot be "
                f"seen): {', '.join(blind)}.",
                "",
            ]
    guess = ro[(ro["backend"] == "walkqp") & (ro["variant"] == "guess")]
    if len(guess):
        lines += ["## walkqp/guess: the cost of stopping early", "",
                  "Largest relative objective gap (f - f*) / max(1, |f*|) of the applied plan and "
                  "largest CoM deviation from the exact reference rollout (m).", ""]  # fmt: skip
        rows = []
        for sc in scen:
            g = guess[guess["scenario"] == sc]
            for bud in order:
                r = g[g["budget"] == bud]
                if len(r):
                    r0 = r.iloc[0]
                    rows.append([sc, bud, str(r0["status"]), _fmt(r0["max_objective_gap_applied"]),
                                 _fmt(r0["max_com_deviation_m"]), str(int(r0["steps_iterate"]))])  # fmt: skip
        lines += [_table(["scenario", "budget", "status", "objective gap", "CoM deviation (m)",
                          "iterate steps"], rows), ""]  # fmt: skip
    lines += ["## Figures", ""] + [f"![{p.stem}]({p.name})" for p in paths] + [""]
    paths.append(write_text(folder / "report.md", "\n".join(lines)))
    return paths


def verify_realtime(folder: str | Path) -> list[str]:
    """Problems of a study folder (empty when its tables, report and figures are sound).

    Checks: the tables exist and parse; rollouts.csv has the required columns,
    at least one rollout per scenario, every backend/variant under every
    budget, violations that are finite and non-negative where a step was
    applied; the PNG figures exist and are PNG files; report.md names every
    figure.
    """
    folder = Path(folder)
    problems: list[str] = []
    for t in (*TABLES, "report.md"):
        if not (folder / t).is_file():
            problems.append(f"{t} missing")
    if problems:
        return problems
    ro = pd.read_csv(folder / "rollouts.csv")
    miss = [c for c in REQUIRED_ROLLOUT_COLUMNS if c not in ro.columns]
    if miss:
        return [f"rollouts.csv lacks columns {', '.join(miss)}"]
    if not len(ro):
        return ["rollouts.csv has no rows"]
    budgets = set(ro["budget"])
    for (b, v), g in ro.groupby(["backend", "variant"]):
        for sc, gs in g.groupby("scenario"):
            lack = budgets - set(gs["budget"])
            if lack:
                problems.append(f"{b}/{v} on {sc} lacks budgets {sorted(lack)}")
    applied = ro["steps_solution"] + ro["steps_iterate"] + ro["steps_fallback"]
    viol = ro.loc[applied > 0, "max_zmp_violation_applied_m"].astype(float)
    if not (viol.notna().all() and (viol >= 0).all()):
        problems.append("max_zmp_violation_applied_m is missing or negative on rollouts with steps")
    report = (folder / "report.md").read_text()
    for f in FIGURES:
        p = folder / f
        if not p.is_file() or p.read_bytes()[:8] != b"\x89PNG\r\n\x1a\n":
            problems.append(f"{f} missing or not a PNG")
        elif f not in report:
            problems.append(f"report.md does not show {f}")
    return problems


def main(argv: list[str] | None = None) -> int:
    """``python -m walkqp.report.realtime DIR``: exit 1 and list the problems, if any."""
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 1:
        print("usage: python -m walkqp.report.realtime DIR", file=sys.stderr)
        return 2
    problems = verify_realtime(args[0])
    for p in problems:
        print(f"realtime check: {p}", file=sys.stderr)
    if not problems:
        print(f"realtime check: {args[0]} ok")
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
