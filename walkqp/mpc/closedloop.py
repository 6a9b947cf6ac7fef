"""The receding-horizon loop: solve, apply the first control, measure, shift.

Steps (i)-(iii) of Section II: at each control instant build the window QP
from the measured state, solve it with any solver callable, apply the first
jerk of each axis over one control period with the exact A_k, B_k of (3), and
repeat.  Pushes add an instantaneous jump to the CoM velocity (and
acceleration) before the window they belong to.

For the ``fast`` scheme (III-E.1) the control period is the sub-interval dt:
at sub-step j of a regular interval the state estimate S~_0 at the interval's
start is obtained by integrating the measured state backwards with the j
jerks already applied (``S~_0 = f(S_j, -U*)``, eta = 0), and those jerks are
fixed by equality rows (16c).

The formulation has no capturability constraint, so the CoM can diverge while
every QP stays feasible: the rollout ends with status ``fall`` when the CoM's
ground projection leaves the support polygon by more than
``run.fall_distance``.  An infeasible QP ends it with ``infeasible``.

With automatic footstep placement (``mpc.footsteps = "free"``,
:mod:`walkqp.mpc.freesteps`) the windows come from a
:class:`walkqp.mpc.freesteps.FreeStepBuilder`, and a free step becomes fixed at
its touchdown: when the control period that is applied ends at or after the
landing time of a step variable of the window, the foot is placed where that
window's solution puts it (the last plan before landing), and every later
window sees it as a placed foot.  The rollout records each step's placed and
first planned position (:attr:`Rollout.footsteps`), and its timeline is the
walk's: the polygons of the placed feet.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace

import numpy as np

from walkqp.mpc.footplan import Foot
from walkqp.mpc.freesteps import FreeStepBuilder, planned_feet
from walkqp.mpc.gait import Phase, Polygon, Timeline, build_timeline
from walkqp.mpc.model import step, transition, zmp
from walkqp.mpc.qp import WindowQP
from walkqp.mpc.sampling import SamplingError, SamplingScheme
from walkqp.mpc.scenario import Scenario
from walkqp.mpc.window import WindowBuilder

#: Columns of :attr:`Rollout.trajectory` (and of the exported trajectory.csv).
TRAJECTORY_COLUMNS = (
    "t",
    "com_x",
    "com_y",
    "com_vx",
    "com_vy",
    "com_ax",
    "com_ay",
    "zmp_x",
    "zmp_y",
    "support",
)


@dataclass
class StepResult:
    """What a solver callable returns for one window."""

    x: np.ndarray | None
    status: str = "optimal"
    active: np.ndarray | None = None
    reason: str = ""


WindowSolver = Callable[[WindowQP], "StepResult | np.ndarray | None"]


def quadprog_solver(qp: WindowQP) -> StepResult:
    """Exact dense reference solve with quadprog (Goldfarb-Idnani dual method).

    quadprog solves ``min 1/2 x'Gx - a'x s.t. C'x >= b`` with the first
    ``meq`` rows equalities, so ``C = [A; -G]'`` and ``b = [b; -h]``.
    The active rows returned are quadprog's final active set (inequalities only).
    """
    import quadprog

    C = -qp.G
    bb = -qp.h
    meq = 0
    if qp.A is not None:
        C = np.vstack([qp.A, C])
        bb = np.concatenate([qp.b, bb])
        meq = qp.A.shape[0]
    try:
        x, _f, _xu, _it, _lag, iact = quadprog.solve_qp(
            qp.P, -qp.q, np.ascontiguousarray(C.T), bb, meq
        )
    except ValueError as exc:
        msg = str(exc)
        status = "infeasible" if "inconsistent" in msg else "error"
        return StepResult(None, status, None, msg)
    act = np.sort(iact[iact > 0] - 1 - meq)
    return StepResult(x, "optimal", act[act >= 0].astype(int))


@dataclass
class WindowRecord:
    """One recorded window of a rollout."""

    qp: WindowQP
    x: np.ndarray | None
    status: str
    active: np.ndarray | None
    reason: str = ""


@dataclass
class Rollout:
    """Result of a closed-loop run.

    ``trajectory`` has one row per control period (settling included) with
    columns t, com_{x,y}, com_v{x,y}, com_a{x,y}, zmp_{x,y}, support.
    ``windows`` holds the recorded windows only (index 0 = first recorded);
    ``prime`` is the last settling window (index -1), the one a warm or hot
    start of window 0 would come from.  ``footsteps`` (free footsteps only):
    one row per step that entered a preview, with columns :data:`FOOTSTEP_COLUMNS`
    (``x``, ``y`` the placed position, NaN if it never landed; ``planned_x``,
    ``planned_y`` the first plan of it, with the window that made it).
    """

    scenario: Scenario
    timeline: Timeline
    builder: WindowBuilder | FreeStepBuilder
    windows: list[WindowRecord] = field(default_factory=list)
    trajectory: dict[str, list] = field(default_factory=dict)
    status: str = "complete"
    message: str = ""
    build_times: list[float] = field(default_factory=list)
    prime: WindowRecord | None = None
    footsteps: list[dict] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.status == "complete"


def _as_result(r: StepResult | np.ndarray | None) -> StepResult:
    if isinstance(r, StepResult):
        return r
    if r is None:
        return StepResult(None, "failed", None, "solver returned no solution")
    return StepResult(np.asarray(r, float))


def backward_estimate(state: np.ndarray, applied: np.ndarray, dt: float) -> np.ndarray:
    """S~_0 = f(S_j, -U*): undo the ``applied`` (j, 2) jerks of length ``dt`` (16)."""
    _, B = transition(dt)
    Ainv, _ = transition(-dt)  # A(T)^-1 = A(-T): integrating backwards in time
    s = np.array(state, float)
    for u in applied[::-1]:
        s = Ainv @ (s - np.multiply.outer(B, u))
    return s


def initial_state(builder: WindowBuilder) -> np.ndarray:
    """At rest above the centre of the initial double support."""
    s = np.zeros((3, 2))
    s[0] = builder.timeline.phases[0].polygon.centre
    return s


def make_builder(sc: Scenario) -> WindowBuilder | FreeStepBuilder:
    """Timeline, sampling scheme and window builder of a scenario (free footsteps: its own)."""
    tl = build_timeline(sc)
    scheme = SamplingScheme(sc.sampling, sc.mpc.preview, tl)
    if sc.mpc.footsteps == "free":
        return FreeStepBuilder(sc, tl, scheme)
    return WindowBuilder(sc, tl, scheme)


#: Columns of :attr:`Rollout.footsteps`.
FOOTSTEP_COLUMNS = ("step", "side", "x", "y", "yaw", "planned_x", "planned_y", "planned_window")


class _Touchdown:
    """The free steps of a rollout: placed at touchdown from the last plan before it."""

    def __init__(self, builder: FreeStepBuilder) -> None:
        self.builder = builder
        self.plan = builder.plan
        self.placed: dict[int, Foot] = self.plan.initial_feet()
        self.first: dict[int, tuple[np.ndarray, int]] = {}

    def after(self, qp: WindowQP, x: np.ndarray, t_end: float) -> None:
        """Record the plan of ``qp``'s solution; place the steps landing by ``t_end``."""
        for f, xy in planned_feet(qp, x).items():
            self.first.setdefault(f, (xy, qp.index))
            if self.plan.t_land[f] <= t_end + 1e-9 and f not in self.placed:
                self.placed[f] = Foot(
                    f, self.plan.side[f], float(xy[0]), float(xy[1]), self.plan.yaw(f)
                )

    def support(self, t: float) -> Polygon | None:
        """The support polygon at instant t (of the placed feet)."""
        return self.plan.support_polygon(t, self.placed)

    def table(self) -> list[dict]:
        rows = []
        for f in sorted(set(self.first) | set(self.placed)):
            p = self.placed.get(f)
            xy, w = self.first.get(f, (np.full(2, np.nan), -1))
            rows.append(
                {
                    "step": f,
                    "side": self.plan.side[f],
                    "x": p.x if p else float("nan"),
                    "y": p.y if p else float("nan"),
                    "yaw": p.yaw if p else self.plan.yaw(f),
                    "planned_x": float(xy[0]),
                    "planned_y": float(xy[1]),
                    "planned_window": int(w),
                }
            )
        return rows

    def timeline(self) -> Timeline:
        """The walk's timeline: the placed feet at their positions, their phases' polygons."""
        tl, plan, placed = self.plan.timeline, self.plan, self.placed
        names = {f.name for f in fields(tl.feet[0])} if tl.feet else set()
        feet = []
        for f in tl.feet:
            p = placed.get(f.index)
            if p is None:
                feet.append(f)
                continue
            change = {"x": p.x, "y": p.y}
            if "yaw" in names:
                change["yaw"] = p.yaw
            feet.append(replace(f, **change))
        phases: list[Phase] = []
        for ph in tl.phases:
            if all(i in placed for i in ph.feet):
                if ph.kind == "double":
                    poly = plan.hull(placed[min(ph.feet)], placed[max(ph.feet)])
                else:
                    poly = plan.foot_polygon(placed[ph.feet[0]])
                ph = replace(ph, polygon=poly)
            phases.append(ph)
        return Timeline(tuple(feet), tuple(phases), tl.ends)


def rollout(
    sc: Scenario,
    solver: WindowSolver = quadprog_solver,
    *,
    builder: WindowBuilder | None = None,
    keep_qps: bool = True,
    on_window: Callable[[WindowRecord], None] | None = None,
) -> Rollout:
    """Run the receding-horizon loop of a scenario with ``solver``.

    ``settle_windows`` windows are simulated first and not recorded; then
    ``run.windows`` windows are recorded.  Pushes are indexed by recorded window.
    """
    import time

    builder = builder or make_builder(sc)
    builder.precompute_all()  # sequences, row tables, window frames: no first use in build_times
    out = Rollout(sc, builder.timeline, builder)
    traj: dict[str, list] = {k: [] for k in TRAJECTORY_COLUMNS}
    out.trajectory = traj
    h, g = sc.robot.com_height, sc.robot.gravity
    dt = sc.sampling.control_dt
    sub = builder.scheme.substeps
    pushes = {p.window: p for p in sc.pushes}
    state = initial_state(builder)
    applied = np.zeros((0, 2))
    settle = sc.settle_windows
    free = _Touchdown(builder) if isinstance(builder, FreeStepBuilder) else None

    def record_state(t: float) -> None:
        z = zmp(state, h, g)
        for k, v in zip(
            ("t", "com_x", "com_y", "com_vx", "com_vy", "com_ax", "com_ay", "zmp_x", "zmp_y"),
            (
                t,
                state[0, 0],
                state[0, 1],
                state[1, 0],
                state[1, 1],
                state[2, 0],
                state[2, 1],
                z[0],
                z[1],
            ),
            strict=True,
        ):
            traj[k].append(float(v))
        traj["support"].append(builder.timeline.phase_at(t).kind)

    for w in range(settle + sc.run.windows):
        t = w * dt
        rec = w - settle
        if rec in pushes:
            p = pushes[rec]
            state = state.copy()
            state[1] += p.velocity
            state[2] += p.acceleration
        j = w % sub
        if j == 0:
            applied = np.zeros((0, 2))
        t0 = t - j * dt
        name = f"{sc.name}_w{rec}"
        c0 = time.perf_counter()
        try:
            if sub > 1:
                qp = builder.build(
                    t0,
                    backward_estimate(state, applied, dt),
                    index=rec,
                    t_now=t,
                    fixed=applied,
                    name=name,
                )
            elif free is not None:
                qp = builder.build(t, state, free.placed, index=rec, name=name)
            else:
                qp = builder.build(t, state, index=rec, name=name)
        except SamplingError as exc:
            out.status, out.message = "infeasible", f"window {rec}: {exc}"
            break
        out.build_times.append(time.perf_counter() - c0)
        record_state(t)
        res = _as_result(solver(qp))
        ok = res.x is not None and res.status == "optimal" and bool(np.all(np.isfinite(res.x)))
        wr = WindowRecord(
            qp if (keep_qps or not ok) else None,
            res.x,
            res.status if ok else (res.status if res.status != "optimal" else "failed"),
            res.active,
            res.reason,
        )
        if rec >= 0:
            out.windows.append(wr)
            if on_window is not None:
                on_window(wr)
        elif rec == -1:
            out.prime = wr
        if not ok:
            out.status = "infeasible" if res.status == "infeasible" else "solver_error"
            out.message = f"window {rec} (t = {t:.3f} s): {res.status}" + (
                f": {res.reason}" if res.reason else ""
            )
            break
        N = qp.layout.n_samples
        u = np.array([res.x[j], res.x[N + j]])
        applied = np.vstack([applied, u])
        state = step(state, u, dt)
        if free is not None:
            free.after(qp, res.x, t + dt)
            support = free.support(t + dt)
        else:
            support = builder.timeline.phase_at(t + dt).polygon
        off = float(support.distance_outside(state[0])) if support is not None else 0.0
        if off > sc.run.fall_distance:
            out.status = "fall"
            out.message = f"window {rec} (t = {t + dt:.3f} s): the CoM is {off:.3f} m outside the support polygon"
            if rec >= 0:
                out.windows[-1].status = "fall"
            break
    else:
        record_state((settle + sc.run.windows) * dt)
    if free is not None:
        out.footsteps = free.table()
        out.timeline = free.timeline()
    return out
