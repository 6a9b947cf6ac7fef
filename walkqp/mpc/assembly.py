"""What one form of a window QP fills in: shared matrices and the state's affine part.

Every form (multiple shooting, :mod:`walkqp.mpc.sparse`; partial condensing,
:mod:`walkqp.mpc.partial`) writes the window QP ::

    minimize    1/2 w' P w + q' w
    subject to  G w <= h,   A w = b

in variables w whose jerks U = [U^x; U^y] are ``w[u_index]``.  For one window
frame (a sampling sequence and a set of rows, :meth:`walkqp.mpc.window.WindowBuilder.frame`)
P, G and A do not depend on the state; q, h and b are affine in it and the
constant that makes the objective (11) exact is quadratic in it.  With
``s = [x_hat.ravel(), 1]`` (the (3, 2) state in C order, then 1: entry
``2 i + a`` is entry i of axis a)::

    [q, h, b] = s @ M,        constant = 1/2 s' K s

except the entries ``b[fixed_rows]`` of fast sampling's fixed jerks (16c),
which are the jerks themselves.  A form's per-window build is that one
product; everything else is made once per frame (and per sampling sequence).

Each form's per-axis variables are ``[states (n_s); u_0..u_{N-1}]``, axis x
then axis y, so a warm start can be lifted from jerks by the stacked
predictions of the kept states (:class:`StageLift`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as spa


@dataclass(frozen=True)
class StageLift:
    """The part of a form that depends on the sampling sequence (and n_fixed) only.

    Attributes
    ----------
    H : the form's P (CSC; named H as a window's shared Hessian is, so one
        object per sequence travels to a worker once).
    A : the equality rows (CSC) or None.
    N : samples of the window.
    n_states : n_s, state variables per axis (3N for the sparse form).
    Ls, Lu : (n_s, 3), (n_s, N): the kept states of one axis from x_0 and its
        jerks, ``states^a = Ls x_0^a + Lu U^a`` (3).
    row_pattern : (N, n) CSR: row k holds ``C`` of the ZMP z_{k+1} in w on both
        axes' halves (``z^a_{k+1} = row_k^a . w`` + a term in x_0): every
        polygon row on sample k has its nonzeros among these columns (a
        persistent solver's row space per sample, :mod:`walkqp.backends.osqp`).
    """

    H: spa.csc_matrix
    A: spa.csc_matrix | None
    N: int
    n_states: int
    Ls: np.ndarray
    Lu: np.ndarray
    row_pattern: spa.csr_matrix | None = None

    @property
    def n_axis(self) -> int:
        return self.n_states + self.N

    @property
    def u_index(self) -> np.ndarray:
        k = np.arange(self.N)
        return np.concatenate([self.n_states + k, self.n_axis + self.n_states + k]).astype(np.intp)

    def lift(self, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
        """The w of jerks ``U`` (2N,) from the state ``x0`` (3, 2): states by the dynamics."""
        N, ns = self.N, self.n_states
        x0 = np.asarray(x0, dtype=float)
        U2 = np.asarray(U, dtype=float).reshape(2, N)
        w = np.empty((2, ns + N))
        w[:, :ns] = (self.Ls @ x0 + self.Lu @ U2.T).T
        w[:, ns:] = U2
        return w.reshape(-1)


@dataclass(frozen=True)
class FrameForm:
    """One form of one window frame: what its per-window build reads (module docstring).

    Attributes
    ----------
    formulation : the form's name (``"sparse"``, ``"partial:5"``).
    stage : the :class:`StageLift` (P, A, lifting) of the sequence.
    G : (m, n) CSC, the polygon rows in the condensed window's row order.
    M : (7, n + m + meq), ``[q, h, b] = s @ M``.
    K : (7, 7), ``constant = 1/2 s' K s``.
    fixed_rows : (2 n_fixed,) rows of b holding u^x_0.., then u^y_0.. (16c).
    row_map : (m,) the form's G row of each condensed polygon row.
    """

    formulation: str
    stage: StageLift
    G: spa.csc_matrix
    M: np.ndarray
    K: np.ndarray
    fixed_rows: np.ndarray
    row_map: np.ndarray

    @property
    def n(self) -> int:
        return int(self.stage.H.shape[0])

    @property
    def m(self) -> int:
        return int(self.G.shape[0])

    @property
    def meq(self) -> int:
        return 0 if self.stage.A is None else int(self.stage.A.shape[0])


def both_axes(per_axis: np.ndarray) -> spa.csr_matrix:
    """``[per_axis, per_axis]`` (N, 2 n_axis) as CSR without zeros: the row pattern of both axes."""
    m = spa.csr_matrix(np.concatenate([per_axis, per_axis], axis=1))
    m.eliminate_zeros()
    return m


def state_rows(per_axis: np.ndarray) -> np.ndarray:
    """(6, 2 c) rows of M for a term ``per_axis @ x_0^a`` on both axes' halves.

    ``per_axis`` is (c, 3): entry (j, i) multiplies entry i of x_0^a for output
    j of axis a; the output is laid out ``[axis x (c); axis y (c)]`` against
    the state's C order (row ``2 i + a``).
    """
    c = per_axis.shape[0]
    out = np.zeros((6, 2 * c))
    for a in range(2):
        out[a:6:2, a * c : (a + 1) * c] = per_axis.T
    return out
