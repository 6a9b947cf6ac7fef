"""Figures of the real-time budget study (:mod:`walkqp.studies.realtime`).

- :func:`fig_violation_budget`: the largest ZMP violation of the applied
  control (first sample, metres) against the budget, one line per backend and
  variant, one panel per scenario;
- :func:`fig_fall_rate_budget`: the share of scenarios in which the robot fell,
  against the budget;
- :func:`fig_com_path`: the CoM path of a budgeted rollout against the
  unbudgeted one, one panel per scenario.

The budget axis is categorical: the iteration budgets in increasing order, then
``none`` (unlimited) drawn as "inf".
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from walkqp.report.figures.style import (
    _figure,
    _no_data,
    _save,
    backend_color,
    backend_order,
    variant_marker,
    variant_order,
    variant_style,
)

#: violations at or below this are drawn on it (log axis; 0 has no place there)
VIOLATION_FLOOR = 1e-12
#: the feasibility threshold of the study's claim
FEASIBLE_M = 1e-9


def budget_order(labels: pd.Series | list[str]) -> list[str]:
    """Budget labels sorted: iterations by K, then time budgets by T, then ``none``."""

    def key(label: str) -> tuple[int, float]:
        kind, _, value = str(label).partition(":")
        if kind == "iterations":
            return (0, float(value))
        if kind == "time":
            return (1, float(value))
        return (2, 0.0)

    return sorted(dict.fromkeys(str(v) for v in labels), key=key)


def _tick(label: str) -> str:
    if label == "none":
        return "inf"
    return label.partition(":")[2] if label.startswith("iterations:") else label


def _entries(df: pd.DataFrame) -> list[tuple[str, str]]:
    pairs = set(zip(df["backend"], df["variant"], strict=True))
    return [
        (b, v)
        for b in backend_order(df["backend"])
        for v in variant_order(df["variant"])
        if (b, v) in pairs
    ]


def _budget_axis(ax, order: list[str]) -> None:
    ax.set_xticks(range(len(order)))
    ax.set_xticklabels([_tick(b) for b in order])
    ax.set_xlabel("budget (iterations per control period)")


def fig_violation_budget(rollouts: pd.DataFrame, path: str | Path) -> Path:
    """Largest ZMP violation of the applied first sample against the budget.

    ``rollouts``: one row per (scenario, backend, variant, budget) with
    ``max_zmp_violation_applied_m``.  A backend that returned nothing at a budget
    applied the fallback plan, and its violation is that plan's.
    """
    scen = list(dict.fromkeys(rollouts["scenario"])) if len(rollouts) else []
    fig = _figure(4.2 * max(1, len(scen)), 5.0)
    axes = fig.subplots(1, max(1, len(scen)), squeeze=False)[0]
    if not scen:
        _no_data(axes[0], "no rollouts")
        return _save(fig, path)
    order = budget_order(rollouts["budget"])
    for ax, sc in zip(axes, scen, strict=True):
        d = rollouts[rollouts["scenario"] == sc]
        for b, v in _entries(d):
            g = d[(d["backend"] == b) & (d["variant"] == v)]
            y = [
                g.loc[g["budget"] == bud, "max_zmp_violation_applied_m"].astype(float).max()
                if (g["budget"] == bud).any()
                else np.nan
                for bud in order
            ]
            y = np.maximum(np.asarray(y, dtype=float), VIOLATION_FLOOR)
            ax.plot(
                range(len(order)), y, variant_style(v), marker=variant_marker(v),
                color=backend_color(b), label=f"{b}/{v}", ms=4,
                lw=2.4 if b == "walkqp" else 1.1, zorder=3 if b == "walkqp" else 2,
            )  # fmt: skip
        ax.axhline(FEASIBLE_M, color="0.3", lw=0.8, ls="--")
        ax.set_yscale("log")
        top = float(np.nanmax(np.maximum(d["max_zmp_violation_applied_m"].astype(float), 1.0)))
        ax.set_ylim(VIOLATION_FLOOR / 3, top * 3)
        _budget_axis(ax, order)
        ax.set_title(sc)
        ax.set_ylabel("max ZMP violation of the applied control (m)")
    seen: dict[str, object] = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(lab, h)
    fig.legend(list(seen.values()), list(seen), fontsize=7, loc="outside lower center", ncol=7)
    return _save(fig, path)


def fig_fall_rate_budget(rollouts: pd.DataFrame, path: str | Path) -> Path:
    """Share of the scenarios in which the robot fell, against the budget."""
    fig = _figure(8.0, 4.4)
    ax = fig.subplots()
    if not len(rollouts):
        _no_data(ax, "no rollouts")
        return _save(fig, path)
    order = budget_order(rollouts["budget"])
    fell = rollouts["status"].astype(str) != "complete"
    d = rollouts.assign(_fell=fell.astype(float))
    entries = _entries(d)
    for i, (b, v) in enumerate(entries):
        g = d[(d["backend"] == b) & (d["variant"] == v)]
        rate = g.groupby("budget")["_fell"].mean()
        y = np.array([rate.get(bud, np.nan) for bud in order], dtype=float)
        # a small vertical offset per entry so that equal lines stay visible
        off = (i - len(entries) / 2) * 0.006
        ax.plot(
            range(len(order)), y + off, variant_style(v), marker=variant_marker(v),
            color=backend_color(b), label=f"{b}/{v}", ms=4,
        )  # fmt: skip
    _budget_axis(ax, order)
    n = d["scenario"].nunique()
    ax.set_ylabel(f"share of the {n} scenarios ending early (fall)")
    ax.set_ylim(-0.08, 1.08)
    fig.legend(fontsize=7, loc="outside right center")
    return _save(fig, path)


def fig_com_path(paths: pd.DataFrame, path: str | Path) -> Path:
    """CoM ground paths: one line per ``label``, one panel per ``scenario``.

    ``paths`` has columns scenario, label, com_x, com_y (one row per control
    period).
    """
    scen = list(dict.fromkeys(paths["scenario"])) if len(paths) else []
    fig = _figure(4.6 * max(1, len(scen)), 3.6)
    axes = fig.subplots(1, max(1, len(scen)), squeeze=False)[0]
    if not scen:
        _no_data(axes[0], "no trajectories")
        return _save(fig, path)
    styles = ("-", "--", ":", "-.")
    colors = ("0.2", "#1f77b4", "#d62728", "#2ca02c")
    for ax, sc in zip(axes, scen, strict=True):
        d = paths[paths["scenario"] == sc]
        for i, (label, g) in enumerate(d.groupby("label", sort=False)):
            ax.plot(g["com_x"], g["com_y"], styles[i % 4], color=colors[i % 4], lw=1.2, label=label)
        ax.set_title(sc)
        ax.set_xlabel("CoM x (m)")
        ax.set_ylabel("CoM y (m)")
        ax.legend(fontsize=7)
    return _save(fig, path)
