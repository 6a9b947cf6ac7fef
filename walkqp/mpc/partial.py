"""Partial condensing of the window QP in blocks of M stages, assembled from a :class:`WindowOCP`.

The N intervals are cut into nb = ceil(N / M) blocks; block j holds the
stages k = jM .. min((j+1)M, N) - 1 and starts from the state s_j = x_{jM}
(s_0 = x_0, the measured state).  Per axis a the variables are
``z^a = [s_1; ...; s_{nb-1}; u_0; ...; u_{N-1}]`` (3(nb-1) states, N jerks),
and ``w = [z^x; z^y]``.  Inside a block the states are condensed (eq. 6 on
the block)::

    x_{k+1} = Phi_k s_j + sum_{l = jM}^{k} Gamma_{k,l} u_l
            = T_k z^a + D_k x_0^a,                 D_k = Phi_k for j = 0, else 0

with ``Phi_k = A_k ... A_{jM}`` and ``Gamma_{k,l} = A_k ... A_{l+1} B_l``.
The form is::

    minimize   1/2 sum_a ( |U^a|^2 + sum_k W (T_k z^a + D_k x0^a - r^a_k)^2 )     (11)
    subject to s_j - T_{jM-1} z^a = D_{jM-1} x_0^a     j = 1..nb-1   (3), block junctions
               u^a_j = fixed^a_j                       j < n_fixed   (16c)
               nx_r C x^x_{k_r+1} + ny_r C x^y_{k_r+1} <= b_r               (5, 9, 10)

with ``W = diag(beta, alpha, 0)`` and ``r^a_k = [s_ref^a_{k+1}, 0, 0]``.  So
``P^a = T' W T + I_U``, ``q^a = T' W D x0^a - beta T_pos' s_ref^a`` and
the constant is ``1/2 sum_a (D x0^a - r^a)' W (D x0^a - r^a)``.  One block
(M >= N) is the condensed QP (12) itself (z^a = U^a, T = Pu, P = H); M = 1
keeps every state but x_N, which the last block condenses.

Equality rows: ``[junctions^x; junctions^y; fixed^x; fixed^y]``; the
inequality rows keep the condensed window's order.  T, D and P are computed
once per sampling sequence and M (one pass over the intervals); a frame's G
is a gather of the rows ``C T_k`` scaled by the normals.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as spa

from walkqp.mpc.assembly import FrameForm, StageLift, both_axes, state_rows
from walkqp.mpc.ocp import WindowOCP
from walkqp.mpc.sparse import stacked_predictions


def n_blocks(N: int, M: int) -> int:
    """nb = ceil(N / M), the number of blocks."""
    if M < 1:
        raise ValueError(f"partial:{M}: the block length must be >= 1")
    return -(-N // M)


def block_predictions(A: np.ndarray, B: np.ndarray, M: int) -> tuple[np.ndarray, np.ndarray]:
    """``T`` (3N, nz) and ``D`` (3N, 3): ``x_{k+1} = T_k z^a + D_k x_0^a`` (module docstring)."""
    N = A.shape[0]
    nb = n_blocks(N, M)
    ns = 3 * (nb - 1)
    T = np.zeros((3 * N, ns + N))
    D = np.zeros((3 * N, 3))
    Phi = np.eye(3)
    Gam = np.zeros((3, N))
    for k in range(N):
        if k % M == 0:  # a new block starts from its own state
            Phi = np.eye(3)
            Gam = np.zeros((3, N))
        Phi = A[k] @ Phi
        Gam = A[k] @ Gam
        Gam[:, k] += B[k]
        j = k // M
        rows = slice(3 * k, 3 * k + 3)
        if j == 0:
            D[rows] = Phi
        else:
            T[rows, 3 * (j - 1) : 3 * j] = Phi
        T[rows, ns:] = Gam
    return T, D


def _weights(N: int, alpha: float, beta: float) -> np.ndarray:
    return np.tile([beta, alpha, 0.0], N)


def _csc(a: np.ndarray) -> spa.csc_matrix:
    m = spa.csc_matrix(a)
    m.eliminate_zeros()
    return m


class Blocks:
    """T, D and the products of one sequence and M that its frames read (made once)."""

    def __init__(self, ocp: WindowOCP, M: int) -> None:
        N = ocp.N
        self.N, self.M = N, M
        self.nb = n_blocks(N, M)
        self.ns = 3 * (self.nb - 1)
        self.T, self.D = block_predictions(ocp.A, ocp.B, M)
        W = _weights(N, ocp.alpha, ocp.beta)
        TW = self.T.T * W  # (nz, 3N)
        self.Pa = TW @ self.T
        self.Pa[self.ns :, self.ns :] += np.eye(N)
        self.Pa = (self.Pa + self.Pa.T) / 2
        self.Qs = TW @ self.D  # (nz, 3)
        self.Qr = -ocp.beta * self.T[0::3].T  # (nz, N): position rows
        self.CT = np.einsum("j,kjz->kz", ocp.C, self.T.reshape(N, 3, -1))  # (N, nz)
        self.CD = np.einsum("j,kjs->ks", ocp.C, self.D.reshape(N, 3, 3))  # (N, 3)
        self.W = W
        ends = np.arange(1, self.nb) * M - 1  # last stage of blocks 0..nb-2
        self.ends = ends


def stage(ocp: WindowOCP, M: int, bl: Blocks | None = None) -> StageLift:
    """P, A (junctions and fixed jerks) and the lifting of ``ocp``'s sequence in blocks of M."""
    bl = Blocks(ocp, M) if bl is None else bl
    N, ns, nb, nf = bl.N, bl.ns, bl.nb, ocp.n_fixed
    nz = ns + N
    P = spa.block_diag([_csc(bl.Pa), _csc(bl.Pa)], format="csc")
    rows = []
    if nb > 1:
        Ea = np.zeros((ns, nz))
        Ea[:, :ns] = np.eye(ns)
        idx = (3 * bl.ends[:, None] + np.arange(3)[None, :]).reshape(-1)
        Ea -= bl.T[idx]
        rows.append(spa.block_diag([_csc(Ea), _csc(Ea)], format="csc"))
    if nf:
        jf = np.arange(nf)
        F = spa.csc_matrix(
            (np.ones(2 * nf), (np.arange(2 * nf), np.concatenate([ns + jf, nz + ns + jf]))),
            shape=(2 * nf, 2 * nz),
        )
        rows.append(F)
    A = spa.vstack(rows, format="csc") if rows else None
    Sx, Su = stacked_predictions(ocp.A, ocp.B)
    starts = (3 * bl.ends[:, None] + np.arange(3)[None, :]).reshape(-1)  # x_{jM}, j >= 1
    return StageLift(
        H=P, A=A, N=N, n_states=ns, Ls=Sx[starts], Lu=Su[starts], row_pattern=both_axes(bl.CT)
    )


def frame_form(
    ocp: WindowOCP, M: int, lift: StageLift | None = None, bl: Blocks | None = None
) -> FrameForm:
    """The form in blocks of M of ``ocp``'s frame (its state is not read): G and the affine map."""
    bl = Blocks(ocp, M) if bl is None else bl
    lift = stage(ocp, M, bl) if lift is None else lift
    N, ns, nf, m = bl.N, bl.ns, ocp.n_fixed, ocp.m
    nz = ns + N
    n, meq = 2 * nz, lift.A.shape[0] if lift.A is not None else 0
    rs = ocp.row_sample
    nrm = ocp.normals
    CTr = bl.CT[rs]  # (m, nz)
    G = np.concatenate([nrm[:, :1] * CTr, nrm[:, 1:] * CTr], axis=1)
    M_ = np.zeros((7, n + m + meq))
    # q^a = Qs x0^a + Qr s_ref^a
    M_[:6, :n] = state_rows(bl.Qs)
    M_[6, :n] = np.concatenate([bl.Qr @ ocp.s_ref[:, 0], bl.Qr @ ocp.s_ref[:, 1]])
    # h_r = b_r - sum_a n_a CD_k x0^a
    CDr = bl.CD[rs]  # (m, 3)
    for a in range(2):
        M_[a:6:2, n : n + m] = -(nrm[:, a : a + 1] * CDr).T
    M_[6, n : n + m] = ocp.offsets
    # b: junction j = 1 carries D_{M-1} x0^a (D is zero past the first block)
    if bl.nb > 1:
        idx = (3 * bl.ends[:, None] + np.arange(3)[None, :]).reshape(-1)
        M_[:6, n + m : n + m + 2 * ns] = state_rows(bl.D[idx])
    # constant = 1/2 sum_a e^a' W e^a, e^a = D x0^a - r^a = E_a s
    K = np.zeros((7, 7))
    for a in range(2):
        E = np.zeros((3 * N, 7))
        E[:, a:6:2] = bl.D
        E[0::3, 6] = -ocp.s_ref[:, a]
        K += E.T @ (bl.W[:, None] * E)
    jf = np.arange(nf)
    return FrameForm(
        formulation=f"partial:{M}",
        stage=lift,
        G=_csc(G),
        M=M_,
        K=K,
        fixed_rows=np.concatenate([2 * ns + jf, 2 * ns + nf + jf]).astype(np.intp),
        row_map=np.arange(m, dtype=np.intp),
    )
