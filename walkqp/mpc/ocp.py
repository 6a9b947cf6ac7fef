"""One window as an optimal control problem: the data every form of its QP assembles.

The condensed QP (12) s.t. (10) of Dimitrov et al. (2008) is one way to write
the window; the multiple-shooting (sparse) form and partial condensing are
others.  All of them are assemblies of the same description, kept here apart
from any matrix layout (as acados keeps the OCP apart from its QP solver).
Per axis a in {x, y}, with the state ``x_k = [c, c_dot, c_ddot]`` at t_k
(k = 0..N, x_0 the measured state) and the jerk u_k on (t_k, t_{k+1}]::

    x_{k+1} = A_k x_k + B_k u_k                                        (3)
    z_{k+1} = C x_{k+1},   C = [1, 0, -h/g]                            (4)

    minimize  1/2 sum_{k=0}^{N-1} ( u_k^2 + alpha (c_dot_{k+1})^2
                                    + beta (c_{k+1} - s_ref_{k+1})^2 )  (11)

summed over both axes, subject to, for each polygon row r on sample k_r
(0-based: row r constrains z_{k_r + 1}, the ZMP at t_{k_r + 1})::

    nx_r z^x_{k_r + 1} + ny_r z^y_{k_r + 1} <= b_r                     (5, 9, 10)

and, for fast sampling (eq. 16c), ``u_j = fixed_j`` for the first ``n_fixed``
jerks of each axis.  Condensing eliminates x_1..x_N through
``Z = Pzs x_0 + Pzu U`` (7-8); the objective of every form equals (12) up to
the constant ``1/2 sum (alpha (Pvs x0)^2 + beta (Pps x0 - s_ref)^2)``,
which no form carries.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from walkqp.mpc.model import output_row, transition
from walkqp.mpc.qp import WindowQP


@dataclass(frozen=True)
class WindowOCP:
    """The window of a :class:`walkqp.mpc.qp.WindowQP` as stages (see the module docstring).

    Attributes
    ----------
    intervals : (N,) T_k of each interval, seconds.
    A : (N, 3, 3) A_k of eq. (3) for each interval (both axes share them).
    B : (N, 3) B_k of eq. (3).
    C : (3,) the ZMP output row ``[1, 0, -h/g]`` of eq. (4).
    x0 : (3, 2) the measured state [position, velocity, acceleration] x [x, y].
    alpha, beta : the weights of eq. (11) (velocity and position terms).
    s_ref : (N, 2) the position reference at t_1..t_N (centre of each sample's
        support polygon).
    row_sample : (m,) int, the 0-based sample k_r of each polygon row (row r
        constrains the state x_{k_r + 1}).
    normals : (m, 2) unit outward normals (nx_r, ny_r).
    offsets : (m,) b_r.
    fixed : (n_fixed, 2) jerks fixed by eq. (16c) (empty when none).
    """

    intervals: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    x0: np.ndarray
    alpha: float
    beta: float
    s_ref: np.ndarray
    row_sample: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    fixed: np.ndarray

    @property
    def N(self) -> int:
        return int(self.intervals.shape[0])

    @property
    def m(self) -> int:
        return int(self.row_sample.shape[0])

    @property
    def n_fixed(self) -> int:
        return int(self.fixed.shape[0])


def stage_matrices(intervals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A_k, B_k) of eq. (3) for every interval: arrays (N, 3, 3) and (N, 3)."""
    pairs = [transition(float(T)) for T in intervals]
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


def describe(qp: WindowQP) -> WindowOCP:
    """The :class:`WindowOCP` of a window built by :class:`walkqp.mpc.window.WindowBuilder`.

    Reads the window's layout (intervals, polygon of each sample), its
    structure (row samples, normals, offsets, state), the sequence's weights
    and the model's h, g (``qp.precomputed.alpha``, ``.beta``, ``.com_height``,
    ``.gravity``) and the gait geometry (the centre of
    each polygon, the s_ref of eq. 11); the fixed jerks of eq. (16c) come back
    from ``b`` as :meth:`walkqp.mpc.window.WindowBuilder.rebuild` reads them.
    """
    lay, st, d = qp.layout, qp.structure, qp.precomputed
    if st is None or d is None or qp.geometry is None:
        raise ValueError(f"{qp.name}: describe needs a window made by WindowBuilder")
    intervals = np.asarray(lay.intervals, dtype=float)
    A, B = stage_matrices(intervals)
    n = lay.n_fixed
    fixed = np.zeros((0, 2))
    if n and qp.b is not None:
        fixed = np.column_stack([qp.b[:n], qp.b[n : 2 * n]])
    return WindowOCP(
        intervals=intervals,
        A=A,
        B=B,
        C=output_row(d.com_height, d.gravity),
        x0=np.asarray(st.state, dtype=float),
        alpha=float(d.alpha),
        beta=float(d.beta),
        s_ref=np.asarray(qp.geometry.centre)[np.asarray(lay.sample_polygon)],
        row_sample=np.asarray(st.row_sample, dtype=np.intp),
        normals=np.asarray(st.normals, dtype=float),
        offsets=np.asarray(st.offsets, dtype=float),
        fixed=fixed,
    )
