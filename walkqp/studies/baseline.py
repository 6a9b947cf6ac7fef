"""ZMP preview control (Kajita et al. 2003) against LMPC on the same plan and pushes.

The paper's motivation (Dimitrov et al. 2008, Sec. I): preview control "does
not explicitly account for the constraints of the ZMP" and "in case of
disturbances the system response can overshoot the boundaries of the
admissible region".  This module makes the claim measurable: both controllers
walk the scenario's footstep plan, receive the scenario's pushes at the same
instants, and for each we measure how far the applied ZMP leaves the support
polygon.

- Preview control: :func:`walkqp.studies.preview.simulate_preview_control` with its
  own control period (5 ms by default), reference ``zmp_ref(t)`` = centre of
  the support polygon at ``t`` (the S_ref of eq. 11), started at rest at the
  LMPC initial state.
- LMPC: the closed-loop rollout of :func:`walkqp.mpc.closedloop.rollout` (exact
  quadprog solve of every window, 20 ms control for constant sampling).

The violation of a sample at time ``t`` is
``timeline.phases[timeline.phase_index(t)].polygon.distance_outside(zmp)``
clipped at 0 (the convention of the window QP: the sample at ``t`` closes the
interval ``(t - dt, t]``), evaluated at every control instant ``t > 0`` of the
applied trajectory; the tracking error is ``|zmp - zmp_ref|`` at the same
instants.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from walkqp.bench.files import atomic_write, write_csv
from walkqp.mpc.closedloop import Rollout, initial_state, make_builder, rollout
from walkqp.mpc.gait import Timeline
from walkqp.mpc.scenario import Push, Scenario
from walkqp.studies.preview import (
    PreviewGains,
    PreviewRollout,
    preview_gains,
    simulate_preview_control,
)

__all__ = [
    "BASELINE_COLUMNS",
    "TRAJECTORY_COLUMNS",
    "ControllerMetrics",
    "BaselineResult",
    "push_schedule",
    "zmp_violation",
    "support_bounds",
    "controller_metrics",
    "preview_baseline",
    "preview_max_violation",
    "smallest_overshooting_push",
    "with_push",
    "write_baseline",
    "fig_baseline",
]

BASELINE_COLUMNS = [
    "controller",
    "max_zmp_violation_m",
    "t_of_max_s",
    "zmp_rms_error_m",
    "n_samples_outside",
    "status",
]
TRAJECTORY_COLUMNS = ["t", "com_x", "com_y", "zmp_x", "zmp_y", "zmp_ref_x", "zmp_ref_y"]
#: A sample counts as outside the support polygon beyond this distance (m).
OUTSIDE_TOL = 1e-9


@dataclass(frozen=True)
class ControllerMetrics:
    """ZMP feasibility and tracking of one controller over its applied trajectory.

    Attributes
    ----------
    controller : str
        ``"preview"`` or ``"lmpc"``.
    max_zmp_violation_m : float
        Largest distance of the ZMP outside the support polygon (m), >= 0.
    t_of_max_s : float
        Time of that largest violation (s); the first sample if the ZMP never
        leaves the polygon (violation 0 everywhere).
    zmp_rms_error_m : float
        ``sqrt(mean |zmp - zmp_ref|^2)`` (m), both axes.
    n_samples_outside : int
        Samples with a violation above :data:`OUTSIDE_TOL`.
    n_samples : int
        Samples measured (control instants ``t > 0``).
    dt : float
        Control period of the controller (s).
    status : str
        ``"complete"`` for preview control; the rollout status for LMPC
        (``"fall"`` when the CoM left the support by ``run.fall_distance``; the
        formulation has no capturability constraint).
    """

    controller: str
    max_zmp_violation_m: float
    t_of_max_s: float
    zmp_rms_error_m: float
    n_samples_outside: int
    n_samples: int
    dt: float
    status: str = "complete"


@dataclass
class BaselineResult:
    """Both controllers on one scenario.

    Attributes
    ----------
    scenario : Scenario
    rows : list of ControllerMetrics
        ``[preview, lmpc]``.
    preview : PreviewRollout
        Preview-control trajectory on its own grid (``preview.t``).
    lmpc : Rollout
        The LMPC rollout (``lmpc.trajectory``).
    gains : PreviewGains
    pushes : list of (t, jump)
        The pushes as given to the preview simulation: time (s) and the (3, 2)
        state jump (velocity on row 1, acceleration on row 2).
    t_end : float
        Duration of the LMPC rollout (s), also the preview simulation's.
    """

    scenario: Scenario
    rows: list[ControllerMetrics]
    preview: PreviewRollout
    lmpc: Rollout
    gains: PreviewGains
    pushes: list[tuple[float, np.ndarray]]
    t_end: float

    def row(self, controller: str) -> ControllerMetrics:
        """The metrics of ``"preview"`` or ``"lmpc"``."""
        for r in self.rows:
            if r.controller == controller:
                return r
        raise KeyError(
            f"no controller {controller!r} (have {', '.join(r.controller for r in self.rows)})"
        )

    def table(self) -> pd.DataFrame:
        """The ``baseline.csv`` table (one row per controller)."""
        return pd.DataFrame(
            [{k: asdict(r)[k] for k in BASELINE_COLUMNS} for r in self.rows],
            columns=BASELINE_COLUMNS,
        )

    def preview_table(self) -> pd.DataFrame:
        """The ``preview_trajectory.csv`` table."""
        p = self.preview
        return pd.DataFrame(
            {
                "t": p.t,
                "com_x": p.com[:, 0, 0],
                "com_y": p.com[:, 0, 1],
                "zmp_x": p.zmp[:, 0],
                "zmp_y": p.zmp[:, 1],
                "zmp_ref_x": p.zmp_ref[:, 0],
                "zmp_ref_y": p.zmp_ref[:, 1],
            },
            columns=TRAJECTORY_COLUMNS,
        )


# ------------------------------------------------------------------ pieces


def push_schedule(sc: Scenario) -> list[tuple[float, np.ndarray]]:
    """The scenario's pushes as ``(time, jump)`` for the preview simulation.

    ``t_push = (sc.settle_windows + push.window) * sc.sampling.control_dt``,
    the instant of the LMPC window the push belongs to (the rollout adds the
    jump to the state before building that window); ``jump`` is a (3, 2) array
    with the velocity jump on row 1 and the acceleration jump on row 2.
    """
    out = []
    dt = sc.sampling.control_dt
    for p in sc.pushes:
        jump = np.zeros((3, 2))
        jump[1] = p.velocity
        jump[2] = p.acceleration
        out.append(((sc.settle_windows + p.window) * dt, jump))
    return out


def with_push(
    sc: Scenario,
    velocity: Sequence[float],
    window: int | None = None,
    acceleration: Sequence[float] = (0.0, 0.0),
) -> Scenario:
    """A copy of ``sc`` with its pushes replaced by one push.

    ``window`` defaults to the window of the scenario's first push (an error
    if it has none).  The copy is not re-validated: the push may lie past
    ``run.windows`` (it then never happens).
    """
    if window is None:
        if not sc.pushes:
            raise ValueError(f"{sc.name}: no push to take the window from; pass window=")
        window = sc.pushes[0].window
    push = Push(
        int(window),
        (float(velocity[0]), float(velocity[1])),
        (float(acceleration[0]), float(acceleration[1])),
    )
    return replace(sc, pushes=(push,))


def zmp_violation(timeline: Timeline, t: np.ndarray, zmp: np.ndarray) -> np.ndarray:
    """Distance (m) of each ZMP sample outside its support polygon, clipped at 0.

    Parameters
    ----------
    timeline : Timeline
    t : (K,) ndarray
        Sample times; the polygon of ``t`` is ``phases[phase_index(t)]``.
    zmp : (K, 2) ndarray

    Returns
    -------
    (K,) ndarray, >= 0
    """
    t = np.asarray(t, dtype=float)
    z = np.asarray(zmp, dtype=float).reshape(-1, 2)
    out = np.zeros(len(t))
    idx = np.asarray(timeline.phase_index(t), dtype=int)
    for p in np.unique(idx):
        mask = idx == p
        out[mask] = timeline.phases[int(p)].polygon.distance_outside(z[mask])
    return np.maximum(out, 0.0)


def support_bounds(timeline: Timeline, t: np.ndarray) -> np.ndarray:
    """Extent of the support polygon at each time: (K, 4) columns xmin, xmax, ymin, ymax."""
    idx = np.asarray(timeline.phase_index(np.asarray(t, dtype=float)), dtype=int)
    ext = np.array(
        [
            [*p.polygon.vertices.min(axis=0), *p.polygon.vertices.max(axis=0)]
            for p in timeline.phases
        ]
    )
    return ext[idx][:, [0, 2, 1, 3]]


def controller_metrics(
    name: str,
    timeline: Timeline,
    t: np.ndarray,
    zmp: np.ndarray,
    zmp_ref: np.ndarray,
    dt: float,
    status: str = "complete",
) -> ControllerMetrics:
    """Violation and tracking metrics over the samples with ``t > 0``."""
    t = np.asarray(t, dtype=float)
    keep = t > 1e-12
    t, z, zr = t[keep], np.asarray(zmp, float)[keep], np.asarray(zmp_ref, float)[keep]
    if len(t) == 0:
        return ControllerMetrics(name, math.nan, math.nan, math.nan, 0, 0, dt, status)
    v = zmp_violation(timeline, t, z)
    k = int(np.argmax(v))
    rms = float(np.sqrt(np.mean(np.sum((z - zr) ** 2, axis=1))))
    return ControllerMetrics(
        name,
        float(v[k]),
        float(t[k]),
        rms,
        int(np.count_nonzero(v > OUTSIDE_TOL)),
        int(len(t)),
        float(dt),
        status,
    )


def _duration(sc: Scenario) -> float:
    return (sc.settle_windows + sc.run.windows) * sc.sampling.control_dt


def _preview_run(
    sc: Scenario, gains: PreviewGains
) -> tuple[PreviewRollout, Timeline, list[tuple[float, np.ndarray]]]:
    builder = make_builder(sc)
    pushes = push_schedule(sc)
    pr = simulate_preview_control(
        builder.zmp_reference,
        _duration(sc),
        initial_state(builder),
        gains,
        pushes=pushes,
        integrator_init="rest",
    )
    return pr, builder.timeline, pushes


def _gains(sc: Scenario, dt: float, preview: float, Qe: float, R: float) -> PreviewGains:
    return preview_gains(
        dt=dt, h=sc.robot.com_height, g=sc.robot.gravity, preview=preview, Qe=Qe, R=R
    )


# ------------------------------------------------------------------ the study


def preview_baseline(
    sc: Scenario,
    lmpc: Rollout | None = None,
    *,
    dt: float = 0.005,
    preview: float = 1.6,
    Qe: float = 1.0,
    R: float = 1e-6,
) -> BaselineResult:
    """Kajita preview control and LMPC on the scenario's plan and pushes.

    Preview control tracks ``zmp_ref(t)`` = centre of the support polygon at
    ``t`` (``make_builder(sc).zmp_reference``) from rest at the LMPC initial
    state (``initial_state``), for ``t_end = (settle_windows + run.windows) *
    control_dt``, the LMPC rollout's duration.  The integral of the tracking
    error starts with ``integrator_init="rest"``: the default ``"zero"`` gives a
    start-up ZMP kick, because the truncated preview gains do not sum to the
    state gain and the walk's first reference change (0.8 s after the start)
    is already inside the 1.6 s preview at t = 0; ``"rest"`` makes standing
    still on a constant reference stay still.  The pushes are those of the
    scenario at ``t_push = (settle_windows + push.window) * control_dt``
    (:func:`push_schedule`), rounded by the simulation to its own grid.

    Parameters
    ----------
    sc : Scenario
    lmpc : Rollout or None
        The LMPC rollout of ``sc``; ``None`` runs ``rollout(sc)`` (exact
        quadprog solves).
    dt : float
        Preview-control period (s).
    preview : float
        Preview length of the preview controller (s), a multiple of ``dt``.
    Qe, R : float
        Weights of the squared ZMP error and of the squared jerk increment.

    Returns
    -------
    BaselineResult
        Rows ``[preview, lmpc]`` and both trajectories.
    """
    gains = _gains(sc, dt, preview, Qe, R)
    pr, timeline, pushes = _preview_run(sc, gains)
    ro = lmpc if lmpc is not None else rollout(sc)
    row_p = controller_metrics("preview", timeline, pr.t, pr.zmp, pr.zmp_ref, dt)
    tr = ro.trajectory
    t_l = np.asarray(tr["t"], dtype=float)
    z_l = np.column_stack([tr["zmp_x"], tr["zmp_y"]]) if len(t_l) else np.zeros((0, 2))
    ref_l = ro.builder.zmp_reference(t_l) if len(t_l) else np.zeros((0, 2))
    row_l = controller_metrics(
        "lmpc", ro.timeline, t_l, z_l, ref_l, sc.sampling.control_dt, ro.status
    )
    return BaselineResult(sc, [row_p, row_l], pr, ro, gains, pushes, _duration(sc))


def preview_max_violation(
    sc: Scenario, *, dt: float = 0.005, preview: float = 1.6, Qe: float = 1.0, R: float = 1e-6
) -> float:
    """Largest ZMP violation (m) of preview control alone on ``sc`` (no LMPC run)."""
    pr, timeline, _ = _preview_run(sc, _gains(sc, dt, preview, Qe, R))
    keep = pr.t > 1e-12
    v = zmp_violation(timeline, pr.t[keep], pr.zmp[keep])
    return float(v.max()) if len(v) else 0.0


def smallest_overshooting_push(
    sc: Scenario,
    *,
    direction: Sequence[float] = (0.0, 1.0),
    window: int | None = None,
    hi: float = 1.0,
    tol: float = 1e-4,
    threshold: float = OUTSIDE_TOL,
    **preview_kw: float,
) -> float:
    """Smallest velocity push (m/s) along ``direction`` that makes preview control leave the support.

    Bisection on the push magnitude ``s`` in ``[0, hi]`` of ``s * direction``
    (at ``window``, default the scenario's first push window) until the
    bracket is narrower than ``tol``; the violation is nondecreasing in ``s``
    for the linear closed loop once the push dominates.  Returns the upper end
    of the final bracket (a push that does overshoot), 0.0 if the unpushed
    walk already overshoots, and ``nan`` if even ``hi`` does not.
    """
    d = np.asarray(direction, dtype=float)

    def over(s: float) -> bool:
        return preview_max_violation(with_push(sc, s * d, window), **preview_kw) > threshold

    if over(0.0):
        return 0.0
    if not over(hi):
        return math.nan
    lo = 0.0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if over(mid):
            hi = mid
        else:
            lo = mid
    return float(hi)


# ------------------------------------------------------------------ output


def write_baseline(result: BaselineResult, folder: str | Path) -> list[Path]:
    """Write ``baseline.csv``, ``preview_trajectory.csv`` and ``figures/baseline.png``.

    Returns
    -------
    list of Path
        The three files, in that order.
    """
    folder = Path(folder)
    return [
        write_csv(folder / "baseline.csv", result.table()),
        write_csv(folder / "preview_trajectory.csv", result.preview_table()),
        fig_baseline(result, folder / "figures" / "baseline.png"),
    ]


def fig_baseline(result: BaselineResult, path: str | Path) -> Path:
    """ZMP y and x against time for both controllers, support extent shaded, pushes marked.

    A third panel shows the distance of the ZMP outside the support polygon.
    The y limits of the ZMP panels are held near the support extent; a peak
    beyond them is written on the panel.
    """
    pr, ro, sc = result.preview, result.lmpc, result.scenario
    tl = ro.timeline
    tr = ro.trajectory
    t_l = np.asarray(tr["t"], dtype=float)
    z_l = np.column_stack([tr["zmp_x"], tr["zmp_y"]]) if len(t_l) else np.zeros((0, 2))
    bounds = support_bounds(tl, pr.t)
    fig = Figure(figsize=(11.0, 7.5), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True, height_ratios=(3, 3, 2))
    c_prev, c_lmpc = "#d62728", "#1f77b4"
    for ax, (axis, col) in zip(axes[:2], (("y", 1), ("x", 0)), strict=True):
        lo_b, hi_b = bounds[:, 2 * col], bounds[:, 2 * col + 1]
        ax.fill_between(pr.t, lo_b, hi_b, step="post", color="0.88", lw=0, label="support extent")
        ax.plot(pr.t, pr.zmp_ref[:, col], color="0.35", lw=0.8, ls="--", label="ZMP reference")
        ax.plot(
            pr.t,
            pr.zmp[:, col],
            color=c_prev,
            lw=1.0,
            label=f"preview control ({result.gains.dt * 1e3:.0f} ms)",
        )
        if len(t_l):
            ax.plot(
                t_l,
                z_l[:, col],
                color=c_lmpc,
                lw=1.2,
                label=f"LMPC ({sc.sampling.control_dt * 1e3:.0f} ms)",
            )
        span = float(hi_b.max() - lo_b.min())
        ylo, yhi = float(lo_b.min()) - 0.25 * span - 0.05, float(hi_b.max()) + 0.25 * span + 0.05
        ax.set_ylim(ylo, yhi)
        for name, t_s, z_s in (
            ("preview", pr.t, pr.zmp[:, col]),
            ("LMPC", t_l, z_l[:, col] if len(t_l) else np.zeros(0)),
        ):
            if len(z_s) and (z_s.max() > yhi or z_s.min() < ylo):
                k = int(np.argmax(np.abs(z_s - np.clip(z_s, ylo, yhi))))
                ax.annotate(
                    f"{name} ZMP {axis} = {z_s[k]:.3f} m at {t_s[k]:.3f} s (off scale)",
                    xy=(t_s[k], float(np.clip(z_s[k], ylo, yhi))),
                    xytext=(-8, -12 if z_s[k] > yhi else 12),
                    textcoords="offset points",
                    ha="right",
                    fontsize=8,
                    color=c_prev if name == "preview" else c_lmpc,
                )
        ax.set_ylabel(f"ZMP {axis} (m)")
        ax.grid(True, lw=0.3, alpha=0.5)
    keep_p = pr.t > 1e-12
    v_p = zmp_violation(tl, pr.t[keep_p], pr.zmp[keep_p])
    axes[2].plot(pr.t[keep_p], v_p * 1e3, color=c_prev, lw=1.0, label="preview control")
    if len(t_l) > 1:
        keep_l = t_l > 1e-12
        axes[2].plot(
            t_l[keep_l],
            zmp_violation(tl, t_l[keep_l], z_l[keep_l]) * 1e3,
            color=c_lmpc,
            lw=1.2,
            label="LMPC",
        )
    axes[2].set_ylabel("ZMP outside\nsupport (mm)")
    axes[2].grid(True, lw=0.3, alpha=0.5)
    for ax in axes:
        for i, (t_p, jump) in enumerate(result.pushes):
            ax.axvline(
                t_p,
                color="k",
                ls=":",
                lw=1.0,
                label=f"push {jump[1, 0]:+.2f}, {jump[1, 1]:+.2f} m/s"
                if (i == 0 and ax is axes[0])
                else None,
            )
    if ro.status != "complete" and len(t_l):
        for ax in axes:
            ax.axvline(
                t_l[-1],
                color=c_lmpc,
                ls="-.",
                lw=0.8,
                label=f"LMPC {ro.status}" if ax is axes[0] else None,
            )
    handles, labels = axes[0].get_legend_handles_labels()
    axes[0].legend(
        handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False
    )
    axes[2].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    rp, rl = result.row("preview"), result.row("lmpc")
    axes[0].set_title(
        f"{sc.name}: ZMP preview control vs LMPC -- max ZMP outside support: "
        f"preview {rp.max_zmp_violation_m:.3g} m, LMPC {rl.max_zmp_violation_m:.2g} m"
    )
    axes[-1].set_xlabel("time (s)")
    return atomic_write(Path(path), lambda p: fig.savefig(p, format="png", dpi=120))


def scenario_baseline(sc: Scenario, ro: Rollout, folder: Path) -> list[str]:
    """The baseline a scenario asks for (``[baseline] preview_control``), written into ``folder``.

    Called by the runner once the reference rollout exists (its ``on_reference``
    hook); returns the run's messages.
    """
    if not sc.baseline.preview_control:
        return []
    b = sc.baseline
    res = preview_baseline(sc, ro, dt=b.dt, preview=b.preview, Qe=b.Qe, R=b.R)
    write_baseline(res, folder)
    pv, lm = res.row("preview"), res.row("lmpc")
    return [
        f"info: {sc.name}: baseline: preview control's ZMP leaves the support by up to {pv.max_zmp_violation_m:.3g} m, "
        f"LMPC's by {lm.max_zmp_violation_m:.3g} m"
    ]
