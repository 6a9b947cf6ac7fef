"""Automatic footstep placement: the window QP of Herdt et al. (2010).

Herdt, Diedam, Wieber, Dimitrov, Mombaur and Diehl, "Online walking motion
generation with automatic footstep placement", Advanced Robotics 24 (2010),
as jrl-walkgen's ``ZMPVelocityReferencedQP`` runs it.  The support timing is
predefined (a4: the phases of :func:`walkqp.mpc.gait.build_timeline`), the
positions of the next m_f footsteps in the preview are variables, and the
orientation of each foot is fixed before the QP from the reference angular
velocity: a foot landing at t_j has yaw ``theta_j = yaw_rate_ref * t_j``, so
every constraint stays linear.

Variables (both axes)::

    x = [U^x; U^y; F^x; F^y]        (2N + 2 m_f)

with U the CoM jerks of the window (as in (12), so ``U = x[:2N]``) and F the
positions of the free footsteps, in landing order.  Per axis, with the
predictions of eq. (7)-(8) ``S_dot = Pvs x_hat + Pvu U``, ``Z = Pzs x_hat + Pzu U``
and the foot centre of each sample ``U_c f_c + U_f F`` (``U_f`` (N, m_f)
selects the free foot of a sample, ``U_c f_c`` is the centre of a placed
foot and is 0 on the samples of a free foot), the objective is (Herdt et al.,
eq. 14-17, the jerk weight normalised to 1)::

    1/2 |U|^2 + alpha/2 |S_dot - V_ref|^2 + beta/2 |Z - U_c f_c - U_f F|^2
  = 1/2 x' P x + q' x + const

    P_a = [[I + alpha Pvu'Pvu + beta Pzu'Pzu,  -beta Pzu' U_f],
           [-beta U_f' Pzu,                      beta U_f' U_f]]        (per axis)
    q_a = [alpha Pvu'(Pvs x_hat - V_ref) + beta Pzu'(Pzs x_hat - U_c f_c);
           -beta U_f'(Pzs x_hat - U_c f_c)]

V_ref at t_k is ``velocity_ref`` rotated by the reference heading
``yaw_rate_ref * t_k``.  P is positive definite: ``x'Px = 0`` forces U = 0,
then ``U_f F = 0``, and U_f has full column rank (every free foot carries at
least one sample).

Which polygon holds each sample (the double-support rule).  A sample of a
single support on foot f lies in the rectangle of f.  A sample of a double
support lies in the convex hull of the two feet only when both are on the
ground already (placed); otherwise in the rectangle of the foot that has just
landed (the foot in support for the next single support), and its ZMP
reference is that foot's centre (the initial double support's reference is
the middle of the two feet).  This is jrl-walkgen's rule (the hull only when
both feet are fixed, RelativeFeetInequalities) made to fit a predefined double
support time; it keeps every row linear in (U, F).  With ``a`` the rotated
unit normal and ``b`` the offset of an edge of the foot rectangle about its
centre (``a = R(theta_f) n``), a row on sample k is::

    a . (z_k - f) <= b        i.e.  [a_x Pzu_k, a_y Pzu_k, -a_x e_j, -a_y e_j] x
                                         <= b - a . Pzs_k x_hat       (f = F_j free)
                                    [a_x Pzu_k, a_y Pzu_k, 0, 0] x
                                         <= b + a . f - a . Pzs_k x_hat  (f placed)

Kinematic rows (reachability).  Each free foot j lies in the ``reach``
polygon K of its side, written in the frame of the foot p it steps from (the
stance foot of the single support that ends with its landing), rotated by
that foot's yaw: for each edge (n_e, b_e) of K, ``(R(theta_p) n_e) . (F_j -
f_p) <= b_e``.  K's lowest edge is the minimum lateral distance between the
feet (0.2 m in jrl-walkgen).

Row order: the ZMP rows sample by sample (edge by edge), then the kinematic
rows step by step.  The layout (:class:`walkqp.mpc.qp.WindowLayout`) maps
every row: ``row_kind`` (ROW_ZMP / ROW_STEP), ``row_foot`` (the foot of the
polygon, -1 for a hull; the step of a kinematic row), ``row_sample`` (for a
kinematic row, the first sample of its step), ``row_edge``; ``step_foot``
gives the foot id of each step variable and ``placed`` the feet on the
ground.  Only the ``constant`` sampling scheme is supported (the scenario
checks it).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from walkqp.mpc.gait import Polygon, Timeline, foot_corners, polygon_from_points
from walkqp.mpc.model import Prediction
from walkqp.mpc.qp import WindowLayout, WindowQP
from walkqp.mpc.sampling import SamplingScheme
from walkqp.mpc.scenario import Scenario
from walkqp.mpc.window import SamplingData, precompute

ROW_ZMP, ROW_STEP = 0, 1


@dataclass(frozen=True)
class Foot:
    """A foot on the ground: its id in the timeline, side, centre (m) and yaw (rad)."""

    id: int
    side: str
    x: float
    y: float
    yaw: float

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x, self.y])


def rotation(yaw: float) -> np.ndarray:
    """R(theta), the 2-D rotation by ``yaw`` radians."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def reach_polygon(points: tuple[tuple[float, float], ...], side: str) -> Polygon:
    """The reachability polygon of a ``side`` foot in the frame of the foot it steps from.

    ``points`` are the vertices for a left foot (``mpc.reach``); a right foot's
    polygon is their mirror ``(x, -y)``.
    """
    pts = np.array(points, dtype=float)
    if side == "right":
        pts[:, 1] = -pts[:, 1]
    return polygon_from_points(pts, pts.mean(axis=0))


@dataclass(frozen=True)
class FreeStepData:
    """The precomputation of one (sampling sequence, step pattern) of free-step windows.

    Attributes
    ----------
    sampling_id : the id of this Hessian (one per sequence and pattern ``select``).
    intervals, pred : the sequence {T_k} and its predictions (eq. 7-8).
    select : (N, m_f) U_f, 1 where sample k is on free foot j.
    H : (2N + 2 m_f) square, the P of the module docstring.
    chol, chol_inv, Hinv : its lower Cholesky factor L, L^-1 and H^-1.
    Pzu_inv, Pzu_inv_Pzs : for U0 = Pzu^-1 (Z^f - Pzs x_hat) (eq. 14).
    alpha, beta, com_height, gravity : the weights and the model's h and g.
    """

    sampling_id: int
    intervals: np.ndarray
    pred: Prediction
    select: np.ndarray
    H: np.ndarray
    chol: np.ndarray
    chol_inv: np.ndarray
    Hinv: np.ndarray
    Pzu_inv: np.ndarray
    Pzu_inv_Pzs: np.ndarray
    alpha: float
    beta: float
    com_height: float
    gravity: float

    @property
    def N(self) -> int:
        return int(self.intervals.shape[0])

    @property
    def n_steps(self) -> int:
        return int(self.select.shape[1])


def free_hessian(pred: Prediction, select: np.ndarray, alpha: float, beta: float) -> np.ndarray:
    """P of the module docstring for x = [U^x, U^y, F^x, F^y]."""
    N, m = select.shape
    H11 = np.eye(N) + alpha * pred.Pvu.T @ pred.Pvu + beta * pred.Pzu.T @ pred.Pzu
    H12 = -beta * pred.Pzu.T @ select
    H22 = beta * select.T @ select
    P = np.zeros((2 * N + 2 * m, 2 * N + 2 * m))
    for a in range(2):
        u = slice(a * N, (a + 1) * N)
        f = slice(2 * N + a * m, 2 * N + (a + 1) * m)
        P[u, u], P[u, f], P[f, u], P[f, f] = H11, H12, H12.T, H22
    return (P + P.T) / 2


def free_data(
    sampling_id: int, base: SamplingData, select: np.ndarray, alpha: float, beta: float
) -> FreeStepData:
    """The :class:`FreeStepData` of a sequence's ``base`` data and a step pattern."""
    H = free_hessian(base.pred, select, alpha, beta)
    L = np.linalg.cholesky(H)
    n = H.shape[0]
    Linv = scipy.linalg.solve_triangular(L, np.eye(n), lower=True)
    return FreeStepData(
        sampling_id=sampling_id,
        intervals=base.intervals,
        pred=base.pred,
        select=select,
        H=H,
        chol=L,
        chol_inv=Linv,
        Hinv=Linv.T @ Linv,
        Pzu_inv=base.Pzu_inv,
        Pzu_inv_Pzs=base.Pzu_inv_Pzs,
        alpha=float(alpha),
        beta=float(beta),
        com_height=base.com_height,
        gravity=base.gravity,
    )


class FreeStepPlan:
    """Timing, sides, yaws and polygons of a free-footstep walk (a window's ``geometry``).

    The phases, their times and the foot ids come from the scenario's timeline
    (a4); the positions there are ignored except those of the two initial feet.
    ``prev_of[f]`` is the foot that foot f steps from (the stance foot of the
    single support that ends with its landing).
    """

    def __init__(self, sc: Scenario, timeline: Timeline) -> None:
        r = sc.robot
        self.timeline = timeline
        length, width = r.foot_length - 2 * r.margin, r.foot_width - 2 * r.margin
        self.foot = polygon_from_points(foot_corners(0.0, 0.0, length, width), np.zeros(2))
        self.reach = {s: reach_polygon(sc.mpc.reach, s) for s in ("left", "right")}
        self.yaw_rate = float(sc.mpc.yaw_rate_ref)
        self.velocity = np.asarray(sc.mpc.velocity_ref, dtype=float)
        self.side = {f.index: f.side for f in timeline.feet}
        self.t_land = {f.index: f.t_start for f in timeline.feet}
        self.prev_of: dict[int, int] = {}
        ph = timeline.phases
        for p in range(len(ph) - 1):
            if ph[p].kind != "double" and ph[p + 1].kind == "double":
                self.prev_of[max(ph[p + 1].feet)] = ph[p].feet[0]

    def yaw(self, foot: int) -> float:
        """theta_f = yaw_rate_ref * (landing time of f): fixed before any QP."""
        return self.yaw_rate * self.t_land[foot]

    def initial_feet(self) -> dict[int, Foot]:
        """The two feet the walk starts on (placed from the start)."""
        return {
            f.index: Foot(f.index, f.side, f.x, f.y, 0.0)
            for f in self.timeline.feet
            if f.t_start <= 0.0
        }

    def foot_polygon(self, f: Foot) -> Polygon:
        """The rectangle of a placed foot, rotated by its yaw, in world coordinates.

        Edge j is edge j of the local rectangle (normal ``R n_j``), whatever the yaw.
        """
        R = rotation(f.yaw)
        normals = self.foot.normals @ R.T
        return Polygon(
            normals,
            self.foot.offsets + normals @ f.position,
            self.foot.vertices @ R.T + f.position,
            f.position,
        )

    def hull(self, a: Foot, b: Foot) -> Polygon:
        """Convex hull of two placed feet (a double support with both on the ground)."""
        pa, pb = self.foot_polygon(a), self.foot_polygon(b)
        return polygon_from_points(
            np.vstack([pa.vertices, pb.vertices]), (a.position + b.position) / 2
        )

    def support(self, phase: int, placed: Collection[int]) -> tuple[int, int, int]:
        """(polygon foot, reference foot, other foot) of a sample in ``phase``.

        A single support: (f, f, -1).  A double support with both feet placed:
        (-1, landed foot, other) (its hull; the initial one's reference is the
        middle, returned as reference -1); otherwise (landed, landed, -1).
        ``placed``: the ids of the feet on the ground.
        """
        ph = self.timeline.phases[phase]
        if ph.kind != "double":
            return ph.feet[0], ph.feet[0], -1
        a, b = min(ph.feet), max(ph.feet)
        if a in placed and b in placed:
            return -1, (-1 if phase == 0 else b), a
        return b, b, -1

    def support_polygon(self, t: float, placed: Mapping[int, Foot]) -> Polygon | None:
        """The polygon of the support at instant t, or None when a free foot is not placed."""
        ph = self.timeline.phase_at(t)
        poly, _ref, other = self.support(ph.index, placed)
        if poly == -1:
            return self.hull(placed[other], placed[max(ph.feet)])
        return self.foot_polygon(placed[poly]) if poly in placed else None


@dataclass(frozen=True)
class WindowPattern:
    """What a free-step window at a time t0 shares with every window at t0 with the same
    feet on the ground: see :meth:`FreeStepBuilder.pattern`."""

    sampling_id: int
    data: SamplingData
    free_data: FreeStepData
    times: np.ndarray
    phase: np.ndarray
    supports: tuple[tuple[int, int, int], ...]
    free: tuple[int, ...]
    vref: np.ndarray
    kinds: tuple[str, ...]


class FreeStepBuilder:
    """Builds the windows of a free-footstep scenario (see the module docstring).

    Parameters
    ----------
    scenario, timeline, scheme : as for :class:`walkqp.mpc.window.WindowBuilder`
        (the timeline gives the predefined timing and foot ids only).

    A window depends on the feet already placed: :meth:`build` takes them, and
    the window records them (``layout.placed``) so that :meth:`rebuild` makes
    it again.  Per sampling sequence the :class:`SamplingData` is computed
    once, and per (sequence, pattern of step samples) the Hessian and its
    factors (:class:`FreeStepData`).
    """

    def __init__(self, scenario: Scenario, timeline: Timeline, scheme: SamplingScheme) -> None:
        self.scenario = scenario
        self.timeline = timeline
        self.scheme = scheme
        self.plan = FreeStepPlan(scenario, timeline)
        self.geometry = self.plan
        self._base: dict[int, SamplingData] = {}
        self._free: dict[tuple[int, bytes], FreeStepData] = {}
        self._hulls: dict[tuple, Polygon] = {}
        self._rotated: dict[float, np.ndarray] = {}
        self._patterns: dict[tuple, WindowPattern] = {}

    def data(self, sampling_id: int) -> SamplingData:
        d = self._base.get(sampling_id)
        if d is None:
            d = self._base[sampling_id] = precompute(
                sampling_id, self.scheme.intervals_of(sampling_id), self.scenario
            )
        return d

    def window_times(self) -> list[tuple[float, float | None]]:
        sc = self.scenario
        dt = sc.sampling.control_dt
        return [(w * dt, None) for w in range(sc.settle_windows + sc.run.windows)]

    def precompute_all(self, windows: list[tuple[float, float | None]] | None = None) -> int:
        """Everything state-independent of every window of the rollout, before the loop.

        The sampling data, and the window pattern with its Hessian (:meth:`pattern`):
        which feet are on the ground at t depends on the timing only (a step is
        placed at its touchdown, ``t_land <= t``), not on where they are.
        """
        for t0, _ in self.window_times() if windows is None else windows:
            self.pattern(t0, self.landed(t0))
        return len(self._base)

    def landed(self, t: float) -> frozenset[int]:
        """Ids of the feet on the ground at window time t (touchdown at ``t_land <= t``)."""
        return frozenset(f for f, tl in self.plan.t_land.items() if tl <= t + 1e-9)

    @property
    def n_precomputed(self) -> int:
        return len(self._base)

    def zmp_reference(self, times: np.ndarray) -> np.ndarray:
        """The nominal plan's polygon centres (what a fixed-plan baseline would track)."""
        return np.array([p.polygon.centre for p in self.timeline.phases])[
            self.timeline.phase_index(times)
        ]

    def _hull(self, a: Foot, b: Foot) -> Polygon:
        key = (a, b)
        h = self._hulls.get(key)
        if h is None:
            if len(self._hulls) > 256:
                self._hulls.clear()
            h = self._hulls[key] = self.plan.hull(a, b)
        return h

    def _local(self, yaw: float) -> np.ndarray:
        """The foot rectangle's unit normals rotated by ``yaw`` (edge j stays edge j)."""
        a = self._rotated.get(yaw)
        if a is None:
            a = self._rotated[yaw] = self.plan.foot.normals @ rotation(yaw).T
        return a

    def pattern(self, t0: float, placed_ids: frozenset[int]) -> WindowPattern:
        """The state- and position-independent part of the window at ``t0`` (cached).

        Sampling sequence, sample times and phases, each sample's support (polygon
        foot, reference foot, other foot: :meth:`FreeStepPlan.support`), the free
        steps, U_f and the :class:`FreeStepData` of its Hessian.
        """
        key = (t0, placed_ids)
        pat = self._patterns.get(key)
        if pat is not None:
            return pat
        plan = self.plan
        sid = self.scheme.sequence(t0)[0]
        d = self.data(sid)
        N = d.N
        times = t0 + np.cumsum(d.intervals)
        phase = np.asarray(plan.timeline.phase_index(times), dtype=int)
        supports = tuple(plan.support(int(p), placed_ids) for p in phase)
        free: list[int] = []
        for poly, _ref, _o in supports:
            if poly >= 0 and poly not in placed_ids and poly not in free:
                free.append(poly)
        var = {f: j for j, f in enumerate(free)}
        select = np.zeros((N, len(free)))
        for k, (_poly, rf, _other) in enumerate(supports):
            if rf in var:
                select[k, var[rf]] = 1.0
        hkey = (sid, select.tobytes())
        fd = self._free.get(hkey)
        if fd is None:
            fd = self._free[hkey] = free_data(
                len(self._free), d, select, self.scenario.mpc.alpha, self.scenario.mpc.beta
            )
        ang = plan.yaw_rate * times
        v = plan.velocity
        vref = np.column_stack(
            [np.cos(ang) * v[0] - np.sin(ang) * v[1], np.sin(ang) * v[0] + np.cos(ang) * v[1]]
        )
        pat = WindowPattern(
            sampling_id=sid,
            data=d,
            free_data=fd,
            times=times,
            phase=phase,
            supports=supports,
            free=tuple(free),
            vref=vref,
            kinds=tuple(plan.timeline.phases[int(p)].kind for p in phase),
        )
        if len(self._patterns) >= 4096:
            del self._patterns[next(iter(self._patterns))]
        self._patterns[key] = pat
        return pat

    def build(
        self,
        t0: float,
        state: np.ndarray,
        placed: Mapping[int, Foot] | None = None,
        *,
        index: int = 0,
        name: str = "",
        **_ignored: object,
    ) -> WindowQP:
        """The window at ``t0`` from ``state`` (3, 2) with the feet ``placed`` on the ground.

        ``placed`` defaults to the two initial feet.  Rows and objective as in
        the module docstring.
        """
        plan = self.plan
        placed = plan.initial_feet() if placed is None else dict(placed)
        state = np.array(state, dtype=float)
        if state.shape != (3, 2):
            raise ValueError(f"state: shape {state.shape}, expected (3, 2)")
        pat = self.pattern(t0, frozenset(placed))
        d, fd = pat.data, pat.free_data
        pred, N = d.pred, d.N
        free, phases = pat.free, plan.timeline.phases
        m = len(free)
        var = {f: j for j, f in enumerate(free)}
        n = 2 * N + 2 * m
        ref = np.zeros((N, 2))
        # per sample: normals, offsets (about the origin for placed polygons, about
        # the foot centre for a free foot) and the free step of the polygon (-1)
        A_l, b_l, v_l, poly_l = [], [], [], []
        for k, (poly, rf, other) in enumerate(pat.supports):
            if rf >= 0 and rf not in var:
                ref[k] = placed[rf].position
            elif rf < 0:  # the initial double support: the middle of the two feet
                ph = phases[int(pat.phase[k])]
                ref[k] = (placed[ph.feet[0]].position + placed[ph.feet[1]].position) / 2
            if poly == -1:
                pg = self._hull(placed[other], placed[max(phases[int(pat.phase[k])].feet)])
                a, b, j = pg.normals, pg.offsets, -1
            elif poly in placed:
                f = placed[poly]
                a = self._local(f.yaw)
                a, b, j = a, plan.foot.offsets + a @ f.position, -1
            else:
                a, b, j = self._local(plan.yaw(poly)), plan.foot.offsets, var[poly]
            A_l.append(a)
            b_l.append(b)
            v_l.append(j)
            poly_l.append(poly)
        per_sample = np.array([a.shape[0] for a in A_l], dtype=int)
        row_sample = np.repeat(np.arange(N), per_sample)
        normals = np.vstack(A_l)
        m_z = row_sample.shape[0]
        G_z = np.zeros((m_z, n))
        G_z[:, :N] = normals[:, :1] * pred.Pzu[row_sample]
        G_z[:, N : 2 * N] = normals[:, 1:] * pred.Pzu[row_sample]
        row_var = np.repeat(np.array(v_l, dtype=int), per_sample)
        fr = np.flatnonzero(row_var >= 0)
        G_z[fr, 2 * N + row_var[fr]] = -normals[fr, 0]
        G_z[fr, 2 * N + m + row_var[fr]] = -normals[fr, 1]
        Z0 = pred.Pzs @ state  # (N, 2)
        h_z = np.concatenate(b_l) - np.einsum("ij,ij->i", normals, Z0[row_sample])
        offsets = np.concatenate(([0], np.cumsum(per_sample)[:-1]))
        row_edge = np.arange(m_z) - offsets[row_sample]
        # kinematic rows, step by step
        k_rows, k_h, k_n, k_sample, k_foot, k_edge = [], [], [], [], [], []
        for j, f in enumerate(free):
            p = plan.prev_of[f]
            K = plan.reach[plan.side[f]]
            a = K.normals @ rotation(placed[p].yaw if p in placed else plan.yaw(p)).T
            c = a.shape[0]
            g = np.zeros((c, n))
            g[:, 2 * N + j] = a[:, 0]
            g[:, 2 * N + m + j] = a[:, 1]
            hk = K.offsets.copy()
            if p in placed:
                hk = hk + a @ placed[p].position
            elif p in var:
                g[:, 2 * N + var[p]] -= a[:, 0]
                g[:, 2 * N + m + var[p]] -= a[:, 1]
            else:
                raise ValueError(f"{name}: foot {f} steps from foot {p}, neither placed nor free")
            k_rows.append(g)
            k_h.append(hk)
            k_n.append(a)
            k_sample += [int(np.argmax(fd.select[:, j]))] * c
            k_foot += [f] * c
            k_edge += list(range(c))
        G = np.vstack([G_z, *k_rows])
        h = np.concatenate([h_z, *k_h])
        # gradient (module docstring)
        q = np.zeros(n)
        a_, b_ = fd.alpha, fd.beta
        ev = pred.Pvs @ state - pat.vref
        ez = Z0 - ref
        qU = a_ * pred.Pvu.T @ ev + b_ * pred.Pzu.T @ ez  # (N, 2)
        qF = -b_ * fd.select.T @ ez  # (m, 2)
        q[:N], q[N : 2 * N] = qU[:, 0], qU[:, 1]
        q[2 * N : 2 * N + m], q[2 * N + m :] = qF[:, 0], qF[:, 1]
        n_k = len(k_sample)
        placed_arr = np.array(
            [[f.id, f.x, f.y, f.yaw] for f in sorted(placed.values(), key=lambda f: f.id)]
        )
        layout = WindowLayout(
            intervals=d.intervals,
            sample_times=pat.times,
            rows_per_sample=per_sample,
            row_sample=np.concatenate([row_sample, np.asarray(k_sample, dtype=int)]),
            row_edge=np.concatenate([row_edge, np.asarray(k_edge, dtype=int)]),
            row_polygon=np.concatenate([pat.phase[row_sample], -np.ones(n_k, dtype=int)]),
            sample_phase=pat.kinds,
            sample_polygon=pat.phase,
            n_fixed=0,
            row_kind=np.concatenate(
                [np.full(m_z, ROW_ZMP, dtype=int), np.full(n_k, ROW_STEP, dtype=int)]
            ),
            row_foot=np.concatenate(
                [np.repeat(np.array(poly_l, dtype=int), per_sample), np.asarray(k_foot, dtype=int)]
            ),
            row_normal=np.vstack([normals, *k_n]),
            step_foot=tuple(free),
            placed=placed_arr,
            row_offsets=offsets.astype(int),
        )
        return WindowQP(
            P=fd.H,
            q=q,
            G=G,
            h=h,
            A=None,
            b=None,
            layout=layout,
            index=index,
            t=float(t0),
            state=state,
            sampling_id=fd.sampling_id,
            precomputed=fd,
            geometry=plan,
            name=name,
            structure=None,
        )

    def placed_of(self, qp: WindowQP) -> dict[int, Foot]:
        """The feet on the ground when ``qp`` was built (from ``layout.placed``)."""
        arr = qp.layout.placed
        if arr is None:
            raise ValueError(f"{qp.name}: not a free-footstep window (no layout.placed)")
        return {
            int(r[0]): Foot(
                int(r[0]), self.plan.side[int(r[0])], float(r[1]), float(r[2]), float(r[3])
            )
            for r in arr
        }

    def rebuild(self, qp: WindowQP, lazy_G: bool | None = None) -> WindowQP:
        """The window ``qp`` built again from its state and its placed feet."""
        return self.build(qp.t, qp.state, self.placed_of(qp), index=qp.index, name=qp.name)


def planned_feet(qp: WindowQP, x: np.ndarray) -> dict[int, np.ndarray]:
    """The free footsteps of a solution ``x`` of ``qp``: foot id -> (F^x_j, F^y_j)."""
    lay = qp.layout
    N, m = lay.n_samples, lay.n_steps
    return {
        f: np.array([float(x[2 * N + j]), float(x[2 * N + m + j])])
        for j, f in enumerate(lay.step_foot)
    }


def step_violation(qp: WindowQP, x: np.ndarray) -> float:
    """Largest violation (m) of the kinematic rows of ``qp`` at ``x`` (0 inside)."""
    kind = qp.layout.row_kind
    if kind is None or not np.any(kind == ROW_STEP):
        return 0.0
    rows = np.flatnonzero(kind == ROW_STEP)
    return float(max(0.0, np.max(qp.G[rows] @ x - qp.h[rows])))


def zmp_violation(qp: WindowQP, x: np.ndarray) -> float:
    """Largest violation (m) of the ZMP rows of ``qp`` at ``x`` (0 inside)."""
    kind = qp.layout.row_kind
    rows = np.arange(qp.n_ineq) if kind is None else np.flatnonzero(kind == ROW_ZMP)
    return float(max(0.0, np.max(qp.G[rows] @ x - qp.h[rows]))) if len(rows) else 0.0
