"""Fixed-size row spaces for persistent solver objects (OSQP, ProxQP, DAQP).

Persistent solver objects have fixed dimensions.  They are (re)built when the
sampling sequence changes (``sampling_id``, with a cheap check that ``P`` is
the same matrix), or when a window needs more rows than the current capacity.
The capacity is the first window's row count plus a margin
(``row_margin`` extra setting, default ``max(16, 10%)``), grown with a re-setup
(``info["setup"]``, ``info["setup_reason"]``) when exceeded.  Padding rows can never be active:

* OSQP: one row space ``[G; padding; A]`` (equality rows at the bottom so
  that the ``G`` rows keep their positions when ``n_eq`` changes), padding
  rows are zero with ``l = -inf, u = +inf``.  ``update(Ax=...)`` needs a
  fixed sparsity pattern: the pattern stores explicit zeros so that later
  windows fit in it.  With ``osqp_pattern="prefix"`` (default) a ``G`` row
  whose last nonzero jerk is ``k`` (either axis) stores the jerks
  ``0..k + pattern_margin`` (default 2) of both axes -- ZMP rows are
  ``(a_x Pu_k, a_y Pu_k)`` with ``Pu`` lower triangular, and a row position
  holds a neighbouring sample next window -- and equality/padding rows the
  widest row pattern; a window with a nonzero outside the pattern triggers
  a re-setup on the union (``info["setup_reason"] == "pattern"``).
  ``osqp_pattern="dense"`` stores every entry (3x slower ``update`` on
  150 x 324 windows).
* ProxQP dense: ``C = [G; padding]`` with zero rows and ``l = -inf``,
  ``u = +inf``; equality rows ``A = [A; zero rows]`` with ``b = 0`` (``0 = 0``,
  handled by ProxQP's proximal treatment of equalities).  The equality
  capacity is ``max(n_eq, eq_capacity)`` (extra setting, default 6 when the
  first window has equality rows, 0 otherwise).
* DAQP: one row space ``[G; A; padding]`` with ``sense`` 5 (equality) on the
  ``A`` rows, padding rows zero with bounds ``+-1e30`` (DAQP's infinity).
* quadprog and qpmad take the constraints per call (no fixed dimensions);
  only the Hessian factor is persistent, so they need no padding.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def _capacity(rows: int, margin: Any) -> int:
    if margin is None:
        return rows + max(16, int(math.ceil(0.1 * rows)))
    return rows + int(margin)


def _dense_csc(M: np.ndarray) -> Any:
    """CSC matrix with every entry stored (fixed pattern for in-place updates)."""
    return _pattern_csc(M, np.ones(M.shape, dtype=bool))[0]


def _pattern_csc(M: np.ndarray, mask: np.ndarray) -> tuple[Any, np.ndarray, np.ndarray]:
    """CSC matrix of ``M`` on the pattern ``mask`` (explicit zeros kept).

    Returns the matrix and the (row, column) index arrays giving its data
    order, so that ``M[rows, cols]`` is the ``Ax`` of a later update.
    """
    import scipy.sparse as spa

    cols, rows = np.nonzero(mask.T)  # column-major order, rows sorted per column
    indptr = np.concatenate(([0], np.cumsum(mask.sum(axis=0)))).astype(np.int64)
    data = np.asarray(M, dtype=float)[rows, cols]
    A = spa.csc_matrix((data, rows.astype(np.int64), indptr), shape=M.shape)
    return A, rows, cols


def _prefix_pattern(nz: np.ndarray, margin: int) -> np.ndarray | None:
    """Sparsity pattern closing ``nz`` the way ZMP rows fill in.

    A ZMP row of sample k is ``(a_x Pu_k, a_y Pu_k)`` with ``Pu`` lower
    triangular: its nonzeros are the first k+1 jerks of one or both axes, and
    the same row position holds a neighbouring sample (or another edge
    normal) in the next window.  Row i therefore gets the columns
    ``0..k_i + margin`` of *both* axis blocks, ``k_i`` its last nonzero jerk
    index; rows without nonzeros (padding) get the widest pattern.  None
    when ``x`` is not ``[Ux; Uy]`` (odd n).
    """
    cap, n = nz.shape
    if n % 2 or n == 0:
        return None
    N = n // 2
    per_sample = nz.reshape(cap, 2, N).any(axis=1)
    has = per_sample.any(axis=1)
    last = np.where(has, N - 1 - np.argmax(per_sample[:, ::-1], axis=1), -1)
    k = np.where(has, np.minimum(last + int(margin), N - 1), -1)
    if np.any(has):
        k[~has] = k[has].max()
    pat = np.arange(N)[None, :] <= k[:, None]
    return np.concatenate([pat, pat], axis=1)
