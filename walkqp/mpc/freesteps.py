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

The build (:meth:`FreeStepBuilder.build`) is split by what each part depends
on.  The timing (which feet are on the ground at t0: ``t_land <= t0``) fixes
the window's *pattern* (:meth:`FreeStepBuilder.pattern`, cached by t0 and
the placed ids, all found by ``precompute_all`` before the loop): the runs of
samples on one support, the free steps and U_f with the Hessian's factors,
the rotated normals of the free feet (their yaws are planned), the row index
(sample, edge, polygon, foot and kind of every row, for each edge count a
hull can have) and the layout of the kinematic rows.  Per window, with no
loop over the samples, only what depends on the state and on where the
placed feet are: their rotated rectangles ``b + a . f`` (and the hull of a
double support on two placed feet), the kinematic offsets from a placed
foot, h, q and the ZMP reference.  Nothing that depends on the state or on
the feet's positions is kept from one build to the next.  G is formed from
the row description (:func:`free_rows_G`), or deferred (``lazy_G``) for a
solver that reads the rows from the layout.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import partial

import numpy as np
import scipy.linalg

from walkqp.mpc.footplan import Foot, FreeStepPlan, rotation
from walkqp.mpc.freekernel import window_numbers, write_G
from walkqp.mpc.gait import Polygon, Timeline
from walkqp.mpc.lazy import Deferred, Template
from walkqp.mpc.model import Prediction
from walkqp.mpc.qp import WindowLayout, WindowQP
from walkqp.mpc.sampling import SamplingScheme
from walkqp.mpc.scenario import Scenario
from walkqp.mpc.window import SamplingData, precompute

ROW_ZMP, ROW_STEP = 0, 1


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
    Hb_inv, ZD, QZ, FD, ZF, FF : the tables of the structured solve
        (:mod:`walkqp.solver.freestruct`).  P is the same block for both axes,
        ``P = blockdiag(P_a, P_a)`` in the order [U^x, F^x, U^y, F^y]
        (:func:`free_hessian`; :func:`free_data` checks it), so with
        ``B = P_a^-1`` ((N + m_f) square, ``Hb_inv``) and a row written per axis
        as ``a_c E_c``, ``E_c = zmp_c [Pzu_{k_c}, 0] + e_{N+j+} - e_{N+j-}``:
        ``ZD = [Pzu 0] B`` (N, N + m_f), ``QZ = Pzu B_UU Pzu'`` (N, N),
        ``FD`` (m_f + 1, N + m_f) the step rows of B, ``ZF`` (N, m_f + 1) the
        step columns of ZD and ``FF`` (m_f + 1, m_f + 1) the step block of B,
        each with a zero row / column m_f (no step).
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
    Hb_inv: np.ndarray | None = None
    ZD: np.ndarray | None = None
    QZ: np.ndarray | None = None
    FD: np.ndarray | None = None
    ZF: np.ndarray | None = None
    FF: np.ndarray | None = None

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
    N, m = select.shape
    tables = axis_tables(H, base.pred.Pzu, m)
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
        **tables,
    )


def axis_tables(H: np.ndarray, Pzu: np.ndarray, m: int) -> dict[str, np.ndarray]:
    """The per-axis tables of the structured solve (``FreeStepData``: Hb_inv, ZD, QZ, FD, ZF, FF).

    With ``P = blockdiag(P_a, P_a)`` in the order [U^x, F^x, U^y, F^y] and
    ``B = P_a^-1``: ``ZD = [Pzu 0] B``, ``QZ = ZD_U Pzu'``, ``FD = B_F`` (the step
    rows of B), ``ZF = ZD_F``, ``FF = B_FF``, padded with a zero row / column for
    "no step".  Raises ValueError when H is not that block form (the axes coupled or
    weighted differently), which :func:`free_hessian` never builds.
    """
    N = Pzu.shape[0]
    ax = np.r_[0:N, 2 * N : 2 * N + m]
    ay = np.r_[N : 2 * N, 2 * N + m : 2 * N + 2 * m]
    Pa = H[np.ix_(ax, ax)]
    if not (np.array_equal(Pa, H[np.ix_(ay, ay)]) and not np.any(H[np.ix_(ax, ay)])):
        raise ValueError("the free-step Hessian is not the same block on both axes")
    La = np.linalg.cholesky(Pa)
    Lainv = scipy.linalg.solve_triangular(La, np.eye(N + m), lower=True)
    B = Lainv.T @ Lainv
    B = (B + B.T) / 2
    ZD = Pzu @ B[:N]
    FD = np.zeros((m + 1, N + m))
    FD[:m] = B[N:]
    ZF = np.zeros((N, m + 1))
    ZF[:, :m] = ZD[:, N:]
    FF = np.zeros((m + 1, m + 1))
    FF[:m, :m] = B[N:, N:]
    QZ = ZD[:, :N] @ Pzu.T
    return {
        "Hb_inv": np.ascontiguousarray(B),
        "ZD": np.ascontiguousarray(ZD),
        "QZ": np.ascontiguousarray((QZ + QZ.T) / 2),
        "FD": FD,
        "ZF": ZF,
        "FF": FF,
    }


RUN_PLACED, RUN_FREE, RUN_HULL = 0, 1, 2


@dataclass(frozen=True)
class SupportRun:
    """Consecutive samples of one phase of a window: one polygon, one ZMP reference.

    ``kind``: RUN_PLACED (the rectangle of the placed foot ``poly``), RUN_FREE (the
    rectangle of free step ``var``, normals ``normals`` rotated by its planned yaw,
    known before the QP) or RUN_HULL (the hull of the placed feet ``other`` and
    ``landed``).  ``ref``: the placed foot whose centre is the reference, -1 for the
    middle of ``feet`` (the initial double support), -2 for a free foot (the
    reference is ``U_f F``, the constant part 0).
    """

    k0: int
    length: int
    phase: int
    kind: int
    poly: int
    var: int
    ref: int
    other: int
    landed: int
    feet: tuple[int, ...]
    normals: np.ndarray | None


@dataclass(frozen=True)
class StepRows:
    """The kinematic rows of free step ``var`` (foot ``foot``), stepping from foot ``prev``:
    placed (its yaw is read per window) or free step ``prev_var`` (normals ``normals``
    rotated by its planned yaw)."""

    var: int
    foot: int
    prev: int
    prev_var: int
    reach: Polygon
    normals: np.ndarray | None


def _cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def small_hull(points: np.ndarray, centre: np.ndarray) -> Polygon:
    """:func:`walkqp.mpc.gait.polygon_from_points` of a few points (heading 0), without Qhull.

    Andrew's monotone chain gives the hull's vertices counterclockwise; the
    collinear filter, the normals, the offsets and the order of the edges (from
    the one whose normal is closest to +x) are those of ``polygon_from_points``,
    computed from the same vertex pairs, so the rows are the same numbers.  Two
    feet make 8 points: Qhull's set-up costs ~0.35 ms, this ~20 us.
    """
    pts = sorted(map(tuple, points.tolist()))
    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and _cross(lower[-2], lower[-1], p) <= 0.0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and _cross(upper[-2], upper[-1], p) <= 0.0:
            upper.pop()
        upper.append(p)
    verts_l = lower[:-1] + upper[:-1]
    n = len(verts_l)
    keep = []
    for i in range(n):
        a, b, c = verts_l[i - 1], verts_l[i], verts_l[(i + 1) % n]
        cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
        if abs(cross) > 1e-12:
            keep.append(b)
    # in Python floats, the operations of polygon_from_points in its order: the edge
    # normal (dy, -dx) over sqrt(dy^2 + dx^2), the offset n . v, the angle from +x
    p = len(keep)
    nrm, off, rel = [], [], []
    for i in range(p):
        v, w = keep[i], keep[(i + 1) % p]
        ex, ey = w[0] - v[0], w[1] - v[1]
        nx, ny = ey, -ex
        norm = math.sqrt(nx * nx + ny * ny)
        nx, ny = nx / norm, ny / norm
        nrm.append((nx, ny))
        off.append(nx * v[0] + ny * v[1])
        rel.append((math.atan2(ny, nx) + math.pi) % (2 * math.pi) - math.pi)
    first = min(range(p), key=lambda j: (round(abs(rel[j]), 9), rel[j] < 0))
    order = [(j + first) % p for j in range(p)]
    normals = np.array([nrm[j] for j in order])
    offsets = np.array([off[j] for j in order])
    verts = np.array([keep[j] for j in order])
    return Polygon(normals, offsets, verts, np.asarray(centre, float), 0.0)


@dataclass(frozen=True)
class RowIndex:
    """The row bookkeeping of a window given the number of edges of each run's polygon.

    ``gather`` picks each ZMP row's (normal, offset) from the table of the runs'
    polygons (run by run, edge by edge); the other arrays are the layout's
    (:class:`walkqp.mpc.qp.WindowLayout`), ``row_sample``/``row_var`` on the ZMP
    rows only, ``all_sample`` on every row.
    """

    run_len: np.ndarray
    per_sample: np.ndarray
    offsets: np.ndarray
    row_sample: np.ndarray
    row_var: np.ndarray
    gather: np.ndarray
    all_sample: np.ndarray
    row_edge: np.ndarray
    row_polygon: np.ndarray
    row_kind: np.ndarray
    row_foot: np.ndarray
    step_entries: tuple[np.ndarray, np.ndarray, np.ndarray]


def _step_entries(
    row_var: np.ndarray, steps: tuple[tuple[int, int, int], ...], N: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The entries of G in the step columns (:func:`free_rows_G`): flat index, source
    in the flattened normals, sign; ``steps`` is (j, p, c) per step (p = -1: placed)."""
    m_f = len(steps)
    n = 2 * N + 2 * m_f
    fr = np.flatnonzero(row_var >= 0)
    flat = [fr * n + 2 * N + row_var[fr], fr * n + 2 * N + m_f + row_var[fr]]
    src = [2 * fr, 2 * fr + 1]
    sign = [-np.ones(fr.shape[0]), -np.ones(fr.shape[0])]
    r0 = row_var.shape[0]
    for j, p, c in steps:
        rr = r0 + np.arange(c)
        cols = [(j, 1.0)] + ([(p, -1.0)] if p >= 0 else [])
        for col, sg in cols:
            flat += [rr * n + 2 * N + col, rr * n + 2 * N + m_f + col]
            src += [2 * rr, 2 * rr + 1]
            sign += [np.full(c, sg), np.full(c, sg)]
        r0 += c
    return np.concatenate(flat), np.concatenate(src), np.concatenate(sign)


def row_index(
    runs: tuple[SupportRun, ...] | list[SupportRun],
    n_edges: list[int],
    N: int,
    phase: np.ndarray,
    step_layout: tuple[np.ndarray, np.ndarray, np.ndarray],
    steps: tuple[tuple[int, int, int], ...],
) -> RowIndex:
    """The :class:`RowIndex` of ``runs`` whose polygons have ``n_edges`` edges (no loop
    over the samples): sample k of run i has ``n_edges[i]`` rows, edges 0..c-1."""
    run_len = np.array([r.length for r in runs], dtype=int)
    nrow = np.array(n_edges, dtype=int)
    per_sample = np.repeat(nrow, run_len)
    offsets = np.concatenate(([0], np.cumsum(per_sample)[:-1])).astype(int)
    row_sample = np.repeat(np.arange(N), per_sample)
    m_z = row_sample.shape[0]
    row_edge = np.arange(m_z) - offsets[row_sample]
    run_rows = nrow * run_len
    row_run = np.repeat(np.arange(len(runs)), run_rows)
    base = np.concatenate(([0], np.cumsum(nrow)[:-1]))
    k_sample, k_foot, k_edge = step_layout
    n_k = k_sample.shape[0]
    row_var = np.array([r.var for r in runs], dtype=int)[row_run]
    out = RowIndex(
        run_len=run_len,
        per_sample=per_sample,
        offsets=offsets,
        row_sample=row_sample,
        row_var=row_var,
        gather=base[row_run] + row_edge,
        all_sample=np.concatenate([row_sample, k_sample]),
        row_edge=np.concatenate([row_edge, k_edge]),
        row_polygon=np.concatenate([phase[row_sample], -np.ones(n_k, dtype=int)]),
        row_kind=np.concatenate(
            [np.full(m_z, ROW_ZMP, dtype=int), np.full(n_k, ROW_STEP, dtype=int)]
        ),
        row_foot=np.concatenate([np.array([r.poly for r in runs], dtype=int)[row_run], k_foot]),
        step_entries=_step_entries(row_var, steps, N),
    )
    for v in (*out.__dict__.values(), *out.step_entries):
        if isinstance(v, np.ndarray):
            v.flags.writeable = False  # shared by the windows of a pattern: read-only
    return out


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
    runs: tuple[SupportRun, ...] = ()
    steps: tuple[StepRows, ...] = ()
    polygon_span: dict[int, tuple[int, int]] | None = None
    step_layout: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    rows: RowIndex | None = None
    step_jpc: tuple[tuple[int, int, int], ...] = ()
    placed_ids: tuple[int, ...] = ()
    slot: dict[int, int] | None = None
    ref_a: np.ndarray | None = None
    ref_b: np.ndarray | None = None
    hull_rows: dict[tuple[int, ...], RowIndex] | None = None
    template: Template | None = None
    sample_var: np.ndarray | None = None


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
        planned = plan.planned_yaw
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
        # the runs of samples of one phase (each has one polygon and one reference)
        starts = np.flatnonzero(np.diff(phase, prepend=-1))
        lengths = np.diff(np.append(starts, N))
        runs = []
        for k0, length in zip(starts.tolist(), lengths.tolist(), strict=True):
            poly, rf, other = supports[k0]
            ph = plan.timeline.phases[int(phase[k0])]
            landed = max(ph.feet)
            if poly == -1:
                kind, a = RUN_HULL, None
            elif poly in placed_ids:
                # the rectangle at the foot's planned yaw (used when it landed at that yaw)
                kind, a = RUN_PLACED, self.plan.foot.normals @ rotation(planned[poly]).T
            else:
                kind, a = RUN_FREE, self.plan.foot.normals @ rotation(plan.yaw(poly)).T
            ref = -2 if rf in var else rf
            runs.append(
                SupportRun(
                    k0,
                    length,
                    int(phase[k0]),
                    kind,
                    poly,
                    var.get(poly, -1),
                    ref,
                    other,
                    landed,
                    tuple(ph.feet),
                    a,
                )  # fmt: skip
            )
        steps, k_sample, k_foot, k_edge = [], [], [], []
        for j, f in enumerate(free):
            p = plan.prev_of[f]
            K = plan.reach[plan.side[f]]
            if p not in placed_ids and p not in var:
                raise ValueError(f"t0={t0}: foot {f} steps from foot {p}, neither placed nor free")
            a = K.normals @ rotation(planned[p] if p in placed_ids else plan.yaw(p)).T
            steps.append(StepRows(j, f, p, var.get(p, -1), K, a))
            c = K.normals.shape[0]
            k_sample += [int(np.argmax(select[:, j]))] * c
            k_foot += [f] * c
            k_edge += list(range(c))
        step_layout = (
            np.asarray(k_sample, dtype=int),
            np.asarray(k_foot, dtype=int),
            np.asarray(k_edge, dtype=int),
        )
        step_jpc = tuple((st.var, st.prev_var, st.reach.offsets.shape[0]) for st in steps)
        rows = None
        if all(r.kind != RUN_HULL for r in runs):
            n_edges = [self.plan.foot.offsets.shape[0]] * len(runs)
            rows = row_index(runs, n_edges, N, phase, step_layout, step_jpc)
        # runs on one hull: its rows for each number of edges two rectangles can give
        hull_rows: dict[tuple[int, ...], RowIndex] = {}
        if rows is None and sum(r.kind == RUN_HULL for r in runs) == 1:
            c = self.plan.foot.offsets.shape[0]
            for e in range(c, 2 * c + 1):
                n_edges = tuple(e if r.kind == RUN_HULL else c for r in runs)
                hull_rows[n_edges] = row_index(runs, list(n_edges), N, phase, step_layout, step_jpc)
        placed_sorted = tuple(sorted(placed_ids))
        slot = {f: i for i, f in enumerate(placed_sorted)}
        zero = len(placed_sorted)
        ref_a, ref_b = [], []
        for r in runs:
            if r.ref >= 0:
                ref_a.append(slot[r.ref])
                ref_b.append(slot[r.ref])
            elif r.ref == -1:
                ref_a.append(slot[r.feet[0]])
                ref_b.append(slot[r.feet[1]])
            else:
                ref_a.append(zero)
                ref_b.append(zero)
        template = Template(
            WindowQP,
            {
                "P": fd.H, "A": None, "b": None, "sampling_id": fd.sampling_id,
                "precomputed": fd, "geometry": plan, "structure": None,
            },
            ("q", "G", "h", "layout", "index", "t", "state", "name"),
        )  # fmt: skip
        span: dict[int, tuple[int, int]] = {}
        for k, p in enumerate(phase.tolist()):
            span[p] = (span[p][0], k) if p in span else (k, k)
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
            runs=tuple(runs),
            steps=tuple(steps),
            polygon_span=span,
            step_layout=step_layout,
            rows=rows,
            step_jpc=step_jpc,
            placed_ids=placed_sorted,
            slot=slot,
            ref_a=np.array(ref_a, dtype=np.intp),
            ref_b=np.array(ref_b, dtype=np.intp),
            hull_rows=hull_rows,
            template=template,
            sample_var=np.array([var.get(rf, -1) for _p, rf, _o in supports], dtype=np.int64),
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
        lazy_G: bool = False,
        **_ignored: object,
    ) -> WindowQP:
        """The window at ``t0`` from ``state`` (3, 2) with the feet ``placed`` on the ground.

        ``placed`` defaults to the two initial feet.  Rows and objective as in
        the module docstring.  What depends on the timing only (the runs of
        samples of one support, the free steps, U_f, the rotated normals of the
        free feet, the layout of the kinematic rows: :meth:`pattern`) is found
        before; per window, with no loop over the samples, only what depends on
        the state and the placed feet: the normals and offsets ``b + a . f`` of
        the placed feet (and the hull of a double support on two placed feet),
        h, q and the reference.  ``lazy_G``: G is a :class:`walkqp.mpc.lazy.Deferred`,
        formed on its first read (the home-grown solver reads the rows from
        the layout and never forms it).
        """
        plan = self.plan
        planned = plan.planned_yaw
        placed = plan.initial_feet() if placed is None else dict(placed)
        state = np.array(state, dtype=float)
        if state.shape != (3, 2):
            raise ValueError(f"state: shape {state.shape}, expected (3, 2)")
        pat = self.pattern(t0, frozenset(placed))
        d, fd = pat.data, pat.free_data
        pred, N = d.pred, d.N
        free = pat.free
        m = len(free)
        foot = plan.foot
        # the placed feet as rows of one array (a zero row last: no foot)
        fl = [placed[i] for i in pat.placed_ids]
        placed_arr = np.array([(f.id, f.x, f.y, f.yaw) for f in fl], dtype=float).reshape(-1, 4)
        Pa = np.zeros((len(fl) + 1, 2))
        Pa[:-1] = placed_arr[:, 1:3]
        slot = pat.slot
        # per run: the polygon's normals and offsets (a table)
        tab_n, tab_b = [], []
        rect: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for run in pat.runs:
            if run.kind == RUN_PLACED:
                ab = rect.get(run.poly)
                if ab is None:
                    i = slot[run.poly]
                    f = fl[i]
                    a = run.normals if f.yaw == planned[f.id] else foot.normals @ rotation(f.yaw).T
                    ab = rect[run.poly] = (a, foot.offsets + a @ Pa[i])
                tab_n.append(ab[0])
                tab_b.append(ab[1])
            elif run.kind == RUN_FREE:
                tab_n.append(run.normals)
                tab_b.append(foot.offsets)
            else:
                ia, ib = slot[run.other], slot[run.landed]
                fa, fb = fl[ia], fl[ib]
                # the corners of both rectangles, as FreeStepPlan.foot_polygon places them
                corners = np.vstack(
                    [
                        foot.vertices @ rotation(fa.yaw).T + fa.position,
                        foot.vertices @ rotation(fb.yaw).T + fb.position,
                    ]
                )
                pg = small_hull(corners, (Pa[ia] + Pa[ib]) / 2)
                tab_n.append(pg.normals)
                tab_b.append(pg.offsets)
        rows = pat.rows
        if rows is None:  # a hull: its number of edges is known now only
            n_edges = tuple(b.shape[0] for b in tab_b)
            rows = pat.hull_rows.get(n_edges)
            if rows is None:
                rows = row_index(
                    pat.runs, list(n_edges), N, pat.phase, pat.step_layout, pat.step_jpc
                )
        gather = rows.gather
        row_sample = rows.row_sample
        m_z = row_sample.shape[0]
        m_all = rows.row_kind.shape[0]
        row_normal = np.empty((m_all, 2))
        h = np.empty(m_all)
        n = 2 * N + 2 * m
        q = np.empty(n)
        # h of the ZMP rows, their normals and q (module docstring), one compiled pass
        window_numbers(
            pred.Pzs, pred.Pvs, pred.Pvu, pred.Pzu, state, pat.vref, pat.sample_var, m,
            fd.alpha, fd.beta, np.concatenate(tab_n), np.concatenate(tab_b), gather,
            row_sample, Pa, pat.ref_a, pat.ref_b, rows.run_len, row_normal, h, q,
        )  # fmt: skip
        # kinematic rows, step by step (a few steps)
        r0 = m_z
        for st in pat.steps:
            c = st.reach.offsets.shape[0]
            if st.prev_var >= 0:
                row_normal[r0 : r0 + c] = st.normals
                h[r0 : r0 + c] = st.reach.offsets
            else:
                i = slot[st.prev]
                yaw = fl[i].yaw
                a = st.normals if yaw == planned[st.prev] else st.reach.normals @ rotation(yaw).T
                row_normal[r0 : r0 + c] = a
                h[r0 : r0 + c] = st.reach.offsets + a @ Pa[i]
            r0 += c
        make_G = partial(free_rows_G, pred.Pzu, row_sample, row_normal, rows.step_entries, n)
        layout = WindowLayout(
            intervals=d.intervals,
            sample_times=pat.times,
            rows_per_sample=rows.per_sample,
            row_sample=rows.all_sample,
            row_edge=rows.row_edge,
            row_polygon=rows.row_polygon,
            sample_phase=pat.kinds,
            sample_polygon=pat.phase,
            n_fixed=0,
            row_kind=rows.row_kind,
            row_foot=rows.row_foot,
            row_normal=row_normal,
            step_foot=free,
            placed=placed_arr,
            row_offsets=rows.offsets,
            polygon_span=pat.polygon_span,
        )
        return pat.template.new(
            {
                "q": q,
                "G": Deferred(make_G) if lazy_G else make_G(),
                "h": h,
                "layout": layout,
                "index": index,
                "t": float(t0),
                "state": state,
                "name": name,
            }
        )

    def placed_of(self, qp: WindowQP) -> dict[int, Foot]:
        """The feet on the ground when ``qp`` was built (from ``layout.placed``)."""
        arr = qp.layout.placed
        if arr is None:
            raise ValueError(f"{qp.name}: not a free-footstep window (no layout.placed)")
        side = self.plan.side
        out = {}
        for i, x, y, yaw in arr.tolist():  # Python floats: the same values as float(r[k])
            f = int(i)
            out[f] = Foot(f, side[f], x, y, yaw)
        return out

    def rebuild(self, qp: WindowQP, lazy_G: bool | None = None) -> WindowQP:
        """The window ``qp`` built again from its state and its placed feet."""
        return self.build(
            qp.t, qp.state, self.placed_of(qp), index=qp.index, name=qp.name, lazy_G=bool(lazy_G)
        )


def free_rows_G(
    Pzu: np.ndarray,
    row_sample: np.ndarray,
    row_normal: np.ndarray,
    step_entries: tuple[np.ndarray, np.ndarray, np.ndarray],
    n: int,
) -> np.ndarray:
    """The dense G of a free-step window from its row description.

    ZMP row r on sample k with normal a and free step j (-1: a placed polygon):
    ``[a_x Pzu_k, a_y Pzu_k, -a_x e_j, -a_y e_j]``; the kinematic rows of step j
    from step p (-1: placed) follow, ``[0, 0, a_x (e_j - e_p), a_y (e_j - e_p)]``.
    ``step_entries`` (:attr:`RowIndex.step_entries`): the flat index in G of each
    entry in a step column, the flat index of its normal component in
    ``row_normal`` and its sign.
    """
    G = np.empty((row_normal.shape[0], n))
    write_G(Pzu, row_sample, row_normal, *step_entries, G)  # every entry, compiled
    return G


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
