"""Solver comparison figures: time per window, performance profile, accuracy against time.

One pure function per figure, ``(data..., path) -> Path``: plain arrays or
DataFrames in, one PNG drawn with matplotlib's object API on an Agg canvas (no
pyplot, headless) and written atomically (:func:`walkqp.bench.files.atomic_write`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.lines import Line2D
from matplotlib.ticker import NullLocator

from walkqp.report.figures.style import (
    _figure,
    _ms,
    _no_data,
    _save,
    backend_color,
    backend_order,
    variant_marker,
    variant_order,
    variant_style,
)


def fig_solver_times(
    windows: pd.DataFrame, path: str | Path, *, title: str = "QP time per window"
) -> Path:
    """Per-window QP time per backend and variant, one panel per backend, log y.

    ``windows``: columns backend, variant, window, time_median_s, success
    (bool), for one settings profile.  A combination timed in rounds has one
    row per window and round: its line is the median over the successful
    rounds of each window, and a window is failed (a red cross, at the median
    of its rounds' times) when no round succeeded.  The legend's median is
    over all successful rows, as in summary.csv.
    """
    backends = backend_order(windows["backend"]) if len(windows) else []
    n = max(1, len(backends))
    ncols = 1 if n == 1 else 2 if n <= 4 else 3
    nrows = math.ceil(n / ncols)
    fig = _figure(4.2 * ncols + 0.6, 2.4 * nrows + 0.6)
    axes = fig.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False).ravel()
    t_all = _ms(windows["time_median_s"]) if len(windows) else np.zeros(0)
    positive = t_all[np.isfinite(t_all) & (t_all > 0)]
    for ax, b in zip(axes, backends, strict=False):
        sub = windows[windows["backend"] == b]
        for v in variant_order(sub["variant"]):
            rows = sub[sub["variant"] == v]
            t_rows = _ms(rows["time_median_s"])
            ok_rows = np.asarray(rows["success"], dtype=bool)
            med = np.nanmedian(t_rows[ok_rows]) if ok_rows.any() else float("nan")
            s = _per_window(rows)
            t = _ms(s["time_median_s"])
            ok = np.asarray(s["success"], dtype=bool)
            ax.plot(
                s["window"],
                np.where(ok, t, np.nan),
                color=backend_color(b),
                ls=variant_style(v),
                lw=0.9,
                label=f"{v} (median {med:.3g} ms)",
            )
            if (~ok).any():
                ax.plot(
                    np.asarray(s["window"])[~ok],
                    np.where(np.isfinite(t[~ok]) & (t[~ok] > 0), t[~ok], np.nan),
                    ls="none",
                    marker="x",
                    ms=4,
                    color="#d62728",
                )
        if (~np.asarray(sub["success"], dtype=bool)).any():
            ax.plot([], [], ls="none", marker="x", color="#d62728", label="failed window")
        ax.set_title(b, fontsize=10)
        ax.legend(loc="upper right", fontsize=7)
        ax.grid(True, which="major", lw=0.3, alpha=0.5)
    for ax in axes[len(backends) :]:
        ax.set_visible(False)
    if not backends:
        _no_data(axes[0], "no rows")
    elif positive.size:
        axes[0].set_yscale("log")
        for ax in axes:
            # decades only: the minor ticks of 18 shared log axes were half the drawing time
            ax.yaxis.set_minor_locator(NullLocator())
    for ax in axes[::ncols]:
        ax.set_ylabel("time (ms)")
    for ax in axes[-ncols:]:
        ax.set_xlabel("window")
    fig.suptitle(title)
    return _save(fig, path)


def _per_window(rows: pd.DataFrame) -> pd.DataFrame:
    """One row per window: the median time of its successful rounds (of all its rounds
    when none succeeded), and whether any succeeded; sorted by window."""
    ok = np.asarray(rows["success"], dtype=bool)
    t = pd.to_numeric(rows["time_median_s"], errors="coerce").to_numpy(dtype=float)
    frame = pd.DataFrame({"window": rows["window"].to_numpy(), "ok": ok, "t": t})
    frame["t_ok"] = np.where(ok, t, np.nan)
    g = frame.groupby("window", sort=True)
    out = pd.DataFrame({"success": g["ok"].any(), "t_ok": g["t_ok"].median(), "t": g["t"].median()})
    out["time_median_s"] = np.where(out["success"], out["t_ok"], out["t"])
    return out.reset_index()[["window", "time_median_s", "success"]]


def performance_profile(
    times: np.ndarray, taus: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Dolan & More performance profile.

    Parameters
    ----------
    times : (n_problems, n_solvers) array
        Time of each solver on each problem; NaN or inf where it failed.
    taus : grid of ratios (>= 1); default: every distinct ratio.

    Returns
    -------
    taus : (k,) array
    rho : (k, n_solvers) array
        Fraction of problems each solver solved within ``tau`` times the best
        time on that problem.  Failures never count as solved; a problem no
        solver solved counts against every solver.
    """
    T = np.asarray(times, dtype=float)
    if T.ndim != 2:
        raise ValueError(f"times must be (n_problems, n_solvers), got shape {T.shape}")
    T = np.where(np.isfinite(T) & (T >= 0), np.maximum(T, 1e-15), np.inf)
    best = T.min(axis=1, keepdims=True) if T.shape[1] else np.full((T.shape[0], 1), np.inf)
    with np.errstate(invalid="ignore"):
        R = np.where(np.isfinite(T), T / best, np.inf)
    if taus is None:
        finite = R[np.isfinite(R)]
        taus = np.unique(np.concatenate(([1.0], finite))) if finite.size else np.array([1.0])
    taus = np.asarray(taus, dtype=float)
    n = max(1, T.shape[0])
    # #{i : R_ij <= tau (1 + 1e-12)} for every tau at once: a search in each column's sorted ratios
    bound = taus * (1 + 1e-12)
    rho = np.empty((len(taus), T.shape[1]))
    for j in range(T.shape[1]):
        rho[:, j] = np.searchsorted(np.sort(R[:, j]), bound, side="right") / n
    return taus, rho


def fig_performance_profile(
    times: pd.DataFrame, path: str | Path, *, title: str = "performance profile"
) -> Path:
    """Dolan & More performance profile, log tau axis.

    ``times``: one row per window, one column per entry label
    (``backend/variant``), time in seconds, NaN where the entry failed.
    """
    labels = list(times.columns)
    # the legend (one entry per column of ``times``) beside the axes: in two columns
    # past 18 entries, and the figure as tall as its rows need (a whole solver set has
    # about 40 entries: in one column of a 4.8-inch figure it was cut off and squeezed
    # the axes flat)
    ncol = 1 if len(labels) <= 18 else 2
    rows = math.ceil(len(labels) / ncol)
    fig = _figure(9.0 + 2.6 * (ncol - 1), max(4.8, 0.19 * rows + 1.2))
    ax = fig.add_subplot()
    if not labels or len(times) == 0:
        _no_data(ax, "no data")
    else:
        taus, rho = performance_profile(times.to_numpy())
        tmax = max(2.0, float(taus[-1]) * 1.5)
        order = np.argsort(-rho[min(len(taus) - 1, np.searchsorted(taus, 2.0)), :], kind="stable")
        for j in order:
            b, _, v = labels[j].partition("/")
            x = np.concatenate((taus, [tmax]))
            y = np.concatenate((rho[:, j], rho[-1:, j]))
            ax.step(
                x,
                y,
                where="post",
                color=backend_color(b),
                ls=variant_style(v),
                lw=1.4,
                label=f"{labels[j]} (best on {rho[0, j]:.0%})",
            )
        ax.set_xscale("log")
        ax.set_xlim(1.0, tmax)
        ax.legend(
            loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False, ncol=ncol
        )
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel(r"$\tau$ (time / best time on the window)")
    ax.set_ylabel(r"fraction of windows solved within $\tau$")
    ax.set_title(title)
    ax.grid(True, which="major", lw=0.3, alpha=0.5)
    return _save(fig, path)


#: values below this are drawn on the floor of the log axis
ERROR_FLOOR = 1e-16


def fig_accuracy_time(
    entries: pd.DataFrame, path: str | Path, *, title: str = "accuracy against time"
) -> Path:
    """Accuracy against median time, log-log, one marker per backend-variant-settings.

    ``entries``: columns backend, variant, settings, time_median_s,
    objective_error, primal_residual (one row per entry: the median time over
    all its windows, failed ones included, and the worst error over windows).  high_accuracy entries are
    filled markers, other profiles hollow.  Errors below :data:`ERROR_FLOOR`
    (exact zeros included) are drawn on the floor.
    """
    fig = _figure(11.0, 4.6)
    axes = fig.subplots(1, 2, sharex=True)
    for ax, col, name in zip(
        axes,
        ("objective_error", "primal_residual"),
        ("objective error (max over windows)", "primal residual (max over windows)"),
        strict=True,
    ):
        drawn = False
        for e in entries.itertuples(index=False):
            t, err = float(e.time_median_s) * 1e3, float(getattr(e, col))
            if not (np.isfinite(t) and t > 0 and np.isfinite(err)):
                continue
            filled = e.settings == "high_accuracy"
            c = backend_color(e.backend)
            ax.plot(
                t,
                max(err, ERROR_FLOOR),
                ls="none",
                marker=variant_marker(e.variant),
                ms=7 if filled else 11,
                mfc=c if filled else "none",
                mec=c,
                mew=1.5,
                zorder=3 if filled else 4,
            )
            drawn = True
        if drawn:
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.axhline(ERROR_FLOOR, color="0.6", lw=0.6, ls=":")
        else:
            _no_data(ax, f"no {col} recorded")
        ax.set_xlabel("median QP time over windows (ms)")
        ax.set_ylabel(name)
        ax.grid(True, which="major", lw=0.3, alpha=0.5)
    handles = []
    for b in backend_order(entries["backend"]) if len(entries) else []:
        handles.append(
            Line2D(
                [],
                [],
                ls="none",
                marker="o",
                ms=7,
                mfc=backend_color(b),
                mec=backend_color(b),
                label=b,
            )
        )
    for v in variant_order(entries["variant"]) if len(entries) else []:
        handles.append(
            Line2D(
                [],
                [],
                ls="none",
                marker=variant_marker(v),
                ms=7,
                mfc="0.5",
                mec="0.5",
                label=f"variant {v}",
            )
        )
    handles += [
        Line2D([], [], ls="none", marker="o", ms=7, mfc="0.3", mec="0.3", label="high_accuracy"),
        Line2D(
            [],
            [],
            ls="none",
            marker="o",
            ms=10,
            mfc="none",
            mec="0.3",
            mew=1.5,
            label="other settings",
        ),
        Line2D([], [], color="0.6", ls=":", label=f"< {ERROR_FLOOR:g} drawn here"),
    ]
    axes[1].legend(
        handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False
    )
    fig.suptitle(title)
    return _save(fig, path)
