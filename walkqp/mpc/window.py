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
once per sampling id.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from walkqp.mpc.gait import Timeline, geometry_table
from walkqp.mpc.model import Prediction, predictions
from walkqp.mpc.qp import WindowLayout, WindowQP
from walkqp.mpc.sampling import SamplingScheme
from walkqp.mpc.scenario import Scenario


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
    Qs, Qr : (N, 3), (N, N): per axis ``g = Qs x_hat + Qr S_ref``.
    Pzu_inv : (N, N) inverse of Pzu (the paper's Pu^-1 per axis).
    Pzu_inv_Pzs : (N, 3) ``Pzu^-1 Pzs`` so that U0 = Pzu^-1 Z^f - Pzu^-1 Pzs x_hat (14).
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
        Pzu_inv=Pzu_inv,
        Pzu_inv_Pzs=Pzu_inv @ pred.Pzs,
    )


class WindowBuilder:
    """Builds the window QPs of one scenario, caching per sampling sequence.

    Parameters
    ----------
    scenario : Scenario
    timeline : Timeline
    scheme : SamplingScheme
    """

    def __init__(self, scenario: Scenario, timeline: Timeline, scheme: SamplingScheme) -> None:
        self.scenario = scenario
        self.timeline = timeline
        self.scheme = scheme
        self._data: dict[int, SamplingData] = {}
        ph = timeline.phases
        # all polygons' rows in one flat table: phase p owns rows start[p]:start[p]+count[p]
        self._count = np.array([p.polygon.n_edges for p in ph], dtype=int)
        self._start = np.concatenate(([0], np.cumsum(self._count)[:-1])).astype(int)
        self._normals = np.vstack([p.polygon.normals for p in ph])
        self._offsets = np.concatenate([p.polygon.offsets for p in ph])
        self._centres = np.array([p.polygon.centre for p in ph])
        self._kinds = [p.kind for p in ph]
        self.geometry = geometry_table(timeline)

    def data(self, sampling_id: int) -> SamplingData:
        """The precomputed matrices of a sampling id (computed on first use)."""
        d = self._data.get(sampling_id)
        if d is None:
            d = self._data[sampling_id] = precompute(
                sampling_id, self.scheme.intervals_of(sampling_id), self.scenario
            )
        return d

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
    ) -> WindowQP:
        """The QP of the window whose grid starts at ``t0`` from ``state`` (3, 2).

        Parameters
        ----------
        t0 : start of the sampling grid (for ``fast``, the last regular instant).
        state : CoM state at t0 (for ``fast``, the estimate S~_0 of (16)).
        index : window number.
        t_now : current time (``fast``: t0 + j dt); the rows of the samples at or
            before it are in the past and are left out.
        fixed : (j, 2) jerks already applied since t0 (``fast``, eq. 16c): one
            equality row per axis and sub-interval.
        """
        sid, intervals = self.scheme.sequence(t0)
        d = self.data(sid)
        pred = d.pred
        N = d.N
        T = d.intervals
        times = t0 + np.cumsum(T)
        phase = self.timeline.phase_index(times)
        first = 0
        if t_now is not None and t_now > t0:
            first = int(np.searchsorted(times, t_now + 1e-9, side="left"))
        # constraint rows, sample by sample
        pids = phase[first:]
        rows_per = self._count[pids]
        row_sample = np.repeat(np.arange(first, N), rows_per)
        row_start = np.cumsum(rows_per) - rows_per  # first row of each sample
        row_edge = np.arange(row_sample.shape[0]) - np.repeat(row_start, rows_per)
        flat = np.repeat(self._start[pids], rows_per) + row_edge
        normals = self._normals[flat]
        offsets = self._offsets[flat]
        # row r = [a_x Pzu_k, a_y Pzu_k]: one broadcast product laid out as (m, 2, N)
        G = (normals[:, :, None] * pred.Pzu[row_sample][:, None, :]).reshape(
            row_sample.shape[0], 2 * N
        )
        zs = pred.Pzs[row_sample] @ state  # (m, 2): free ZMP response per axis
        h = offsets - np.einsum("ij,ij->i", normals, zs)
        # gradient
        sref = self._centres[phase]  # (N, 2)
        qx = d.Qs @ state[:, 0] + d.Qr @ sref[:, 0]
        qy = d.Qs @ state[:, 1] + d.Qr @ sref[:, 1]
        q = np.concatenate([qx, qy])
        A = b = None
        n_fixed = 0
        if fixed is not None and len(fixed):
            n_fixed = len(fixed)
            A = np.zeros((2 * n_fixed, 2 * N))
            A[np.arange(n_fixed), np.arange(n_fixed)] = 1.0
            A[n_fixed + np.arange(n_fixed), N + np.arange(n_fixed)] = 1.0
            b = np.concatenate([fixed[:, 0], fixed[:, 1]]).astype(float)
        layout = WindowLayout(
            intervals=T,
            sample_times=times,
            rows_per_sample=np.concatenate([np.zeros(first, int), rows_per]),
            row_sample=row_sample,
            row_edge=row_edge,
            row_polygon=phase[row_sample],
            sample_phase=tuple(self._kinds[p] for p in phase),
            sample_polygon=phase,
            n_fixed=n_fixed,
        )
        return WindowQP(
            P=d.H,
            q=q,
            G=G,
            h=h,
            A=A,
            b=b,
            layout=layout,
            index=index,
            t=float(t_now if t_now is not None else t0),
            state=np.array(state, float),
            sampling_id=sid,
            precomputed=d,
            geometry=self.geometry,
            name=name,
        )

    def rebuild(self, qp: WindowQP) -> WindowQP:
        """The window ``qp`` built again from its own state: the update a controller runs each period.

        The grid start is ``t0 = t_1 - T_1`` of the layout; a window with fixed
        jerks (``fast``, eq. 16c) gets them back from its equality rows
        ``U^x_j = b_j``, ``U^y_j = b_{n + j}``.
        """
        lay = qp.layout
        t0 = float(lay.sample_times[0] - lay.intervals[0])
        n = lay.n_fixed
        if n and qp.b is not None:
            fixed = np.column_stack([qp.b[:n], qp.b[n : 2 * n]])
            return self.build(t0, qp.state, index=qp.index, t_now=qp.t, fixed=fixed, name=qp.name)
        t_now = qp.t if qp.t > t0 + 1e-12 else None
        return self.build(t0, qp.state, index=qp.index, t_now=t_now, name=qp.name)

    def precompute_all(self, t_end: float) -> int:
        """Precompute the sampling data of every sequence used up to ``t_end``.

        Variable sampling cycles through a fixed set of sequences; building them
        all before a timed run keeps the first use of a sequence out of it.
        Returns the number of sequences precomputed.
        """
        dt = self.scenario.sampling.control_dt
        for k in range(int(round(t_end / dt)) + 1):
            self.data(self.scheme.sequence(k * dt)[0])
        return self.n_precomputed

    def zmp_reference(self, times: np.ndarray) -> np.ndarray:
        """Centre of the support polygon at each time (the S_ref of eq. 11)."""
        return self._centres[self.timeline.phase_index(times)]
