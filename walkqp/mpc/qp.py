"""The window QP data class: what the walking generator hands to every solver.

A window QP is the problem (12) s.t. (10) of Dimitrov et al. (2008) written in
qpsolvers' convention::

    minimize    1/2 x' P x + q' x
    subject to  G x <= h,   A x = b

with ``x = U = [U^x; U^y]`` the stacked CoM jerks of both axes (2N variables);
with automatic footstep placement (:mod:`walkqp.mpc.freesteps`) the m_f free
footstep positions follow, ``x = [U^x; U^y; F^x; F^y]`` (2N + 2 m_f), so
``U = x[:2N]`` holds for both.
Besides the matrices it carries its *layout*: which sample of the preview each
inequality row belongs to, which edge of which support polygon it is, and the
sampling sequence {T_k}; the hot start (sliding active set, feasible initial
point) and the reports read the layout, plain solvers ignore it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from walkqp.mpc.lazy import DenseField, built_state

#: the step ids of free-step layouts as arrays, by tuple (bounded: a walk has a handful)
_STEP_IDS: dict[tuple[int, ...], np.ndarray] = {}
_STEP_IDS_MAX = 4096


def _step_ids(steps: tuple[int, ...]) -> np.ndarray:
    """``steps`` as a read-only int64 array, one per tuple value (windows share them)."""
    a = _STEP_IDS.get(steps)
    if a is None:
        a = np.array(steps, dtype=np.int64).reshape(len(steps))
        a.flags.writeable = False
        if len(_STEP_IDS) >= _STEP_IDS_MAX:
            _STEP_IDS.clear()
        _STEP_IDS[steps] = a
    return a


@dataclass(frozen=True)
class WindowLayout:
    """Row and sample bookkeeping of one preview window.

    Attributes
    ----------
    intervals : (N,) float array
        Sampling intervals T_1..T_N of the window, in seconds.
    sample_times : (N,) float array
        Absolute times t_k = t_0 + sum_{i<=k} T_i of the ZMP samples z_1..z_N.
    rows_per_sample : (N,) int array
        p^k, the number of inequality rows (polygon edges) of sample k (eq. 5).
    row_sample : (m,) int array
        For each inequality row, the sample index k (0-based) it constrains.
    row_edge : (m,) int array
        For each row, the edge index j of c_k^j in its polygon (0-based).
    row_polygon : (m,) int array
        For each row, the id of the support polygon (the gait phase index);
        rows of consecutive samples with the same polygon id and edge index are
        "the same constraint" sliding through the window (observation o1).
    sample_phase : tuple of str
        Support of each sample: ``"left"``, ``"right"`` or ``"double"``.
    sample_polygon : (N,) int array
        Polygon (phase) id of each sample.
    n_fixed : int
        Number of leading jerks per axis fixed by equality rows (fast
        sampling, eq. 16c); 0 otherwise.
    row_kind : (m,) int array or None
        Free footsteps (:mod:`walkqp.mpc.freesteps`): ``ROW_ZMP`` (0) for a ZMP
        row (sample, polygon, edge), ``ROW_STEP`` (1) for a kinematic row (step,
        edge); None (every row a ZMP row) for a predefined plan.  The ZMP rows
        come first, sample by sample (``rows_per_sample`` counts them only), then
        the kinematic rows step by step.
    row_foot : (m,) int array or None
        Free footsteps: for a ZMP row the id of the foot whose polygon it is
        (-1 for the hull of two placed feet); for a kinematic row the id of the
        step it constrains.
    row_normal : (m, 2) float array or None
        Free footsteps: the unit normal of each row (a ZMP row's rotated edge
        normal, a kinematic row's rotated reach-polygon normal).
    step_foot : tuple of int
        Foot id of each step variable, in the order of x = [U^x, U^y, F^x, F^y];
        empty for a predefined plan.
    placed : (n, 4) float array or None
        Free footsteps: [id, x, y, yaw] of the feet already on the ground when
        the window was built (what rebuilding the window reads).
    row_offsets : (N,) int array
        First row of each sample (derived).
    polygon_span : dict
        Polygon id -> (first sample, last sample), in time order (derived).
    step_ids : (m_f,) int64 array or None
        Free footsteps: ``step_foot`` as a read-only array, for compiled readers
        (derived; None for a predefined plan).
    """

    intervals: np.ndarray
    sample_times: np.ndarray
    rows_per_sample: np.ndarray
    row_sample: np.ndarray
    row_edge: np.ndarray
    row_polygon: np.ndarray
    sample_phase: tuple[str, ...]
    sample_polygon: np.ndarray
    n_fixed: int = 0
    row_kind: np.ndarray | None = field(default=None, compare=False)
    row_foot: np.ndarray | None = field(default=None, compare=False)
    row_normal: np.ndarray | None = field(default=None, repr=False, compare=False)
    step_foot: tuple[int, ...] = ()
    placed: np.ndarray | None = field(default=None, repr=False, compare=False)
    row_offsets: np.ndarray = field(default=None, repr=False, compare=False)  # type: ignore[assignment]
    polygon_span: dict[int, tuple[int, int]] = field(default=None, repr=False, compare=False)  # type: ignore[assignment]
    step_ids: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # derived once at build time: first row of each sample, and the first and
        # last sample of each polygon in time order (what the hot start looks up)
        if self.row_offsets is None:
            object.__setattr__(
                self,
                "row_offsets",
                np.concatenate(([0], np.cumsum(self.rows_per_sample)[:-1])).astype(int),
            )
        if self.polygon_span is None:
            poly = self.sample_polygon.tolist()
            span: dict[int, tuple[int, int]] = {}
            for k, p in enumerate(poly):
                span[p] = (span[p][0], k) if p in span else (k, k)
            object.__setattr__(self, "polygon_span", span)
        if self.row_kind is not None:
            # free footsteps: the step ids as an array for the compiled hot start
            object.__setattr__(self, "step_ids", _step_ids(self.step_foot))

    @property
    def n_samples(self) -> int:
        return int(self.intervals.shape[0])

    @property
    def n_steps(self) -> int:
        """m_f, the number of free footstep positions (2 m_f variables after U)."""
        return len(self.step_foot)


@dataclass(frozen=True)
class WindowQP:
    """One preview window's QP, in qpsolvers' convention, with its layout.

    Attributes
    ----------
    P, q : the Hessian H (2N x 2N, block diagonal, constant per sampling
        sequence) and the gradient g(x_k) of eq. (12).
    G, h : the ZMP constraints (10) as ``G U <= h`` (``G = -Ebar``,
        ``h = ebar``).  G may be given as a :class:`walkqp.mpc.lazy.Deferred`: it
        is then built on its first read (pickles, copies and
        ``dataclasses.replace`` carry the built array; a pickle or a copy
        leaves the window's own G unbuilt).
    A, b : equality rows (fast sampling, eq. 16c) or ``None``.
    layout : WindowLayout
    index : int
        Window number in its rollout (0 = first recorded window).
    t : float
        Time t_0 at the start of the window, seconds.
    state : (3, 2) array
        CoM state [position, velocity, acceleration] x [x, y] the window starts
        from (x_hat_k, y_hat_k of eq. 2).
    sampling_id : int
        Id of the sampling sequence {T_k}; windows with the same id share P,
        its Cholesky factor and every other precomputed matrix.
    precomputed : Any
        The :class:`walkqp.mpc.window.SamplingData` of that sequence (Ps, Pu,
        Pu^-1, chol(P), ...); shared, read-only.
    geometry : Any
        The gait's :class:`walkqp.mpc.gait.GeometryTable` (polygon edges and
        vertices per phase) used by the hot start; shared, read-only.
    name : str
        ``"<scenario>_w<index>"``.
    structure : Any
        The :class:`walkqp.mpc.structure.WindowStructure` of the rows (sample,
        unit normal and offset of each row, Pzu, Z0 = Pzs x_hat) when the
        window builder made it, else ``None``: ``G U`` and ``h`` from two
        triangular products instead of the dense G.
    """

    P: np.ndarray
    q: np.ndarray
    G: np.ndarray = DenseField()  # an array, or a walkqp.mpc.lazy.Deferred built on first read
    h: np.ndarray
    A: np.ndarray | None
    b: np.ndarray | None
    layout: WindowLayout
    index: int
    t: float
    state: np.ndarray
    sampling_id: int
    precomputed: Any = field(default=None, repr=False, compare=False)
    geometry: Any = field(default=None, repr=False, compare=False)
    name: str = ""
    structure: Any = field(default=None, repr=False, compare=False)

    def __getstate__(self) -> dict[str, Any]:
        # a lazy G travels built, a new array per window (walkqp.mpc.lazy.built_state)
        return built_state(self)

    @property
    def n_vars(self) -> int:
        return int(self.P.shape[0])

    @property
    def n_ineq(self) -> int:
        return int(self.h.shape[0])

    @property
    def n_eq(self) -> int:
        return 0 if self.A is None else int(self.A.shape[0])

    @property
    def chol(self) -> np.ndarray | None:
        """Lower Cholesky factor L of P (P = L L'), precomputed per sequence."""
        return None if self.precomputed is None else self.precomputed.chol

    def problem(self) -> dict[str, np.ndarray | None]:
        """Fresh C-ordered copies of (P, q, G, h, A, b) for a solver call."""

        def cp(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else np.array(a, dtype=float, order="C", copy=True)

        return {
            "P": cp(self.P),
            "q": cp(self.q),
            "G": cp(self.G),
            "h": cp(self.h),
            "A": cp(self.A),
            "b": cp(self.b),
        }
