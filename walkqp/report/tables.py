"""Reading a results folder: the tables the runner wrote, their columns, summaries of them.

Nothing here raises on a partial run: a missing or malformed table reads as
``None`` with the reason.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from walkqp.bench.files import read_csv
from walkqp.bench.rows import step_statistics
from walkqp.mpc.closedloop import TRAJECTORY_COLUMNS

#: the paper's scenarios and their roles
BUILTIN = (
    "nominal", "perturbed", "variable", "variable-perturbed", "fast", "turning", "turning-perturbed",
    "free-steps", "free-steps-perturbed",
)  # fmt: skip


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

#: columns a run of this version writes besides WINDOWS_COLUMNS (older results lack them)
STEP_COLUMNS = ("round", "window_build_s", "step_s")
STEP_SUMMARY_COLUMNS = (
    "rounds", "time_p99_s", "window_build_median_s", "step_median_s", "step_p99_s",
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
        df = read_csv(path)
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
        if (d / "study.json").is_file():  # a study folder (realtime/), not a scenario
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


CONDENSED = "condensed"


def formed_variant(variant: str, formulation: Any) -> str:
    """The report's name of a variant in a formulation: ``"cold"``, ``"cold partial:5"``.

    An entry of a report is (backend, variant, formulation); the condensed
    form keeps the plain variant name, so results that predate formulations
    read as before.
    """
    f = formulation if isinstance(formulation, str) and formulation else CONDENSED
    return str(variant) if f == CONDENSED else f"{variant} {f}"


def base_variant(variant: str) -> str:
    """The variant of a report entry without its formulation (``"hot sparse"`` -> ``"hot"``)."""
    return str(variant).split(" ", 1)[0]


def with_forms(df: pd.DataFrame) -> pd.DataFrame:
    """A windows or summary table with each entry named by (backend, variant, formulation).

    ``variant`` becomes :func:`formed_variant` (``"cold partial:5"``) and the
    ``formulation`` column is filled (``"condensed"`` for tables without one).
    """
    df = df.copy()
    forms = df["formulation"] if "formulation" in df else pd.Series(CONDENSED, index=df.index)
    forms = forms.where(forms.notna() & (forms.astype(str) != ""), CONDENSED).astype(str)
    df["formulation"] = forms
    df["variant"] = [formed_variant(v, f) for v, f in zip(df["variant"], forms, strict=True)]
    return df


def load_tables(out_dir: Path, name: str) -> ScenarioTables:
    """Read every table of ``out_dir/name``; problems are recorded, never raised.

    The windows and summary tables name each entry by its formulation too
    (:func:`with_forms`): every per-entry table and figure of a report keeps
    a backend's forms apart.
    """
    folder = Path(out_dir) / name
    st = ScenarioTables(name, folder)
    for table in TABLES:
        df, why = read_table(folder / f"{table}.csv", EXPECTED_COLUMNS[table])
        if df is not None and table == "windows":
            df = df.copy()
            df["success"] = bool_column(df["success"])
        if df is not None and table in ("windows", "summary"):
            df = with_forms(df)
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
            **step_statistics(g, g[ok]),
        })  # fmt: skip
    return pd.DataFrame(out, columns=list(SUMMARY_COLUMNS + STEP_SUMMARY_COLUMNS))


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
