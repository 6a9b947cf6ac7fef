"""The report of a results folder: figures, one ``report.md`` per scenario, the paper's claims.

:func:`write_report` reads the tables the runner wrote into ``out_dir``::

    out_dir/environment.json
    out_dir/<scenario>/{windows,summary,reference,trajectory,footsteps}.csv, scenario.toml

and writes

- ``out_dir/<scenario>/report.md`` and ``out_dir/<scenario>/figures/*.png``;
- ``out_dir/paper/report.md`` (the paper's claims next to this run's numbers,
  :func:`claims`) and ``out_dir/paper/fig{1,2,3,4}_*.png``;
- ``out_dir/README.md``, the index.

Every file is written atomically.  Nothing here raises on a partial run (a
quick run with only some scenarios, a table missing, a backend absent): what
cannot be computed is skipped and the report says so.  Fig. 1 is the only
figure that runs the core: two short reference rollouts (nominal, perturbed)
up to the paper's window 132.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from walkqp import figures as F
from walkqp.backends import QPSOLVERS_BACKENDS
from walkqp.closedloop import TRAJECTORY_COLUMNS
from walkqp.files import write_text

#: the paper's scenarios and their roles
BUILTIN = ("nominal", "perturbed", "variable", "variable-perturbed", "fast")
#: the preview window of the paper's Fig. 1 and of the push in Fig. 2
PAPER_WINDOW = 132
HIGH = "high_accuracy"
DEFAULT = "default"
PAPER_DIR = "paper"
FIGURE_DIR = "figures"
TABLES = ("windows", "summary", "reference", "trajectory", "footsteps")

WINDOWS_COLUMNS = (
    "scenario", "window", "backend", "variant", "settings", "status", "found", "success",
    "time_median_s", "time_min_s", "wall_s", "build_s", "iterations", "active_set_changes",
    "n_active", "objective", "objective_error", "primal_residual", "dual_residual",
    "duality_gap", "zmp_violation_m", "mode", "repeats", "reason",
)  # fmt: skip
SUMMARY_COLUMNS = (
    "backend", "variant", "settings", "n_windows", "success_rate", "time_median_s",
    "time_p95_s", "time_max_s", "time_shgeom_s", "iterations_mean", "iterations_max",
    "objective_error_max",
)  # fmt: skip
REFERENCE_COLUMNS = (
    "window", "t", "n_vars", "n_ineq", "n_eq", "rows_per_sample", "intervals_ms",
    "sampling_id", "support", "status", "n_active", "active",
)  # fmt: skip
FOOTSTEPS_COLUMNS = ("index", "side", "x", "y", "t_start", "t_end")
EXPECTED_COLUMNS: dict[str, tuple[str, ...]] = {
    "windows": WINDOWS_COLUMNS,
    "summary": SUMMARY_COLUMNS,
    "reference": REFERENCE_COLUMNS,
    "trajectory": TRAJECTORY_COLUMNS,
    "footsteps": FOOTSTEPS_COLUMNS,
}

TIMING_NOTE = (
    "Times were measured on a shared {cores}-core machine: they are only comparable as ratios "
    "within one run (same machine, same moment), not across runs nor with the paper's 2008 C++ timings. "
    "The variants and settings of one backend went through the windows together, so they were timed "
    "side by side window by window; different backends ran one after another."
)


# ====================================================================== loading


def bool_column(values: Iterable[Any]) -> np.ndarray:
    """A CSV column of booleans (True/False, 1/0, yes/no, empty) as a bool array."""
    out = []
    for v in values:
        if isinstance(v, bool | np.bool_):
            out.append(bool(v))
        elif isinstance(v, int | float | np.integer | np.floating):
            out.append(bool(v) and not (isinstance(v, float) and math.isnan(v)))
        else:
            out.append(str(v).strip().lower() in {"true", "1", "yes", "y", "t"})
    return np.asarray(out, dtype=bool)


def int_list(text: Any) -> list[int]:
    """A space-separated integer list from a CSV cell (``""``/NaN -> ``[]``)."""
    if text is None or (isinstance(text, float) and math.isnan(text)):
        return []
    if isinstance(text, int | np.integer):
        return [int(text)]
    if isinstance(text, float):
        return [int(text)]
    return [int(float(t)) for t in str(text).split()]


def read_table(path: Path, columns: Sequence[str] = ()) -> tuple[pd.DataFrame | None, str]:
    """Read a CSV; ``(None, why)`` when it is missing, unreadable, empty or lacks ``columns``."""
    if not path.is_file():
        return None, f"{path.name} is missing"
    try:
        df = pd.read_csv(path)
    except Exception as exc:  # noqa: BLE001 - any parse error is reported, not raised
        return None, f"{path.name} cannot be parsed ({type(exc).__name__}: {exc})"
    missing = [c for c in columns if c not in df.columns]
    if missing:
        return None, f"{path.name} lacks column(s) {', '.join(missing)}"
    if len(df) == 0:
        return None, f"{path.name} has no rows"
    return df, ""


def read_environment(out_dir: Path) -> tuple[dict[str, Any], str]:
    """``environment.json`` as a dict (``({}, why)`` when missing or malformed)."""
    path = Path(out_dir) / "environment.json"
    if not path.is_file():
        return {}, "environment.json is missing"
    try:
        env = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        return {}, f"environment.json cannot be parsed ({exc})"
    if not isinstance(env, dict):
        return {}, "environment.json is not a JSON object"
    return env, ""


def read_scenario_toml(path: Path) -> dict[str, Any]:
    """The scenario file of a results folder as a dict ({} when missing or malformed)."""
    try:
        return tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
        return {}


def discover_scenarios(out_dir: Path) -> list[str]:
    """Scenario folders of a results folder: sub-folders holding a table or a scenario file.

    Built-in scenarios come first in the paper's order, then the others sorted.
    """
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        return []
    names = []
    for d in sorted(out_dir.iterdir()):
        if not d.is_dir() or d.name == PAPER_DIR or d.name.startswith((".", "_")):
            continue
        if any((d / f"{t}.csv").is_file() for t in TABLES) or (d / "scenario.toml").is_file():
            names.append(d.name)
    return sorted(names, key=lambda n: (BUILTIN.index(n) if n in BUILTIN else len(BUILTIN), n))


@dataclass
class ScenarioTables:
    """The tables of one scenario folder; a table is None when unusable (see ``problems``)."""

    name: str
    folder: Path
    windows: pd.DataFrame | None = None
    summary: pd.DataFrame | None = None
    reference: pd.DataFrame | None = None
    trajectory: pd.DataFrame | None = None
    footsteps: pd.DataFrame | None = None
    scenario: dict[str, Any] = field(default_factory=dict)
    problems: dict[str, str] = field(default_factory=dict)

    @property
    def push_windows(self) -> list[int]:
        pushes = self.scenario.get("pushes", [])
        return [int(p["window"]) for p in pushes if isinstance(p, dict) and "window" in p]


def load_tables(out_dir: Path, name: str) -> ScenarioTables:
    """Read every table of ``out_dir/name``; problems are recorded, never raised."""
    folder = Path(out_dir) / name
    st = ScenarioTables(name, folder)
    for table in TABLES:
        df, why = read_table(folder / f"{table}.csv", EXPECTED_COLUMNS[table])
        if df is not None and table == "windows":
            df = df.copy()
            df["success"] = bool_column(df["success"])
        setattr(st, table, df)
        if why:
            st.problems[table] = why
    st.scenario = read_scenario_toml(folder / "scenario.toml")
    if not st.scenario:
        st.problems["scenario"] = "scenario.toml is missing or malformed"
    return st


def entry_rows(
    windows: pd.DataFrame | None, backend: str, variant: str, settings: str = HIGH
) -> pd.DataFrame | None:
    """Rows of one (backend, variant, settings) entry sorted by window; None when absent."""
    if windows is None:
        return None
    sel = windows[
        (windows["backend"] == backend)
        & (windows["variant"] == variant)
        & (windows["settings"] == settings)
    ]
    return sel.sort_values("window") if len(sel) else None


def median_success_time(rows: pd.DataFrame) -> float:
    """Median over the successful windows of ``time_median_s`` (NaN if none)."""
    ok = rows[bool_column(rows["success"])]
    t = pd.to_numeric(ok["time_median_s"], errors="coerce").dropna()
    return float(t.median()) if len(t) else math.nan


# ====================================================================== claims


@dataclass
class _Claim:
    claim: str
    paper: str
    measured: float = math.nan
    source: str = ""
    verdict: str = "n/a"


def _check(c: _Claim, ok: Callable[[float], bool]) -> None:
    if not math.isnan(c.measured):
        c.verdict = "yes" if ok(c.measured) else "no"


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
    rows += _speed_targets(nom)

    return pd.DataFrame(
        [vars(r) for r in rows], columns=["claim", "paper", "measured", "source", "verdict"]
    )


def _speed_targets(nom: ScenarioTables) -> list[_Claim]:
    """The project's speed targets for the home-grown solver (not the paper's), on nominal.

    Ratios of median per-window times of successful windows, high_accuracy,
    measured side by side in this run: guess against the fastest qpsolvers
    entry (target <= 1/5), against the fastest native dense solver given its
    factorization (quadprog hot, pyqpmad hot; target < 1), guess/oracle
    (target <= 1.5) and oracle against the bare equality-constrained solve on
    the true active set (walkqp floor; target <= 2).
    """
    out: list[_Claim] = []
    w = nom.windows

    def med(backend: str, variant: str) -> float:
        r = entry_rows(w, backend, variant)
        return median_success_time(r) if r is not None else math.nan

    def paired(a: str, b: str) -> float:
        """Median over the windows both solved of time(a) / time(b), ``"backend/variant"`` names."""
        ra, rb = (entry_rows(w, *e.split("/")) if e else None for e in (a, b))
        if ra is None or rb is None:
            return math.nan
        j = ra[bool_column(ra["success"])].merge(
            rb[bool_column(rb["success"])], on="window", suffixes=("_a", "_b")
        )
        r = pd.to_numeric(j["time_median_s_a"], errors="coerce") / pd.to_numeric(
            j["time_median_s_b"], errors="coerce"
        )
        r = r[np.isfinite(r)]
        return float(r.median()) if len(r) else math.nan

    g, o, f = med("walkqp", "guess"), med("walkqp", "oracle"), med("walkqp", "floor")
    best_qps = (math.nan, "")
    best_native = (math.nan, "")
    if w is not None:
        for (b, v), _ in w[w["settings"] == HIGH].groupby(["backend", "variant"]):
            t = med(b, v)
            if (
                b in QPSOLVERS_BACKENDS
                and v in ("cold", "warm")
                and t == t
                and not t >= best_qps[0]
            ):
                best_qps = (t, f"{b}/{v}")
            if (
                (b, v) in (("quadprog", "hot"), ("pyqpmad", "hot"))
                and t == t
                and not t >= best_native[0]
            ):
                best_native = (t, f"{b}/{v}")
    specs = [
        (
            "Median time walkqp guess / fastest qpsolvers entry (nominal)",
            "<= 0.2 (project target)",
            g,
            best_qps[0],
            f"walkqp/guess / {best_qps[1]}",
            lambda m: m <= 0.2,
        ),
        (
            "Median time walkqp guess / fastest factorized native dense solver (nominal)",
            "< 1 (project target)",
            g,
            best_native[0],
            f"walkqp/guess / {best_native[1]}",
            lambda m: m < 1.0,
        ),
        (
            "Median time walkqp guess / oracle (nominal)",
            "<= 1.5 (project target)",
            g,
            o,
            "walkqp/guess / walkqp/oracle",
            lambda m: m <= 1.5,
        ),
        (
            "Median time walkqp oracle / bare equality solve on the true active set (nominal)",
            "<= 2 (project target)",
            o,
            f,
            "walkqp/oracle / walkqp/floor",
            lambda m: m <= 2.0,
        ),
    ]
    for name, target, a, b, what, ok in specs:
        c = _Claim(name, target)
        if a == a and b == b and b > 0:
            c.measured = a / b
            pr = paired(*what.split(" / "))
            c.source = (
                f"nominal/windows.csv, {HIGH}: median time_median_s of successful windows, {what} "
                f"({a * 1e3:.3g} ms / {b * 1e3:.3g} ms); median of the per-window ratios {pr:.3g}"
            )
        else:
            c.source = f"not computed: {what} missing in nominal/windows.csv"
        _check(c, ok)
        out.append(c)
    return out


# ====================================================================== tables


def _fmt(v: Any, kind: str = "g") -> str:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "inf"
    if kind == "ms":
        return f"{x * 1e3:.3g}"
    if kind == "pct":
        return f"{100 * x:.1f} %"
    if kind == "e":
        return f"{x:.1e}"
    if kind == "ratio":
        return f"{x:.2f}"
    if kind == "int":
        return f"{x:.0f}"
    if kind == "1":
        return f"{x:.1f}"
    return f"{x:.4g}"


def md_table(header: Sequence[str], rows: Iterable[Sequence[Any]], align: str | None = None) -> str:
    """A GitHub markdown table; ``align`` is one character per column (l, r, c)."""
    header = list(header)
    align = align or "l" + "r" * (len(header) - 1)
    rule = {"l": ":---", "r": "---:", "c": ":---:"}

    def cell(x: Any) -> str:
        return str(x).replace("|", "\\|").replace("\n", " ")

    lines = [
        "| " + " | ".join(cell(h) for h in header) + " |",
        "| " + " | ".join(rule[a] for a in align) + " |",
    ]
    lines += ["| " + " | ".join(cell(x) for x in r) + " |" for r in rows]
    return "\n".join(lines)


def summarize_windows(windows: pd.DataFrame) -> pd.DataFrame:
    """A summary table (SUMMARY_COLUMNS) computed from windows.csv, when summary.csv is unusable."""
    out = []
    for (b, v, s), g in windows.groupby(["backend", "variant", "settings"], sort=False):
        t = pd.to_numeric(g["time_median_s"], errors="coerce")
        ok = bool_column(g["success"])
        tt = t[ok].dropna()
        it = pd.to_numeric(g["iterations"], errors="coerce")
        out.append({
            "backend": b, "variant": v, "settings": s, "n_windows": len(g), "success_rate": float(ok.mean()),
            "time_median_s": tt.median() if len(tt) else math.nan,
            "time_p95_s": tt.quantile(0.95) if len(tt) else math.nan,
            "time_max_s": tt.max() if len(tt) else math.nan,
            "time_shgeom_s": shifted_geometric_mean(tt.to_numpy()),
            "iterations_mean": it.mean(), "iterations_max": it.max(),
            "objective_error_max": pd.to_numeric(g["objective_error"], errors="coerce").max(),
        })  # fmt: skip
    return pd.DataFrame(out, columns=list(SUMMARY_COLUMNS))


def shifted_geometric_mean(t: np.ndarray, shift: float = 1e-5) -> float:
    """exp(mean(log(t + shift))) - shift (NaN for no values)."""
    t = np.asarray(t, dtype=float)
    t = t[np.isfinite(t)]
    return float(np.exp(np.mean(np.log(t + shift))) - shift) if t.size else math.nan


def settings_order(values: Iterable[str]) -> list[str]:
    """high_accuracy first, then default, then the others sorted."""
    vals = list(dict.fromkeys(str(v) for v in values))
    rank = {HIGH: 0, DEFAULT: 1}
    return sorted(vals, key=lambda s: (rank.get(s, 2), s))


def ranked_summary(summary: pd.DataFrame, settings: str) -> tuple[pd.DataFrame, str]:
    """One settings profile of the summary, sorted by median time, with ``ratio`` to the fastest.

    The reference is the fastest entry that solved every window; if none did,
    the fastest with the highest success rate.  The ``oracle`` variant (started
    from the reference active set, a lower bound rather than a solver) is never
    the reference.  Returns the table and a
    sentence naming the reference.
    """
    s = summary[summary["settings"] == settings].copy()
    for col in SUMMARY_COLUMNS[3:]:
        s[col] = pd.to_numeric(s[col], errors="coerce")
    s = s.sort_values(["time_median_s"], na_position="last", kind="stable").reset_index(drop=True)
    s["ratio"] = math.nan
    real = s[~s["variant"].isin(("oracle", "floor")) & s["time_median_s"].notna()]
    full = real[real["success_rate"] >= 1.0 - 1e-12]
    rule = "solved every window"
    if not len(full):
        best_rate = real["success_rate"].max()
        full = real[(real["success_rate"] == best_rate) & (best_rate > 0)]
        rule = f"has the highest success rate ({_fmt(best_rate, 'pct')})"
    if len(full):
        ref = full.iloc[0]
        s["ratio"] = s["time_median_s"] / ref["time_median_s"]
        note = f"ratio = median time / median time of {ref['backend']}/{ref['variant']}, the fastest entry that {rule} (walkqp oracle and floor excluded: they start from the known solution's active set)."
    else:
        note = "no entry solved any window: no ratio."
    return s, note


def summary_markdown(summary: pd.DataFrame, settings: str) -> str:
    """The summary table of one settings profile as markdown."""
    s, note = ranked_summary(summary, settings)
    header = [
        "entry",
        "success",
        "median (ms)",
        "ratio",
        "p95 (ms)",
        "max (ms)",
        "sh. geo. mean (ms)",
        "iterations (mean / max)",
        "max objective error",
    ]
    body = []
    for r in s.itertuples(index=False):
        body.append(
            [
                f"{r.backend}/{r.variant}",
                _fmt(r.success_rate, "pct"),
                _fmt(r.time_median_s, "ms"),
                _fmt(r.ratio, "ratio"),
                _fmt(r.time_p95_s, "ms"),
                _fmt(r.time_max_s, "ms"),
                _fmt(r.time_shgeom_s, "ms"),
                f"{_fmt(r.iterations_mean, '1')} / {_fmt(r.iterations_max, 'int')}",
                _fmt(r.objective_error_max, "e"),
            ]
        )
    return (
        md_table(header, body)
        + f"\n\n{note} Sorted by median time; `-` = not exposed by the backend.\n"
    )


# ====================================================================== figures


@dataclass
class _Doc:
    """Markdown lines plus the figures written and the sections skipped."""

    lines: list[str] = field(default_factory=list)
    written: list[Path] = field(default_factory=list)

    def add(self, *lines: str) -> None:
        self.lines.extend(lines)

    def figure(self, base: Path, rel: str, caption: str, draw: Callable[[Path], Path]) -> None:
        """Draw a figure into ``base/rel``; link it, or say why it could not be drawn."""
        path = base / rel
        try:
            self.written.append(draw(path))
        except Exception as exc:  # noqa: BLE001 - a broken figure must not stop the report
            self.add(
                f"*{caption}: the figure could not be drawn ({type(exc).__name__}: {exc}).*", ""
            )
            return
        self.add(f"![{Path(rel).stem}]({rel})", "", f"*{caption}.*", "")

    def skip(self, what: str, why: str) -> None:
        self.add(f"*{what}: skipped, {why}.*", "")

    def text(self) -> str:
        return "\n".join(self.lines).rstrip() + "\n"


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


# ====================================================================== header


def header_lines(env: dict[str, Any], env_problem: str) -> list[str]:
    """The run's environment as a markdown list, with the timing caveat."""
    if env_problem:
        return [
            f"*Environment: {env_problem}; the run's machine and versions are unknown.*",
            "",
            TIMING_NOTE.format(cores="shared"),
            "",
        ]

    def get(k: str) -> str:
        v = env.get(k)
        return "unknown" if v in (None, "") else str(v)

    solvers = env.get("solvers") or {}
    sv = (
        ", ".join(f"{k} {v}" for k, v in solvers.items())
        if isinstance(solvers, dict) and solvers
        else "unknown"
    )
    settings = env.get("settings")
    st = (
        ", ".join(map(str, settings))
        if isinstance(settings, list | tuple) and settings
        else get("settings")
    )
    lines = [
        f"- date: {get('date')}",
        f"- commit: `{get('commit')}`",
        f"- CPU: {get('cpu')} ({get('cores')} cores)",
        f"- Python {get('python')}, numpy {get('numpy')}, BLAS {get('blas')}",
        f"- solvers: {sv}",
        f"- settings profiles: {st}",
        f"- repeats per window: {get('repeat')} (within a {get('repeat_budget_s')} s budget); mode: {get('mode')}; "
        f"time limit: {get('time_limit')} s; backends run at once: {get('jobs')}",
    ]
    if env.get("machine_note"):
        lines.append(f"- machine: {env['machine_note']}")
    cores = env.get("cores")
    lines += ["", TIMING_NOTE.format(cores=cores if cores not in (None, "") else "shared"), ""]
    return lines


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
    if windows is not None:
        fails = windows[~windows["success"]]
        if len(fails):
            doc.add("### Failed windows", "")
            body = []
            for (b, v, s), g in fails.groupby(["backend", "variant", "settings"], sort=False):
                statuses = ", ".join(
                    f"{k} x{c}" for k, c in g["status"].astype(str).value_counts().items()
                )
                reasons = [str(r) for r in g["reason"] if isinstance(r, str) and r.strip()]
                body.append(
                    [f"{b}/{v}", s, len(g), statuses, (reasons[0][:100] if reasons else "-")]
                )
            doc.add(
                md_table(["entry", "settings", "windows", "status", "first reason"], body, "llrll"),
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
        doc.figure(
            folder,
            f"{fig}/walk_plane.png",
            f"Footsteps ({fl:g} x {fw:g} m{', margin ' + format(mg, 'g') + ' m' if mg else ''}){size_note}, CoM and ZMP in the ground plane",
            lambda p: F.fig_walk_plane(
                st.footsteps, st.trajectory, fl, fw, p, margin=mg, title=st.name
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


# ====================================================================== paper report


def _scenario_source(out_dir: Path, name: str) -> tuple[dict[str, Any] | None, str]:
    run_copy = out_dir / name / "scenario.toml"
    data = read_scenario_toml(run_copy) if run_copy.is_file() else {}
    if data:
        return data, f"`{name}/scenario.toml` of this run"
    from walkqp.scenario import SCENARIO_DIR

    data = read_scenario_toml(SCENARIO_DIR / f"{name}.toml")
    return (data or None), f"the built-in `{name}` scenario (not in this run)"


def preview_window_data(nominal, perturbed, window: int = PAPER_WINDOW) -> F.PreviewWindow:
    """Fig. 1's data from two reference rollouts (:class:`walkqp.closedloop.Rollout`).

    The polygons, the ZMP profile, the active rows and the guess are those of
    ``window`` of ``nominal``; the guess G is formed from window ``window - 1``
    (Section III-C) and the feasible initial point from G (III-D).  The
    triangles are the predicted ZMP of the same window of ``perturbed``
    (``None`` if not given).
    """
    from walkqp.hotstart import feasible_point, geometry_table, guess_active_set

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
    from walkqp.closedloop import rollout
    from walkqp.scenario import parse_scenario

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
    from walkqp.hotstart import geometry_table, guess_active_set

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
            [r.claim, r.paper, _fmt(r.measured), r.verdict, r.source]
            for r in cl.itertuples(index=False)
        ]
        doc.add(
            md_table(["claim", "paper", "this run", "agrees", "computed from"], body, "llrcl"), ""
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


# ====================================================================== index


def _backend_section(env: dict[str, Any]) -> list[str]:
    """The run's backend table (``environment.json["backends"]``), if recorded."""
    from walkqp.backend_info import markdown_table

    rows = env.get("backends")
    if not isinstance(rows, list) or not rows:
        return []
    try:
        table = markdown_table(rows)
    except (KeyError, TypeError, AttributeError):
        return []
    return ["## Backends", "", "Installed when the run started; budgets are the solvers' own "
            "options (a backend without a time budget is stopped from outside).", "",
            *table, ""]  # fmt: skip


def _readme(
    out_dir: Path,
    present: list[str],
    requested_missing: list[str],
    env: dict[str, Any],
    env_problem: str,
) -> Path:
    lines = ["# Results", "", *header_lines(env, env_problem), "## Scenarios", ""]
    body = []
    for name in present:
        st = load_tables(out_dir, name)
        rep = out_dir / name / "report.md"
        link = f"[{name}]({name}/report.md)" if rep.is_file() else f"{name} (no report written)"
        n = (
            len(st.reference)
            if st.reference is not None
            else (st.windows["window"].nunique() if st.windows is not None else 0)
        )
        best = "-"
        summ = (
            st.summary
            if st.summary is not None
            else (summarize_windows(st.windows) if st.windows is not None else None)
        )
        if summ is not None and len(summ) and (summ["settings"] == HIGH).any():
            s, _ = ranked_summary(summ, HIGH)
            ok = s[s["ratio"].notna() & ~s["variant"].isin(("oracle", "floor"))]
            if len(ok):
                r = ok.iloc[0]  # the fastest real solver (oracle and floor know the answer)
                best = f"{r['backend']}/{r['variant']} ({_fmt(r['time_median_s'], 'ms')} ms)"
        desc = str(st.scenario.get("description", ""))
        desc = desc if len(desc) <= 120 else desc[:117].rstrip() + "..."
        body.append([link, n, best, desc])
    if body:
        lines += [
            md_table(
                ["scenario", "windows", f"fastest solver on {HIGH} (median)", "description"],
                body,
                "lrll",
            ),
            "",
        ]
    else:
        lines += ["*No scenario folder in this run.*", ""]
    absent = [n for n in BUILTIN if n not in present]
    if absent:
        lines += [
            f"Built-in scenarios not in this run: {', '.join(absent)} (the claims and figures that need them are skipped and say so).",
            "",
        ]
    if requested_missing:
        lines += [
            f"Requested but absent from the results folder: {', '.join(requested_missing)}.",
            "",
        ]
    lines += _backend_section(env)
    lines += ["## The paper", "", f"[The paper's claims and Figs. 1-4]({PAPER_DIR}/report.md)", ""]
    figs = sorted((out_dir / PAPER_DIR).glob("fig*.png"))
    lines += [f"- [{p.stem}]({PAPER_DIR}/{p.name})" for p in figs]
    lines += _studies(out_dir)
    return write_text(out_dir / "README.md", "\n".join(lines).rstrip() + "\n")


def _studies(out_dir: Path) -> list[str]:
    """Links to the studies kept beside the replay results, when present.

    ``closed-loop/`` (``walkqp-bench --mode closed-loop --out DIR/closed-loop``,
    ``make closed-loop``) and ``scale/`` (``walkqp-bench scale``, ``make scale``).
    """
    out: list[str] = []
    cl = out_dir / "closed-loop"
    if (cl / "README.md").is_file():
        out += [
            "",
            "## Closed loop per backend",
            "",
            "Each backend drives its own rollout: [closed-loop results](closed-loop/README.md)",
        ]
        out += [
            f"- [{d.name}: rollouts.csv](closed-loop/{d.name}/rollouts.csv)"
            for d in sorted(cl.iterdir())
            if (d / "rollouts.csv").is_file()
        ]
    sc = out_dir / "scale"
    if (sc / "scale.csv").is_file():
        out += [
            "",
            "## Cost against the horizon length",
            "",
            "[scale.csv](scale/scale.csv), [fitted slopes](scale/scale_fits.csv)",
        ]
        out += [f"- [{p.stem}](scale/{p.name})" for p in sorted(sc.glob("*.png"))]
    return out


def write_report(
    out_dir: str | Path, scenarios: list[str] | None = None, *, rollouts: bool = True
) -> list[Path]:
    """Write the figures and markdown reports of a results folder.

    Parameters
    ----------
    out_dir : the runner's results folder.
    scenarios : scenario folders to report on (default: every scenario folder
        found).  Names without a folder are listed as absent in README.md.
    rollouts : run the two short reference rollouts Fig. 1 needs (~2 s).

    Returns
    -------
    Every file written: figures, ``<scenario>/report.md``,
    ``paper/report.md``, ``README.md``.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    env, env_problem = read_environment(out_dir)
    present = discover_scenarios(out_dir)
    names = present if scenarios is None else list(dict.fromkeys(scenarios))
    requested_missing = [n for n in names if n not in present]
    written: list[Path] = []
    for name in names:
        if name in present:
            written += _scenario_report(out_dir, load_tables(out_dir, name), env, env_problem)
    written += _paper_report(out_dir, env, env_problem, rollouts)
    written.append(_readme(out_dir, present, requested_missing, env, env_problem))
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m walkqp.report DIR [SCENARIO ...]``."""
    import argparse

    p = argparse.ArgumentParser(
        prog="python -m walkqp.report", description="Write the report of a results folder."
    )
    p.add_argument("out_dir")
    p.add_argument("scenarios", nargs="*")
    p.add_argument(
        "--no-rollouts",
        action="store_true",
        help="skip Fig. 1 (it runs two short reference rollouts)",
    )
    a = p.parse_args(argv)
    paths = write_report(Path(a.out_dir), a.scenarios or None, rollouts=not a.no_rollouts)
    print(f"wrote {len(paths)} files; index: {Path(a.out_dir) / 'README.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
