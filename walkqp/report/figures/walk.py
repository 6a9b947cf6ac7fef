"""Figures of a walk: footsteps, CoM and ZMP in the plane and against time.

One pure function per figure, ``(data..., path) -> Path``: plain arrays or
DataFrames in, one PNG drawn with matplotlib's object API on an Agg canvas (no
pyplot, headless) and written atomically (:func:`walkqp.bench.files.atomic_write`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.patches import Polygon as PolygonPatch

from walkqp.mpc.plan import rectangle_corners
from walkqp.report.figures.style import _FOOT_COLOR, _SUPPORT_COLOR, _figure, _save

# ----------------------------------------------------------------- the walk


def _yaws(footsteps: pd.DataFrame) -> np.ndarray:
    """The ``yaw`` column (radians), 0 where it is absent or not a number (older tables)."""
    if "yaw" not in footsteps:
        return np.zeros(len(footsteps))
    yaw = pd.to_numeric(footsteps["yaw"], errors="coerce").to_numpy(dtype=float)
    return np.where(np.isfinite(yaw), yaw, 0.0)


def _footprints(footsteps: pd.DataFrame, length: float, width: float) -> list[np.ndarray]:
    """Corners (4, 2) of each footstep's rectangle, turned by its yaw."""
    xs = np.asarray(footsteps["x"], float)
    ys = np.asarray(footsteps["y"], float)
    return [
        rectangle_corners(float(x), float(y), float(a), length, width)
        for x, y, a in zip(xs, ys, _yaws(footsteps), strict=True)
    ]


def fig_walk_plane(
    footsteps: pd.DataFrame,
    trajectory: pd.DataFrame,
    foot_length: float,
    foot_width: float,
    path: str | Path,
    *,
    margin: float = 0.0,
    title: str = "walk",
    planned: pd.DataFrame | None = None,
) -> Path:
    """Footsteps (rectangles turned by their yaw), CoM and ZMP trajectories in the ground plane.

    ``footsteps``: columns index, side, x, y, optionally yaw (radians,
    counterclockwise from +x; 0 when absent) and t_start (feet placed after
    the end of ``trajectory`` are left out); ``trajectory``: t, com_x, com_y,
    zmp_x, zmp_y.  A positive ``margin`` draws the shrunk admissible rectangle
    dashed inside each foot.  ``planned`` (same columns, e.g. the footsteps a
    free-step controller was given before it placed its own) is drawn as
    dotted outlines beside the placed feet.
    """
    n_planned = len(footsteps)
    if len(trajectory) and "t_start" in footsteps and "t" in trajectory:
        t_max = float(np.nanmax(trajectory["t"])) + 1e-9
        footsteps = footsteps[np.asarray(footsteps["t_start"], float) <= t_max]
        if planned is not None and "t_start" in planned:
            planned = planned[np.asarray(planned["t_start"], float) <= t_max]
    feet = _footprints(footsteps, foot_length, foot_width)
    plan = [] if planned is None else _footprints(planned, foot_length, foot_width)
    corners = np.vstack([*feet, *plan]) if feet or plan else np.zeros((0, 2))
    xs = np.concatenate([corners[:, 0], np.asarray(trajectory.get("com_x", []), float)])
    ys = np.concatenate([corners[:, 1], np.asarray(trajectory.get("com_y", []), float)])
    xs, ys = xs[np.isfinite(xs)], ys[np.isfinite(ys)]
    span_x = float(np.ptp(xs)) if xs.size else 1.0
    span_y = float(np.ptp(ys)) if ys.size else 0.4
    axes_w = 9.0
    axes_h = float(np.clip(axes_w * (span_y + 0.08) / max(span_x + 0.08, 1e-6), 1.0, 7.0))
    fig = _figure(axes_w + 2.0, axes_h + 1.0)
    ax = fig.add_subplot()
    yaws = _yaws(footsteps)
    for row, quad, yaw in zip(footsteps.itertuples(index=False), feet, yaws, strict=True):
        side = str(row.side)
        c = _FOOT_COLOR.get(side, "0.4")
        ax.add_patch(
            PolygonPatch(quad, closed=True, facecolor=c, alpha=0.12, edgecolor=c, lw=1.2, zorder=0)
        )
        if margin > 0:
            inner = rectangle_corners(
                float(row.x),
                float(row.y),
                float(yaw),
                foot_length - 2 * margin,
                foot_width - 2 * margin,
            )
            ax.add_patch(PolygonPatch(inner, closed=True, fill=False, edgecolor=c, ls="--", lw=0.8))
        ax.text(row.x, row.y, str(row.index), ha="center", va="center", fontsize=7, color=c)
    if planned is not None:
        for row, quad in zip(planned.itertuples(index=False), plan, strict=True):
            c = _FOOT_COLOR.get(str(row.side), "0.4")
            ax.add_patch(
                PolygonPatch(quad, closed=True, fill=False, edgecolor=c, ls=":", lw=1.1, zorder=1)
            )
    if len(trajectory):
        ax.plot(trajectory["zmp_x"], trajectory["zmp_y"], color="#2ca02c", lw=1.0, label="ZMP")
        ax.plot(trajectory["com_x"], trajectory["com_y"], color="k", lw=1.6, label="CoM")
    handles = [
        *ax.get_legend_handles_labels()[0],
        Patch(
            facecolor=_FOOT_COLOR["left"],
            alpha=0.3,
            edgecolor=_FOOT_COLOR["left"],
            label="left foot",
        ),
        Patch(
            facecolor=_FOOT_COLOR["right"],
            alpha=0.3,
            edgecolor=_FOOT_COLOR["right"],
            label="right foot",
        ),
    ]
    if planned is not None and len(planned):
        handles.append(Line2D([], [], color="0.3", ls=":", lw=1.1, label="planned footstep"))
    ax.legend(
        handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False
    )
    ax.set_aspect("equal", adjustable="box")
    ax.autoscale_view()
    ax.margins(0.02, 0.08)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    reached = (
        ""
        if len(footsteps) == n_planned
        else f", the {len(footsteps)} of {n_planned} planned reached in the run"
    )
    ax.set_title(f"{title}: footsteps ({foot_length:g} x {foot_width:g} m{reached}), CoM and ZMP")
    ax.grid(True, lw=0.3, alpha=0.5)
    return _save(fig, path)


def _support_spans(t: np.ndarray, support: Sequence[str]) -> list[tuple[float, float, str]]:
    spans: list[tuple[float, float, str]] = []
    if len(t) == 0:
        return spans
    start, kind = float(t[0]), str(support[0])
    for i in range(1, len(t)):
        if str(support[i]) != kind:
            spans.append((start, float(t[i]), kind))
            start, kind = float(t[i]), str(support[i])
    spans.append((start, float(t[-1]), kind))
    return spans


def fig_walk_time(
    trajectory: pd.DataFrame,
    path: str | Path,
    *,
    events: Mapping[str, float] | None = None,
    title: str = "walk",
) -> Path:
    """CoM and ZMP x and y against time, the support phases shaded.

    ``events`` maps a label to a time marked with a vertical line (e.g. the
    first recorded window, a push).
    """
    fig = _figure(11.0, 5.4)
    axes = fig.subplots(2, 1, sharex=True)
    t = np.asarray(trajectory["t"], dtype=float) if len(trajectory) else np.zeros(0)
    spans = _support_spans(t, list(trajectory["support"])) if len(trajectory) else []
    styles = ("--", ":", "-.")
    for ax, axis in zip(axes, ("x", "y"), strict=True):
        for a, b, kind in spans:
            ax.axvspan(a, b, color=_SUPPORT_COLOR.get(kind, "white"), lw=0, zorder=0)
        if len(trajectory):
            ax.plot(t, trajectory[f"zmp_{axis}"], color="#2ca02c", lw=1.0, label="ZMP")
            ax.plot(t, trajectory[f"com_{axis}"], color="k", lw=1.5, label="CoM")
        for i, (label, te) in enumerate((events or {}).items()):
            ax.axvline(te, color="#d62728", ls=styles[i % len(styles)], lw=1.0, label=label)
        ax.set_ylabel(f"{axis} (m)")
        ax.grid(True, lw=0.3, alpha=0.5)
    handles, _ = axes[0].get_legend_handles_labels()
    handles += [
        Patch(color=_SUPPORT_COLOR[k], label=f"{k} support") for k in ("left", "right", "double")
    ]
    axes[0].legend(
        handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False
    )
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(f"{title}: CoM and ZMP against time")
    return _save(fig, path)
