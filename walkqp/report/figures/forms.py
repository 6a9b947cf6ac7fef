"""Solve and step time per backend, grouped by the form of the window QP it was handed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.patches import Patch

from walkqp.report.figures.style import _figure, _no_data, _save, backend_color, backend_order


def fig_forms(entries: pd.DataFrame, path: str | Path, *, title: str = "") -> Path:
    """Median solve and step time of each entry, one group of bars per formulation, log x.

    ``entries``: columns backend, variant, formulation, time_median_s,
    step_median_s (seconds; :func:`walkqp.report.forms.entry_medians`), in the
    order the groups are drawn.  Each entry is a pair of bars: the solve
    (full colour) and the step, its window build + solve (light); entries
    without a successful window are left out.
    """
    e = entries[np.isfinite(entries["time_median_s"].astype(float))] if len(entries) else entries
    forms = list(dict.fromkeys(e["formulation"])) if len(e) else []
    rows: list[tuple[str, pd.Series | None]] = []
    for f in forms:
        g = e[e["formulation"] == f]
        order = {b: i for i, b in enumerate(backend_order(g["backend"]))}
        g = g.assign(_k=g["backend"].map(order)).sort_values(["_k", "variant"])
        rows.append((f, None))  # the group's heading row
        rows += [(f, r) for _, r in g.iterrows()]
    fig = _figure(7.5, 0.22 * max(8, len(rows)) + 1.0)
    ax = fig.add_subplot(1, 1, 1)
    if not len(e):
        _no_data(ax, "no successful entry")
        return _save(fig, path)
    y = np.arange(len(rows))[::-1].astype(float)
    labels = []
    for yi, (f, r) in zip(y, rows, strict=True):
        if r is None:
            labels.append(f"[{f}]")
            continue
        labels.append(f"{r['backend']}/{r['variant']}")
        c = backend_color(str(r["backend"]))
        ax.barh(yi + 0.18, float(r["time_median_s"]) * 1e3, height=0.34, color=c)
        step = float(r["step_median_s"])
        if np.isfinite(step):
            ax.barh(yi - 0.18, step * 1e3, height=0.34, color=c, alpha=0.35)
    ax.set_yticks(y, labels, fontsize=7)
    for t, (_, r) in zip(ax.get_yticklabels(), rows, strict=True):
        if r is None:
            t.set_fontweight("bold")
    ax.set_xscale("log")
    ax.set_xlabel("median time over the successful windows (ms)")
    ax.legend(
        handles=[
            Patch(color="0.3", label="solve"),
            Patch(color="0.3", alpha=0.35, label="step (form's build + solve)"),
        ],
        fontsize=7,
        loc="lower right",
    )
    ax.grid(axis="x", which="both", alpha=0.3)
    if title:
        ax.set_title(title, fontsize=10)
    return _save(fig, path)
