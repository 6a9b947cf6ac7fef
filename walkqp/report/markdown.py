"""Markdown building blocks of the reports: number formats, tables, the run header."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from walkqp.report.tables import SUMMARY_COLUMNS, TIMING_NOTE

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
        "p99 (ms)",
        "max (ms)",
        "step median (ms)",
        "step p99 (ms)",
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
                _fmt(getattr(r, "time_p99_s", math.nan), "ms"),
                _fmt(r.time_max_s, "ms"),
                _fmt(getattr(r, "step_median_s", math.nan), "ms"),
                _fmt(getattr(r, "step_p99_s", math.nan), "ms"),
                _fmt(r.time_shgeom_s, "ms"),
                f"{_fmt(r.iterations_mean, '1')} / {_fmt(r.iterations_max, 'int')}",
                _fmt(r.objective_error_max, "e"),
            ]
        )
    return (
        md_table(header, body)
        + f"\n\n{note} Sorted by median time; `-` = not exposed by the backend. The step is the "
        "controller's whole update: the window built from the new state (`window_build_s`) plus the "
        "solve.\n"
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
        f"- repeats per window: {get('repeat')} (within a {_seconds(env.get('repeat_budget_s'))} budget); mode: {get('mode')}; "
        f"time limit: {_limit_text(env.get('time_limit', 'unknown'))}; backends run at once: {get('jobs')}",
    ]
    if env.get("machine_note"):
        lines.append(f"- machine: {env['machine_note']}")
    cores = env.get("cores")
    lines += ["", TIMING_NOTE.format(cores=cores if cores not in (None, "") else "shared"), ""]
    return lines


def _seconds(value: Any) -> str:
    """``"0.02 s"``; ``none`` for None or an infinite value (no limit)."""
    if value is None:
        return "none"
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    return f"{v:g} s" if math.isfinite(v) else "none"


def _limit_text(value: Any) -> str:
    """environment.json's time limit: seconds, None (no limit), or one per scenario."""
    if isinstance(value, dict):
        return ", ".join(f"{k} {_seconds(v)}" for k, v in value.items())
    return _seconds(value)
