"""The multiple-shooting (sparse) form of the window QP, assembled from a :class:`WindowOCP`.

The states are variables next to the jerks.  Per axis a in {x, y} the block of
variables is ``w^a = [x_1; ...; x_N; u_0; ...; u_{N-1}]`` (3N states, then N
jerks: 4N entries), and the whole vector is ``w = [w^x; w^y]`` (8N entries).
The jerks U = [U^x; U^y] of the condensed form are ``w[u_index]`` with
``u_index = [3N + (0..N-1), 7N + (0..N-1)]``.  With :class:`walkqp.mpc.ocp.WindowOCP`'s
notation (x_0 the measured state)::

    minimize   1/2 w' P w + q' w           (11), stage-wise
    subject to x_{k+1} - A_k x_k - B_k u_k = 0       k = 1..N-1     (3)
               x_1 - B_0 u_0 = A_0 x_0                              (3), k = 0
               u^a_j = fixed_j^a                      j < n_fixed    (16c)
               nx_r C x^x_{k_r+1} + ny_r C x^y_{k_r+1} <= b_r       (5, 9, 10)

with ``P = blockdiag over axes and stages of diag(beta, alpha, 0)`` on each
x_{k+1} and 1 on each u_k, and ``q = -beta s_ref^a_{k+1}`` on each position
c^a_{k+1}: ``1/2 w'Pw + q'w + 1/2 beta |S_ref|^2`` is (11) exactly, so the
constant of this form is ``1/2 beta |S_ref|^2`` (the condensed (12) drops
another one, :func:`walkqp.mpc.forms.condensed_constant`).

Equality rows are ordered ``[dynamics^x (3N); dynamics^y (3N); fixed^x; fixed^y]``
and the inequality rows keep the condensed window's order (row r of G is
polygon row r), so the map from condensed rows to these is the identity.

Everything but the first block of b depends on the sampling sequence and the
rows only, never on the state: :func:`stage` builds P and A once per sequence,
:func:`frame_form` G, q, h and the affine map of b once per frame
(:class:`walkqp.mpc.assembly.FrameForm`); a window is then ``A_0 x_0`` and
its fixed jerks.  No loop over samples: the matrices are built from index
arrays (only the stacked predictions of a warm start's lifting, once per
sequence, run over the intervals).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as spa

from walkqp.mpc.assembly import FrameForm, StageLift, both_axes, state_rows
from walkqp.mpc.ocp import WindowOCP


def u_index(N: int) -> np.ndarray:
    """Where U = [U^x; U^y] sits in ``w`` (see the module docstring)."""
    k = np.arange(N)
    return np.concatenate([3 * N + k, 7 * N + k]).astype(np.intp)


def hessian(N: int, alpha: float, beta: float) -> spa.csc_matrix:
    """P of (11) stage-wise: diag(beta, alpha, 0) on each state, 1 on each jerk, both axes."""
    axis = np.concatenate([np.tile([beta, alpha, 0.0], N), np.ones(N)])
    d = np.concatenate([axis, axis])
    keep = np.flatnonzero(d)
    return spa.csc_matrix((d[keep], (keep, keep)), shape=(8 * N, 8 * N))


def dynamics(A: np.ndarray, B: np.ndarray, n_fixed: int) -> spa.csc_matrix:
    """Equality rows ``x_{k+1} - A_k x_k - B_k u_k`` (both axes) and ``u_j`` (j < n_fixed)."""
    N = A.shape[0]
    k3 = np.arange(3 * N)
    # identity on x_{k+1}: row 3k + i, column 3k + i
    r_i, c_i, v_i = k3, k3, np.ones(3 * N)
    # -A_k on x_k for k >= 1: row 3k + i, column 3(k - 1) + j
    k = np.arange(1, N)[:, None, None]
    i = np.arange(3)[None, :, None]
    j = np.arange(3)[None, None, :]
    r_a = np.broadcast_to(3 * k + i, (N - 1, 3, 3)).reshape(-1)
    c_a = np.broadcast_to(3 * (k - 1) + j, (N - 1, 3, 3)).reshape(-1)
    v_a = -A[1:].reshape(-1)
    # -B_k on u_k: row 3k + i, column 3N + k
    r_b = k3
    c_b = 3 * N + np.repeat(np.arange(N), 3)
    v_b = -B.reshape(-1)
    r = np.concatenate([r_i, r_a, r_b])
    c = np.concatenate([c_i, c_a, c_b])
    v = np.concatenate([v_i, v_a, v_b])
    keep = v != 0.0
    r, c, v = r[keep], c[keep], v[keep]
    jf = np.arange(n_fixed)
    rows = [r, r + 3 * N, 6 * N + jf, 6 * N + n_fixed + jf]
    cols = [c, c + 4 * N, 3 * N + jf, 7 * N + jf]
    vals = [v, v, np.ones(n_fixed), np.ones(n_fixed)]
    return spa.csc_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(6 * N + 2 * n_fixed, 8 * N),
    )


def polygon_rows(
    N: int, C: np.ndarray, row_sample: np.ndarray, normals: np.ndarray
) -> spa.csc_matrix:
    """G of (5, 9, 10) on the states: row r is ``nx_r C`` on x^x_{k_r+1}, ``ny_r C`` on x^y_{k_r+1}."""
    m = row_sample.shape[0]
    nzc = np.flatnonzero(C)  # C = [1, 0, -h/g]: two entries
    cols_axis = 3 * row_sample[:, None] + nzc[None, :]  # (m, 2) columns of x_{k_r+1}
    r = np.repeat(np.arange(m), 2 * nzc.size)
    c = np.concatenate([cols_axis, cols_axis + 4 * N], axis=1).reshape(-1)
    v = np.concatenate(
        [normals[:, :1] * C[nzc][None, :], normals[:, 1:] * C[nzc][None, :]], axis=1
    ).reshape(-1)
    return spa.csc_matrix((v, (r, c)), shape=(m, 8 * N))


def gradient(N: int, beta: float, s_ref: np.ndarray) -> np.ndarray:
    """q of (11) stage-wise: ``-beta s_ref^a_{k+1}`` on each position c^a_{k+1}."""
    q = np.zeros(8 * N)
    pos = 3 * np.arange(N)
    q[pos] = -beta * s_ref[:, 0]
    q[4 * N + pos] = -beta * s_ref[:, 1]
    return q


def stage(ocp: WindowOCP) -> StageLift:
    """P, A (dynamics and fixed jerks) and the lifting of ``ocp``'s sequence: state-independent."""
    Sx, Su = stacked_predictions(ocp.A, ocp.B)
    N = ocp.N
    per_axis = np.zeros((N, 4 * N))
    per_axis[:, : 3 * N] = np.kron(np.eye(N), ocp.C[None, :])  # z_{k+1} = C x_{k+1}
    return StageLift(
        H=hessian(N, ocp.alpha, ocp.beta),
        A=dynamics(ocp.A, ocp.B, ocp.n_fixed),
        N=N,
        n_states=3 * N,
        Ls=Sx,
        Lu=Su,
        row_pattern=both_axes(per_axis),
    )


def frame_form(ocp: WindowOCP, lift: StageLift | None = None) -> FrameForm:
    """The multiple-shooting form of ``ocp``'s frame (its state is not read).

    ``[q, h, b] = s @ M``: q (11) and h (the offsets b_r) are constant, b's
    first dynamics block per axis is ``A_0 x_0^a`` and its fixed-jerk rows are
    filled per window; the constant is ``1/2 beta |S_ref|^2``.
    """
    N, nf, m = ocp.N, ocp.n_fixed, ocp.m
    lift = stage(ocp) if lift is None else lift
    n, meq = 8 * N, 6 * N + 2 * nf
    M = np.zeros((7, n + m + meq))
    M[6, :n] = gradient(N, ocp.beta, ocp.s_ref)
    M[6, n : n + m] = ocp.offsets
    first = np.zeros((3 * N, 3))
    first[:3] = ocp.A[0]
    M[:6, n + m : n + m + 6 * N] = state_rows(first)
    K = np.zeros((7, 7))
    K[6, 6] = ocp.beta * float(np.sum(ocp.s_ref**2))
    jf = np.arange(nf)
    return FrameForm(
        formulation="sparse",
        stage=lift,
        G=polygon_rows(N, ocp.C, ocp.row_sample, ocp.normals),
        M=M,
        K=K,
        fixed_rows=np.concatenate([6 * N + jf, 6 * N + nf + jf]).astype(np.intp),
        row_map=np.arange(m, dtype=np.intp),
    )


def stacked_predictions(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``Sx`` (3N, 3), ``Su`` (3N, N): ``[x_1; ..; x_N] = Sx x_0 + Su U`` per axis (eq. 6).

    One pass over the intervals, once per sampling sequence.
    """
    N = A.shape[0]
    Sx = np.empty((3 * N, 3))
    Su = np.zeros((3 * N, N))
    Phi = np.eye(3)
    Gam = np.zeros((3, N))
    for k in range(N):
        Phi = A[k] @ Phi
        Gam = A[k] @ Gam
        Gam[:, k] += B[k]
        Sx[3 * k : 3 * k + 3] = Phi
        Su[3 * k : 3 * k + 3] = Gam
    return Sx, Su
