"""The window QP builder: eq. (9)-(12) for one preview window.

Objective (11), both axes stacked, U = [U^x; U^y], S the CoM positions and
S_dot the CoM velocities at t_1..t_N::

    1/2 ( |U|^2 + alpha |S_dot|^2 + beta |S - S_ref|^2 )
  = 1/2 U' H U + U' g                                              (12)

    H   = I + alpha Pvu'Pvu + beta Ppu'Ppu          (per axis; block diagonal)
    g^x = alpha Pvu'Pvs x_hat + beta Ppu'(Pps x_hat - S_ref^x)

with S_ref the centre of the support polygon of each sample.  Constraints
(5), (9), (10): for each sample k and each edge (a, b) of its polygon,
``a_x z^x_k + a_y z^y_k <= b`` with Z = Pzs x_hat + Pzu U, i.e. one row
``[a_x Pzu_k, a_y Pzu_k] U <= b - a_x Pzs_k x_hat - a_y Pzs_k y_hat``.
Rows are stacked sample by sample in time order.

Everything that depends only on {T_k} is a :class:`SamplingData`, computed
once per sampling id; every dense row ``[a_x Pzu_k, a_y Pzu_k]`` of a sampling
id (per distinct gait normal a and sample k) is a
:class:`walkqp.mpc.structure.RowTable`, so a window's G is one gather; everything
about a window that does not depend on the state (its sequence, sample times,
phases, rows, normals, offsets, layout, the reference's part of g) is a
:class:`WindowFrame`, computed once per window time.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np
import scipy.linalg

from walkqp.mpc.gait import Timeline, geometry_table
from walkqp.mpc.lazy import Deferred, Template
from walkqp.mpc.model import Prediction, predictions
from walkqp.mpc.qp import WindowLayout, WindowQP
from walkqp.mpc.sampling import SamplingError, SamplingScheme
from walkqp.mpc.scenario import Scenario
from walkqp.mpc.structure import EdgeTable, RowPattern, RowTable, WindowStructure, dense_rows


@dataclass(frozen=True)
class SamplingData:
    """Off-line precomputation for one sequence {T_k} (Sections III-D, III-E).

    Attributes
    ----------
    pred : Prediction
    H : (2N, 2N) Hessian of (12), block diagonal.
    chol : (2N, 2N) lower Cholesky factor L of H (H = L L').
    chol_inv : (2N, 2N) L^-1, lower triangular (lets the active-set solver
        apply L^-1 by a product instead of a triangular solve).
    Hinv : (2N, 2N) inverse of H.
    Hinv_block : (N, N) the diagonal block of Hinv: H = blockdiag(H1, H1) (both axes
        have the same weights), so H^-1 = blockdiag(H1^-1, H1^-1).
    Pzu_Hinv : (N, N) ``Pzu H1^-1``: row k is what a constraint row on sample k,
        ``[a_x Pzu_k, a_y Pzu_k]`` (eq. 5, 9, 10), becomes through P^-1, per axis.
    Pzu_Hinv_Pzu : (N, N) ``Pzu H1^-1 Pzu'`` (symmetric): the Schur complement
        ``C P^-1 C'`` of two such rows r, s is ``(a_r . a_s) (Pzu H1^-1 Pzu')[k_r, k_s]``.
    H_block : (N, N) H1, the diagonal block of H (C-contiguous).
    Qs, Qr : (N, 3), (N, N): per axis ``g = Qs x_hat + Qr S_ref``.
    Pzu_inv : (N, N) inverse of Pzu (the paper's Pu^-1 per axis).
    Pzu_inv_Pzs : (N, 3) ``Pzu^-1 Pzs`` so that U0 = Pzu^-1 Z^f - Pzu^-1 Pzs x_hat (14).
    alpha, beta : the weights of eq. (11) that H and Qs were built with, and
    com_height, gravity : the h and g of eq. (4) (what :func:`walkqp.mpc.ocp.describe`
        hands to the non-condensed forms).
    """

    sampling_id: int
    intervals: np.ndarray
    pred: Prediction
    H: np.ndarray
    chol: np.ndarray
    chol_inv: np.ndarray
    Hinv: np.ndarray
    Qs: np.ndarray
    Qr: np.ndarray
    Pzu_inv: np.ndarray
    Pzu_inv_Pzs: np.ndarray
    Hinv_block: np.ndarray | None = None
    Pzu_Hinv: np.ndarray | None = None
    Pzu_Hinv_Pzu: np.ndarray | None = None
    H_block: np.ndarray | None = None
    alpha: float = 0.0
    beta: float = 0.0
    com_height: float = 0.0
    gravity: float = 0.0

    @property
    def N(self) -> int:
        return int(self.intervals.shape[0])


def precompute(sampling_id: int, intervals: tuple[float, ...], sc: Scenario) -> SamplingData:
    """Build the :class:`SamplingData` of one sequence (eq. 7-8, 12, 14)."""
    pred = predictions(intervals, sc.robot.com_height, sc.robot.gravity)
    a, b = sc.mpc.alpha, sc.mpc.beta
    N = len(intervals)
    H1 = np.eye(N) + a * pred.Pvu.T @ pred.Pvu + b * pred.Ppu.T @ pred.Ppu
    H1 = (H1 + H1.T) / 2
    H = scipy.linalg.block_diag(H1, H1)
    L1 = np.linalg.cholesky(H1)
    chol = scipy.linalg.block_diag(L1, L1)
    Hinv1 = scipy.linalg.cho_solve((L1, True), np.eye(N))
    Linv1 = scipy.linalg.solve_triangular(L1, np.eye(N), lower=True)
    Pzu_inv = scipy.linalg.solve_triangular(pred.Pzu, np.eye(N), lower=True)
    PH = np.ascontiguousarray(pred.Pzu @ Hinv1)
    PHP = PH @ pred.Pzu.T
    return SamplingData(
        sampling_id=sampling_id,
        intervals=np.asarray(intervals, float),
        pred=pred,
        H=H,
        chol=chol,
        chol_inv=scipy.linalg.block_diag(Linv1, Linv1),
        Hinv=scipy.linalg.block_diag(Hinv1, Hinv1),
        Qs=a * pred.Pvu.T @ pred.Pvs + b * pred.Ppu.T @ pred.Pps,
        Qr=-b * pred.Ppu.T,
        Pzu_inv=np.ascontiguousarray(Pzu_inv),
        Pzu_inv_Pzs=Pzu_inv @ pred.Pzs,
        Hinv_block=np.ascontiguousarray(Hinv1),
        Pzu_Hinv=PH,
        Pzu_Hinv_Pzu=np.ascontiguousarray((PHP + PHP.T) / 2),
        H_block=np.ascontiguousarray(H1),
        alpha=float(a),
        beta=float(b),
        com_height=float(sc.robot.com_height),
        gravity=float(sc.robot.gravity),
    )


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


#: the fields of a WindowQP that change from window to window of one frame
_VARYING = ("q", "G", "h", "b", "index", "t", "state", "name", "structure")


def _hq_matrix(
    h_state: np.ndarray, offsets: np.ndarray, Qs: np.ndarray, q_ref: np.ndarray
) -> np.ndarray:
    """The (7, m + 2N) matrix M with ``[x_hat.ravel(), 1] @ M = [h, q]`` (eq. 10, 12).

    With ``s = x_hat.ravel()`` (C order of the (3, 2) state: ``s[2 i + a]`` is
    entry i of axis a), ``h = offsets - h_state s`` and
    ``q[a N + j] = sum_i Qs[j, i] s[2 i + a] + q_ref[a, j]``.
    """
    m, N = offsets.shape[0], Qs.shape[0]
    M = np.zeros((7, m + 2 * N))
    M[:6, :m] = -h_state.T
    M[6, :m] = offsets
    for a in range(2):
        M[a:6:2, m + a * N : m + (a + 1) * N] = Qs.T
    M[6, m:] = q_ref.reshape(-1)
    return M


@dataclass(frozen=True)
class WindowFrame:
    """The state-independent part of one window (see :meth:`WindowBuilder.frame`).

    Attributes
    ----------
    sampling_id, data, table : the sequence, its :class:`SamplingData` and row table.
    times : (N,) sample times t_1..t_N.
    phase : (N,) phase (polygon id) of each sample.
    pattern : the :class:`walkqp.mpc.structure.RowPattern` of the rows.
    row_polygon : (m,) phase of each row.
    layouts : n_fixed -> the window's :class:`walkqp.mpc.qp.WindowLayout` (built on
        first use: every window built at this time shares it; it is frozen and
        its arrays are read-only).
    normals, offsets : (m, 2), (m,) each row's a_r and b_r.
    table_rows : (m,) each row's row in ``table.rows`` (None without a table).
    h_state : (m, 6) row r is ``a_r (x) Pzs_k`` laid out against ``x_hat.ravel()``
        (C order of the (3, 2) state), so ``h = b - h_state @ state.ravel()``.
    q_ref : (2, N) ``S_ref' Qr'``: the reference's part of the gradient (12),
        S_ref the centre of each sample's polygon (eq. 11).
    hq : (7, m + 2N) h and q as one product: with ``s = [x_hat.ravel(), 1]``
        (the state's 6 entries in C order, then 1), ``s @ hq = [h, q]``.
        Column r < m is ``[-h_state[r], offsets[r]]``; column ``m + a N + j``
        (axis a, sample j) holds ``Qs[j, i]`` at entry ``2 i + a`` and
        ``q_ref[a, j]`` at entry 6, so ``q^a = Qs x_hat^a + Qr S_ref^a`` (12).
    make_G : the window's dense G, a fresh array per call (one gather from
        the row table, or the broadcast product): a :class:`Deferred` that
        every window of the frame shares, as its lazy G or called at once.
    structure : :class:`Template` of the frame's
        :class:`walkqp.mpc.structure.WindowStructure` (all but the state).
    templates : n_fixed -> :class:`Template` of the frame's
        :class:`walkqp.mpc.qp.WindowQP` (P, A, layout, sampling id,
        precomputed data, geometry), made with the layout.
    """

    sampling_id: int
    data: SamplingData
    table: RowTable | None
    times: np.ndarray
    phase: np.ndarray
    pattern: RowPattern
    row_polygon: np.ndarray
    layouts: dict[int, WindowLayout]
    normals: np.ndarray
    offsets: np.ndarray
    table_rows: np.ndarray | None
    h_state: np.ndarray
    q_ref: np.ndarray
    hq: np.ndarray
    make_G: Deferred
    structure: Template
    templates: dict[int, Template]


class WindowBuilder:
    """Builds the window QPs of one scenario, caching per sampling sequence.

    Off-line (per sampling id, on first use or in :meth:`precompute_all`): the
    :class:`SamplingData` and a :class:`walkqp.mpc.structure.RowTable` of every
    dense constraint row ``[a_x Pzu_k, a_y Pzu_k]`` (each distinct gait normal
    a, each sample k); per window time, a :class:`WindowFrame`.  On-line,
    :meth:`build` is one product and two objects: ``[h, q]`` is the state
    times the frame's (7, m + 2N) matrix, the window and its structure are
    made from the frame's templates (:class:`walkqp.mpc.lazy.Template`), and
    the dense G is one gather of the table's rows (at once, or on first read).

    Parameters
    ----------
    scenario : Scenario
    timeline : Timeline
    scheme : SamplingScheme
    row_table_limit : int
        Largest row table kept per sampling id, in bytes (``S N 2N`` doubles,
        S distinct normals); above it G is built by the broadcast product.
    max_patterns : int
        Row patterns (:meth:`pattern`) and window frames (:meth:`frame`) kept;
        the oldest is dropped beyond.
    lazy_G : bool
        Return windows whose dense G is built on its first read (for a
        structured solver that reads ``qp.structure`` only).  Off by default:
        a dense backend would otherwise pay the gather inside its timed solve.

    Notes
    -----
    A builder is for one thread: its caches are plain dicts, and :meth:`build`
    writes the state into one scratch vector ``[x_hat.ravel(), 1]`` before
    the product with the frame's matrix (a fresh vector per call would cost
    about 0.5 us more).  Threads that build windows use a builder each (as
    every closed-loop rollout makes its own).
    """

    def __init__(
        self,
        scenario: Scenario,
        timeline: Timeline,
        scheme: SamplingScheme,
        *,
        row_table_limit: int = 32 * 2**20,
        max_patterns: int = 2048,
        lazy_G: bool = False,
    ) -> None:
        self.scenario = scenario
        self.timeline = timeline
        self.scheme = scheme
        self.row_table_limit = int(row_table_limit)
        self._data: dict[int, SamplingData] = {}
        self._tables: dict[int, RowTable | None] = {}
        self._sid_at: dict[float, int] = {}
        # per sampling id: t_k - t_0, Qs', Qr' (C order, for q as (2, N) rows)
        self._cum: dict[int, np.ndarray] = {}
        self._qt: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._patterns: dict[tuple, RowPattern] = {}
        self._frames: dict[tuple[float, float | None], WindowFrame] = {}
        self._fixed_rows: dict[tuple[int, int], np.ndarray] = {}
        self.max_patterns = int(max_patterns)
        self.lazy_G = bool(lazy_G)
        # all polygons' rows in one flat table: phase p owns rows start[p]:start[p]+count[p]
        self.edges = EdgeTable.from_timeline(timeline)
        self._centres_T = np.ascontiguousarray(self.edges.centres.T)  # (2, n_phases)
        self.geometry = geometry_table(timeline)
        # [x_hat.ravel(), 1]: the state as the products of build() read it
        self._s = np.ones(7)
        self._s_state = self._s[:6].reshape(3, 2)

    def data(self, sampling_id: int) -> SamplingData:
        """The precomputed matrices of a sampling id (computed on first use)."""
        d = self._data.get(sampling_id)
        if d is None:
            d = self._data[sampling_id] = precompute(
                sampling_id, self.scheme.intervals_of(sampling_id), self.scenario
            )
            self._cum[sampling_id] = np.cumsum(d.intervals)  # t_k - t_0
            self._qt[sampling_id] = (np.ascontiguousarray(d.Qs.T), np.ascontiguousarray(d.Qr.T))
        return d

    def row_table(self, sampling_id: int) -> RowTable | None:
        """The dense-row table of a sampling id (None when over ``row_table_limit``)."""
        if sampling_id in self._tables:
            return self._tables[sampling_id]
        N = self.data(sampling_id).N
        S = self.edges.unique_normals.shape[0]
        table = None
        if S * N * 2 * N * 8 <= self.row_table_limit:
            table = RowTable.build(self.data(sampling_id).pred.Pzu, self.edges)
        self._tables[sampling_id] = table
        return table

    def sequence(self, t0: float) -> int:
        """Sampling id of the window whose grid starts at ``t0``.

        The ``variable`` scheme's search (finest first, III-E.2) is memoized
        per ``t0`` (up to ``max_patterns`` times ``16`` instants); the other
        schemes have one sequence and answer at once.
        """
        sid = self._sid_at.get(t0)
        if sid is None:
            sid = self.scheme.sequence(t0)[0]
            if self.scheme.config.scheme == "variable":
                if len(self._sid_at) >= 16 * self.max_patterns:
                    self._sid_at.clear()
                self._sid_at[t0] = sid
        return sid

    def window_times(self) -> list[tuple[float, float | None]]:
        """``(t0, t_now)`` of every window of the scenario's rollout, in order.

        Window w (settling included) is at ``t = w dt``; with ``substeps``
        windows per regular interval (``fast``) its grid starts at
        ``t0 = t - j dt``, ``j = w mod substeps``, and ``t_now = t``; otherwise
        ``t0 = t`` and ``t_now = None``, as :func:`walkqp.mpc.closedloop.rollout`
        calls :meth:`build`.
        """
        sc = self.scenario
        dt = sc.sampling.control_dt
        sub = self.scheme.substeps
        out: list[tuple[float, float | None]] = []
        for w in range(sc.settle_windows + sc.run.windows):
            t = w * dt
            out.append((t - (w % sub) * dt, t) if sub > 1 else (t, None))
        return out

    def precompute_all(self, windows: list[tuple[float, float | None]] | None = None) -> int:
        """Compute, before any timed window, everything the windows will need.

        For each ``(t0, t_now)`` (default: :meth:`window_times`, the whole
        rollout) the sampling sequence is found and memoized, its
        :class:`SamplingData` and row table are built, and the window's row
        pattern, frame and layout are cached, in the order the rollout meets them (so the
        sampling ids are the same as without it).  None of this depends on
        the state.  A window that cannot be sampled is skipped (the rollout
        itself reports it).  Returns the number of sampling ids known.
        """
        dt = self.scenario.sampling.control_dt
        for t0, t_now in self.window_times() if windows is None else windows:
            try:
                f = self.frame(t0, t_now)
            except SamplingError:
                continue
            # the rollout fixes the jerks applied since t0, one per control period
            n_fixed = 0 if t_now is None else int(round((t_now - t0) / dt))
            self._template(f, n_fixed)  # its layout, and A with fixed jerks
        return len(self._data)

    @property
    def n_precomputed(self) -> int:
        return len(self._data)

    def build(
        self,
        t0: float,
        state: np.ndarray,
        *,
        index: int = 0,
        t_now: float | None = None,
        fixed: np.ndarray | None = None,
        name: str = "",
        lazy_G: bool | None = None,
    ) -> WindowQP:
        """The QP of the window whose grid starts at ``t0`` from ``state`` (3, 2).

        Rows (5, 9, 10) sample by sample in time order: for row r of sample k
        with normal a_r, offset b_r, ``G_r = [a_x Pzu_k, a_y Pzu_k]`` (gathered
        from the row table) and ``h_r = b_r - a_r . Z0_k`` with
        ``Z0 = Pzs [x_hat, y_hat]``; gradient (12) ``q = Qs x_hat + Qr S_ref``
        per axis.  The returned QP carries ``structure``
        (:class:`walkqp.mpc.structure.WindowStructure`).  Windows built at the
        same ``(t0, t_now)`` share their (frozen, read-only) layout and row
        data; P is the sequence's H and A (16c) the shared rows of its size;
        q, G, h, b and the state are new arrays (h and q the two disjoint
        parts of one product).

        Parameters
        ----------
        t0 : start of the sampling grid (for ``fast``, the last regular instant).
        state : CoM state at t0 (for ``fast``, the estimate S~_0 of (16)).
        index : window number.
        t_now : current time (``fast``: t0 + j dt); the rows of the samples at or
            before it are in the past and are left out.
        fixed : (j, 2) jerks already applied since t0 (``fast``, eq. 16c): one
            equality row per axis and sub-interval.
        lazy_G : build G on its first read (default: the builder's ``lazy_G``);
            a structured solver that reads only ``qp.structure`` never pays for it.
        """
        f = self._frames.get((t0, t_now))
        if f is None:
            f = self.frame(t0, t_now)
        b = None
        if fixed is not None and len(fixed):
            b = np.array(fixed, dtype=float).T.reshape(-1)  # [u^x_0..; u^y_0..], own copy
        t = float(t_now if t_now is not None else t0)
        return self._assemble(
            f, state, index, t, b, name, self.lazy_G if lazy_G is None else lazy_G
        )

    def rebuild(self, qp: WindowQP, lazy_G: bool | None = None) -> WindowQP:
        """The window ``qp`` built again from its own state: the update a controller runs each period.

        The grid start is ``t0 = t_1 - T_1`` of the layout; a window with fixed
        jerks (``fast``, eq. 16c) gets them back from its equality rows
        ``U^x_j = b_j``, ``U^y_j = b_{n + j}`` (b itself, copied: it is the
        ``[u^x_0..; u^y_0..]`` that :meth:`build` makes of them).  The same
        window as ``build(t0, qp.state, index=qp.index, t_now=..., fixed=...,
        name=qp.name)``.
        """
        t0, t_now, b = self.grid(qp)
        f = self._frames.get((t0, t_now))
        if f is None:
            f = self.frame(t0, t_now)
        t = float(t_now if t_now is not None else t0)
        lazy = self.lazy_G if lazy_G is None else lazy_G
        return self._assemble(f, qp.state, qp.index, t, b, qp.name, lazy)

    def grid(self, qp: WindowQP) -> tuple[float, float | None, np.ndarray | None]:
        """``(t0, t_now, b)`` of a built window, as :meth:`build` was called for it.

        The grid start is ``t0 = t_1 - T_1`` of the layout; a window with fixed
        jerks (``fast``, eq. 16c) gives back ``t_now = qp.t`` and the right-hand
        side ``b = [u^x_0..; u^y_0..]`` of its equality rows (a copy); otherwise
        ``t_now`` is ``qp.t`` under fast sampling (``t0`` at a regular instant)
        and None under the others, as the rollout calls :meth:`build`.
        """
        lay = qp.layout
        t0 = float(lay.sample_times[0] - lay.intervals[0])
        n = lay.n_fixed
        if n and qp.b is not None:
            return t0, qp.t, np.array(qp.b[: 2 * n], dtype=float)
        return t0, (qp.t if self.scheme.substeps > 1 else None), None

    def _assemble(
        self,
        f: WindowFrame,
        state: np.ndarray,
        index: int,
        t: float,
        b: np.ndarray | None,
        name: str,
        lazy_G: bool,
    ) -> WindowQP:
        """The window of frame ``f`` from ``state``: one small product, two objects.

        ``[h, q] = [x_hat.ravel(), 1] @ f.hq`` (one product for both:
        ``h_r = b_r - a_r . Z0_k``, ``q = Qs x_hat + Qr S_ref`` per axis, eq. 12);
        h and q are the two parts of one new array.  G is the frame's shared
        :class:`Deferred` (lazy) or its result (a new array); the window and
        its structure are made from the frame's templates.  ``b`` (2 n_fixed,)
        is the window's own right-hand side of the fixed-jerk rows or None.
        """
        state = np.array(state, dtype=float)
        if state.shape != (3, 2):
            raise ValueError(f"state: shape {state.shape}, expected (3, 2)")
        self._s_state[...] = state
        hq = self._s.dot(f.hq)
        m = f.offsets.shape[0]
        n_fixed = 0 if b is None else b.shape[0] // 2
        tmpl = f.templates.get(n_fixed)
        if tmpl is None:
            tmpl = self._template(f, n_fixed)
        return tmpl.new(
            {
                "q": hq[m:],
                "G": f.make_G if lazy_G else f.make_G(),
                "h": hq[:m],
                "b": b,
                "index": index,
                "t": t,
                "state": state,
                "name": name,
                "structure": f.structure.new({"state": state}),
            }
        )

    def fixed_rows(self, N: int, n_fixed: int) -> np.ndarray:
        """A of the equality rows (16c) fixing the first ``n_fixed`` jerks per axis.

        Rows i and n_fixed + i select u^x_i and u^y_i; (2 n_fixed, 2N),
        shared by every window with these sizes and read-only, like P.
        """
        A = self._fixed_rows.get((N, n_fixed))
        if A is None:
            A = np.zeros((2 * n_fixed, 2 * N))
            A[np.arange(n_fixed), np.arange(n_fixed)] = 1.0
            A[n_fixed + np.arange(n_fixed), N + np.arange(n_fixed)] = 1.0
            A = self._fixed_rows[(N, n_fixed)] = _readonly(A)
        return A

    def _template(self, f: WindowFrame, n_fixed: int) -> Template:
        """The frame's layout and window template for ``n_fixed`` fixed jerks (made once)."""
        tmpl = f.templates.get(n_fixed)
        if tmpl is None:
            layout = f.layouts.get(n_fixed)
            if layout is None:
                layout = f.layouts[n_fixed] = self._layout(f, n_fixed)
            d = f.data
            shared = {
                "P": d.H,
                "A": self.fixed_rows(d.N, n_fixed) if n_fixed else None,
                "layout": layout,
                "sampling_id": f.sampling_id,
                "precomputed": d,
                "geometry": self.geometry,
            }
            tmpl = f.templates[n_fixed] = Template(WindowQP, shared, _VARYING)
        return tmpl

    @staticmethod
    def _layout(f: WindowFrame, n_fixed: int) -> WindowLayout:
        pat = f.pattern
        return WindowLayout(
            intervals=f.data.intervals,
            sample_times=f.times,
            rows_per_sample=pat.rows_per_sample,
            row_sample=pat.row_sample,
            row_edge=pat.row_edge,
            row_polygon=f.row_polygon,
            sample_phase=pat.sample_phase,
            sample_polygon=f.phase,
            n_fixed=n_fixed,
            row_offsets=pat.row_offsets,
            polygon_span=pat.polygon_span(int(f.phase[0])),
        )

    def frame(self, t0: float, t_now: float | None = None) -> WindowFrame:
        """Everything about the window at ``(t0, t_now)`` that does not depend on the state.

        The sampling id and its data, the sample times t_k = t_0 + sum T_i and
        their phases, the row pattern, and per row its edge, normal, offset
        and row of the row table; cached per ``(t0, t_now)`` (up to
        ``max_patterns`` windows), so a window built again (a replay, or
        after :meth:`precompute_all`) only does the products with the state.
        A cached frame is returned as it is: its windows keep sharing one
        layout (and a later :meth:`precompute_all` does not replace it).
        """
        f = self._frames.get((t0, t_now))
        if f is not None:
            return f
        sid = self.sequence(t0)
        d = self.data(sid)
        table = self.row_table(sid)
        e = self.edges
        times = t0 + self._cum[sid]
        phase = self.timeline.phase_index(times)
        first = 0
        if t_now is not None and t_now > t0:
            first = int(np.searchsorted(times, t_now + 1e-9, side="left"))
        pat = self.pattern(sid, phase, first)
        p0 = int(phase[0])
        flat = pat.rel_flat + e.start[p0]  # each row's index in the edge table
        normals = _readonly(e.normals.take(flat, axis=0))
        offsets = _readonly(e.offsets.take(flat))
        row_sample = pat.row_sample
        # row r: [a_x Pzs_k0, a_y Pzs_k0, a_x Pzs_k1, ...] against state.ravel()
        h_state = (d.pred.Pzs[row_sample][:, :, None] * normals[:, None, :]).reshape(-1, 6)
        q_ref = self._centres_T.take(phase, axis=1) @ self._qt[sid][1]
        table_rows = None if table is None else table.edge_row[flat] + row_sample
        if table is not None:
            make_G = Deferred(partial(table.rows.take, table_rows, 0))
        else:
            make_G = Deferred(partial(dense_rows, normals, d.pred.Pzu, row_sample))
        shared = {"row_sample": row_sample, "normals": normals, "offsets": offsets}
        shared.update(Pzu=d.pred.Pzu, Pzs=d.pred.Pzs)
        f = WindowFrame(
            sampling_id=sid,
            data=d,
            table=table,
            times=_readonly(times),
            phase=_readonly(phase),
            pattern=pat,
            row_polygon=_readonly(pat.rel_polygon + p0),
            layouts={},
            normals=normals,
            offsets=offsets,
            table_rows=table_rows,
            h_state=_readonly(h_state),
            q_ref=_readonly(q_ref),
            hq=_readonly(_hq_matrix(h_state, offsets, d.Qs, q_ref)),
            make_G=make_G,
            structure=Template(WindowStructure, shared, ("state",)),
            templates={},
        )
        if len(self._frames) >= self.max_patterns:
            del self._frames[next(iter(self._frames))]
        self._frames[(t0, t_now)] = f
        return f

    def pattern(self, sampling_id: int, phase: np.ndarray, first: int) -> RowPattern:
        """The :class:`walkqp.mpc.structure.RowPattern` of a window (cached).

        Keyed by the sampling id, ``first``, the phases relative to the first
        one and the signatures (edge counts, kinds) of the phases met.
        """
        p0 = phase[0]
        sig = self.edges.signature[p0 : phase[-1] + 1]
        key = (sampling_id, first, (phase - p0).tobytes(), sig.tobytes())
        pat = self._patterns.get(key)
        if pat is None:
            if len(self._patterns) >= self.max_patterns:
                del self._patterns[next(iter(self._patterns))]
            pat = self._patterns[key] = RowPattern.build(phase, first, self.edges)
        return pat

    def zmp_reference(self, times: np.ndarray) -> np.ndarray:
        """Centre of the support polygon at each time (the S_ref of eq. 11)."""
        return self.edges.centres[self.timeline.phase_index(times)]
