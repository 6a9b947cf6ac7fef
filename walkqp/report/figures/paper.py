"""The paper's figures (Dimitrov, Wieber, Ferreau, Diehl, ICRA 2008).

- :func:`fig_preview_window` -- Fig. 1, support polygons of one preview window,
  predicted ZMP without / with push, guessed constraints and feasible points;
- :func:`fig_active_constraints` -- Fig. 2, sliding active constraints;
- :func:`fig_time_constant_variable` -- Fig. 3, QP time, constant vs variable sampling;
- :func:`fig_active_set_changes` -- Fig. 4, active-set changes with / without guess.

One pure function per figure, ``(data..., path) -> Path``: plain arrays or
DataFrames in, one PNG drawn with matplotlib's object API on an Agg canvas (no
pyplot, headless) and written atomically (:func:`walkqp.bench.files.atomic_write`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Polygon

from walkqp.report.figures.style import _FOOT_COLOR, _SUPPORT_COLOR, _figure, _ms, _no_data, _save

# ----------------------------------------------------------------- Fig. 1


@dataclass(frozen=True)
class PreviewWindow:
    """Everything Fig. 1 draws for one preview window, in metres.

    Attributes
    ----------
    polygons : list of ((k, 2) vertices, kind) pairs
        Each support polygon of the window once; kind ``left``, ``right`` or ``double``.
    zmp : (N, 2) array
        Predicted ZMP of the optimal solution without push (``Z = Pzs x + Pzu U*``).
    zmp_pushed : (N, 2) array or None
        The same with push (perturbed run, same window).
    active_edges : list of (2, 2) segments
        Edges holding an active constraint of the unperturbed solution.
    guessed_edges : list of (2, 2) segments
        Edges of the guessed active constraints G (Section III-C).
    feasible_points : (K, 2) array
        Feasible initial ZMP points Z^f on the guessed constraints (III-D).
    other_points : (M, 2) array
        The other Z^f points (polygon centroids), may be empty.
    window : int
    n_active, n_active_pushed : int or None
        m^a without and with push.
    n_rows : int
        m^i, the number of inequality rows of the window.
    active_labels : list of str
        A label per active edge (its row indices), drawn beside it.
    active_normals : list of (2,) arrays
        Outward unit normal of each active edge: its label goes on that side
        (default: below / left of the edge).
    """

    polygons: list[tuple[np.ndarray, str]]
    zmp: np.ndarray
    zmp_pushed: np.ndarray | None
    active_edges: list[np.ndarray]
    guessed_edges: list[np.ndarray]
    feasible_points: np.ndarray
    other_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    window: int = 132
    n_active: int | None = None
    n_active_pushed: int | None = None
    n_rows: int | None = None
    active_labels: list[str] = field(default_factory=list)
    active_normals: list[np.ndarray] = field(default_factory=list)


def fig_preview_window(data: PreviewWindow, path: str | Path) -> Path:
    """Fig. 1: the constraints of one preview window and the predicted ZMP.

    Single-support polygons solid, double-support dashed (each drawn once);
    ZMP without push as circles, with push as triangles; the guessed active
    constraints as thick highlighted edges; the feasible initial ZMP points as
    stars.  Equal aspect, x and y in metres.
    """
    fig = _figure(10.5, 4.9)
    ax = fig.add_subplot()
    for verts, kind in data.polygons:
        closed = np.vstack([verts, verts[:1]])
        if kind == "double":
            ax.plot(closed[:, 0], closed[:, 1], ls="--", lw=1.0, color="0.35", zorder=1)
        else:
            ax.add_patch(
                Polygon(
                    verts,
                    closed=True,
                    facecolor=_SUPPORT_COLOR.get(kind, "0.9"),
                    alpha=0.35,
                    edgecolor="none",
                    zorder=0,
                )
            )
            ax.plot(
                closed[:, 0],
                closed[:, 1],
                ls="-",
                lw=1.4,
                color=_FOOT_COLOR.get(kind, "k"),
                zorder=1,
            )
    for seg in data.guessed_edges:
        ax.plot(
            seg[:, 0],
            seg[:, 1],
            color="#ffbf00",
            lw=7,
            alpha=0.75,
            solid_capstyle="round",
            zorder=2,
        )
    for i, seg in enumerate(data.active_edges):
        ax.plot(seg[:, 0], seg[:, 1], color="#2ca02c", lw=2.6, zorder=3)
        if i < len(data.active_labels):
            mid = seg.mean(axis=0)
            if i < len(data.active_normals):
                nx, ny = (float(c) for c in data.active_normals[i])
            else:
                vertical = abs(seg[1, 0] - seg[0, 0]) < abs(seg[1, 1] - seg[0, 1])
                nx, ny = (-1.0, 0.0) if vertical else (0.0, -1.0)
            ax.annotate(data.active_labels[i], mid, xytext=(9 * nx, 9 * ny), textcoords="offset points", fontsize=7.5,
                        color="#1a6e1a", ha="center" if abs(nx) < 0.5 else ("left" if nx > 0 else "right"),
                        va="center" if abs(ny) < 0.5 else ("bottom" if ny > 0 else "top"), zorder=7,
                        bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8})  # fmt: skip
    z = np.asarray(data.zmp)
    ax.plot(z[:, 0], z[:, 1], ls="none", marker="o", ms=5, mfc="white", mec="k", mew=0.9, zorder=4)
    if data.zmp_pushed is not None:
        zp = np.asarray(data.zmp_pushed)
        ax.plot(
            zp[:, 0],
            zp[:, 1],
            ls="none",
            marker="^",
            ms=5.5,
            mfc="none",
            mec="#d62728",
            mew=1.0,
            zorder=5,
        )
    if len(data.other_points):
        op = np.asarray(data.other_points)
        ax.plot(op[:, 0], op[:, 1], ls="none", marker="+", ms=7, color="0.45", zorder=4)
    if len(data.feasible_points):
        fp = np.asarray(data.feasible_points)
        ax.plot(
            fp[:, 0],
            fp[:, 1],
            ls="none",
            marker="*",
            ms=13,
            mfc="#ffbf00",
            mec="k",
            mew=0.8,
            zorder=6,
        )
    ma = "" if data.n_active is None else f", $m^a$ = {data.n_active}"
    mp = "" if data.n_active_pushed is None else f", $m^a$ = {data.n_active_pushed}"
    handles = [
        Patch(
            facecolor=_SUPPORT_COLOR["left"],
            edgecolor=_FOOT_COLOR["left"],
            label="single support, left foot",
        ),
        Patch(
            facecolor=_SUPPORT_COLOR["right"],
            edgecolor=_FOOT_COLOR["right"],
            label="single support, right foot",
        ),
        Line2D([], [], color="0.35", ls="--", lw=1.0, label="double-support polygon"),
        Line2D(
            [], [], ls="none", marker="o", mfc="white", mec="k", label=f"ZMP $Z^*$, no push{ma}"
        ),
    ]
    if data.zmp_pushed is not None:
        handles.append(
            Line2D(
                [],
                [],
                ls="none",
                marker="^",
                mfc="none",
                mec="#d62728",
                mew=1.0,
                label=f"ZMP $Z^*$, with push{mp}",
            )
        )
    handles += [
        Line2D([], [], color="#2ca02c", lw=2.6, label="active constraint, no push (row indices)"),
        Line2D([], [], color="#ffbf00", lw=7, alpha=0.75, label="guessed active constraint $G$"),
        Line2D(
            [],
            [],
            ls="none",
            marker="*",
            ms=12,
            mfc="#ffbf00",
            mec="k",
            label="feasible initial ZMP $Z^f$ on $G$",
        ),
    ]
    if len(data.other_points):
        handles.append(
            Line2D(
                [],
                [],
                ls="none",
                marker="+",
                ms=7,
                color="0.45",
                label="other $Z^f$ (polygon centroid)",
            )
        )
    ax.legend(
        handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8.5, frameon=False
    )
    ax.set_aspect("equal", adjustable="box")
    ax.margins(0.04)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    rows = "" if data.n_rows is None else f", $m^i$ = {data.n_rows} rows"
    ax.set_title(f"Fig. 1 - constraints of preview window {data.window}{rows}")
    ax.grid(True, lw=0.3, alpha=0.5)
    return _save(fig, path)


# ----------------------------------------------------------------- Fig. 2


@dataclass(frozen=True)
class ActivePanel:
    """One panel of Fig. 2: active row indices per window of one run."""

    title: str
    windows: np.ndarray  # (k,) window index of each point
    rows: np.ndarray  # (k,) active inequality row index
    push_window: int | None = None


def fig_active_constraints(
    panels: Sequence[ActivePanel],
    path: str | Path,
    *,
    title: str = "Fig. 2 - sliding active constraints",
) -> Path:
    """Fig. 2: indices of the active constraints over the windows of a run.

    One panel per run (scatter x = window, y = row index), the push window
    marked with a vertical line.
    """
    n = max(1, len(panels))
    fig = _figure(10.5, 2.9 * n + 0.4)
    axes = fig.subplots(n, 1, sharex=True, sharey=True, squeeze=False)[:, 0]
    for ax, p in zip(axes, panels, strict=False):
        if len(p.windows):
            ax.scatter(
                p.windows,
                p.rows,
                s=4,
                marker="s",
                color="#1f77b4",
                linewidths=0,
                label="active constraint",
            )
        else:
            _no_data(ax, "no active constraints recorded")
        if p.push_window is not None:
            ax.axvline(
                p.push_window,
                color="#d62728",
                lw=1.2,
                ls="--",
                label=f"push (window {p.push_window})",
            )
            ax.legend(
                loc="upper left",
                bbox_to_anchor=(1.005, 1.0),
                fontsize=8,
                markerscale=2.5,
                frameon=False,
            )
        ax.set_title(p.title, fontsize=10)
        ax.set_ylabel("active row index")
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.set_ylim(bottom=-5)
    axes[-1].set_xlabel("preview window (iteration)")
    fig.suptitle(title)
    return _save(fig, path)


# ----------------------------------------------------------------- Fig. 3


@dataclass(frozen=True)
class TimeCurve:
    """QP time per window of one (solver, sampling) pair."""

    label: str
    windows: np.ndarray
    times_s: np.ndarray


def fig_time_constant_variable(
    panels: Mapping[str, tuple[TimeCurve | None, TimeCurve | None]], path: str | Path
) -> Path:
    """Fig. 3: QP time per window, constant (red) vs variable (blue) sampling.

    Parameters
    ----------
    panels : mapping solver label -> (constant curve, variable curve)
        One panel per solver; a missing curve is ``None``.
    """
    n = max(1, len(panels))
    fig = _figure(9.0, 2.5 * n + 0.5)
    axes = fig.subplots(n, 1, sharex=True, sharey=True, squeeze=False)[:, 0]
    for ax, (solver, curves) in zip(axes, panels.items(), strict=False):
        drawn = False
        for curve, color in zip(curves, ("#d62728", "#1f77b4"), strict=True):
            if curve is None or len(curve.times_s) == 0:
                continue
            t = _ms(curve.times_s)
            med = np.nanmedian(t)
            ax.plot(
                curve.windows, t, color=color, lw=1.0, label=f"{curve.label} (median {med:.3g} ms)"
            )
            drawn = True
        if drawn:
            ax.set_yscale("log")
            ax.legend(loc="upper right", fontsize=8)
        else:
            _no_data(ax, "no data")
        ax.set_title(solver, fontsize=10)
        ax.set_ylabel("QP time (ms)")
        ax.grid(True, which="major", lw=0.3, alpha=0.5)
    axes[-1].set_xlabel("preview window (iteration)")
    fig.suptitle("Fig. 3 - QP computation time, constant vs variable sampling")
    return _save(fig, path)


# ----------------------------------------------------------------- Fig. 4


def fig_active_set_changes(
    windows: np.ndarray,
    changes_cold: np.ndarray | None,
    changes_guess: np.ndarray | None,
    n_active: np.ndarray | None,
    path: str | Path,
    *,
    title: str = "Fig. 4 - active-set changes to convergence (primal active set)",
    windows_active: np.ndarray | None = None,
) -> Path:
    """Fig. 4: active-set changes per window without / with guess, and m^a.

    ``n_active`` may be on its own window axis ``windows_active`` (the
    reference table); otherwise ``windows`` is used for all three curves.
    """
    fig = _figure(9.0, 3.8)
    ax = fig.add_subplot()
    w = np.asarray(windows)
    wa = w if windows_active is None else np.asarray(windows_active)
    if n_active is not None:
        ax.step(
            wa,
            n_active,
            where="mid",
            color="k",
            lw=2.6,
            alpha=0.6,
            label="active constraints at $U^*$ (reference)",
        )
    if changes_cold is not None:
        ax.step(
            w,
            changes_cold,
            where="mid",
            color="#d62728",
            lw=1.1,
            label="changes without guess (walkqp cold)",
        )
    if changes_guess is not None:
        g = np.asarray(changes_guess, dtype=float)
        ax.step(
            w, g, where="mid", color="#1f77b4", lw=1.3, label="changes with guess (walkqp guess)"
        )
        nz = g > 0
        if nz.any():
            ax.plot(w[nz], g[nz], ls="none", marker="o", ms=3.5, color="#1f77b4")
    ax.set_xlabel("preview window (iteration)")
    ax.set_ylabel("count")
    ax.set_ylim(bottom=-0.3)
    ax.yaxis.get_major_locator().set_params(integer=True)
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.16), ncol=3, fontsize=8, frameon=False)
    ax.set_title(title)
    return _save(fig, path)
