r"""The method resumed after a guess that was not optimal, in one compiled call.

When the first subproblem on the guess G (Section III-C) is not optimal, the
primal method goes on from a feasible point U0 at which every guessed row is
active (III-D):

* x_W itself, the subproblem's solution, when it is feasible and only a
  multiplier is negative (:func:`walkqp.solver.equality.first_iteration`);
* else the point of eq. (14), ``U0 = Pzu^-1 (Z^f - Pzs x_hat)`` with each
  guessed sample's ZMP on its guessed edge or vertex
  (:func:`walkqp.solver.feasible.feasible_point`).

This is :func:`walkqp.solver.feasible.feasible_point` followed by
:func:`walkqp.solver.structured.solve_structured`, with the same arithmetic,
fused into one compiled call: after a missed guess (a push, III-C) the point
and the first iterations cost one dispatch instead of two, and none of the
Python between them.  What the kernel cannot do (read a clock between chunks
of a time-limited run, the hand-over at a degenerate vertex) is
:func:`walkqp.solver.structured.conclude`'s, as for :func:`solve_structured`.
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit, types

from walkqp.solver.compiled import F1, F1W, F2, I1, I1W, LAYOUT_F2, LAYOUT_I1, signatures
from walkqp.solver.dependence import DEP_TOL, threshold
from walkqp.solver.feasible import _point
from walkqp.solver.result import ActiveSetResult
from walkqp.solver.structured import (
    OUT_OF_RANGE,
    _solve_all,
    buffers,
    capacity,
    conclude,
    finished,
    first_chunk,
)


@njit(
    signatures(
        types.Tuple((types.int64, types.float64, types.int64)),
        I1, LAYOUT_I1, LAYOUT_I1, LAYOUT_I1, I1, I1, F2, F2, F2, F2, F1, F1, types.int64,
        types.boolean, F1, F1, F2, F2, F2, F2, F2, LAYOUT_I1, LAYOUT_F2,
        types.float64, types.float64, types.float64, types.float64, types.int64, types.boolean,
        F1W, I1W, F1W, I1W, I1W, F1W, F1W,
    ),
    cache=True, nogil=True, fastmath=True,
)  # fmt: skip
def _resume(
    rows,
    row_sample,
    row_edge,
    sample_polygon,
    start,
    count,
    vertices,
    centroid,
    Pzu_inv,
    Pzs,
    state,
    b,
    n_fixed,
    from_x,
    q,
    h,
    B,
    R,
    Q,
    M,
    H1,
    ks,
    nrm,
    feas_tol,
    dual_tol,
    dep_thr,
    step_tol,
    max_iter,
    final,
    x,
    kept,
    r,
    W,
    st,
    lam,
    z,
):  # noqa: ANN001, ANN202
    """U0 (x_W as given in ``x`` when ``from_x``, else eq. 14) and the method from it.

    Returns (code, objective, kept count): the codes of :func:`_solve_all`, and
    OUT_OF_RANGE with count -1 when ``rows`` is not sorted and unique.  ``st`` (the
    method's state, :func:`walkqp.solver.structured._iterate`) starts at zero.
    """
    for i in range(st.shape[0]):
        st[i] = 0
    if from_x:
        nk = rows.shape[0]
        for i in range(nk):
            kept[i] = rows[i]
    else:
        nk = _point(
            rows, row_sample, row_edge, sample_polygon, start, count, vertices, centroid,
            Pzu_inv, Pzs, M, state, b, n_fixed, x, kept,
        )  # fmt: skip
        if nk < 0:
            return OUT_OF_RANGE, 0.0, -1
    guess = np.empty(nk, np.int64)
    for i in range(nk):
        guess[i] = kept[i]
    code, obj = _solve_all(
        q, h, b, B, R, Q, M, H1, ks, nrm, n_fixed, x, guess, feas_tol, dual_tol, dep_thr,
        step_tol, max_iter, final, r, W, st, lam, z,
    )  # fmt: skip
    return code, obj, nk


def resume(
    qp: object,
    rows: np.ndarray,
    geo: object,
    x_w: np.ndarray | None = None,
    *,
    max_iter: int = 1000,
    time_limit: float | None = None,
    feas_tol: float = 1e-9,
    dual_tol: float = 1e-10,
    dep_tol: float = DEP_TOL,
    step_tol: float = 1e-12,
    scratch: tuple[np.ndarray, ...] | None = None,
) -> tuple[ActiveSetResult, np.ndarray] | None:
    r"""The primal method on a window from U0 on the guessed ``rows`` (module docstring).

    Parameters
    ----------
    qp : the window's :class:`walkqp.mpc.qp.WindowQP`, with its structure and
        block data (``walkqp.solver.structured.supports``).
    rows : the guessed rows, sorted and unique (a guess is).
    geo : the window's support polygons (``qp.geometry``).
    x_w : the first subproblem's x_W when it is a feasible start on ``rows``,
        else None (U0 from eq. 14).
    max_iter, time_limit, feas_tol, dual_tol, dep_tol, step_tol : as for
        :func:`walkqp.solver.structured.solve_structured`.
    scratch : :func:`resume_scratch` buffers of this window's sizes, kept by a caller
        solving window after window (the kernel's work arrays; x, z and the
        result's working set are the result's own).

    Returns
    -------
    (result, kept rows): as ``solve_structured`` from ``feasible_point``'s
    (x0, kept), or None when ``rows`` is not sorted and unique (the caller
    then takes those two steps itself).
    """
    t_start = time.perf_counter()
    lay, d, st = qp.layout, qp.precomputed, qp.structure
    B = d.Hinv_block
    N = B.shape[0]
    m = st.row_sample.shape[0]
    b = qp.b
    nf = lay.n_fixed if b is not None else 0
    r_ = np.ascontiguousarray(rows, dtype=np.intp)
    if x_w is None:
        x = np.empty(2 * N)
        from_x = False
    else:
        x = np.array(x_w, dtype=float)
        from_x = True
    if scratch is None:
        scratch = resume_scratch(N, m, nf)
    W, r, lam, state, kept = scratch
    if kept.shape[0] < r_.shape[0] or r.shape[0] != m or W.shape[0] != capacity(N, m, nf) + 1:
        raise ValueError(f"scratch not of this window's sizes (N={N}, m={m}, n_fixed={nf})")
    z = np.empty(m)
    limit = first_chunk(max_iter, time_limit)
    bb = _EMPTY if b is None else b
    code, obj, nk = _resume(
        r_, lay.row_sample, lay.row_edge, lay.sample_polygon, geo.start, geo.count,
        geo.vertices, geo.centroid, d.Pzu_inv, d.pred.Pzs, qp.state.reshape(-1), bb, nf,
        from_x, qp.q, qp.h, B, d.Pzu_Hinv, d.Pzu_Hinv_Pzu, st.Pzu, d.H_block, st.row_sample,
        st.normals, feas_tol, dual_tol, threshold(dep_tol), step_tol, limit, limit >= max_iter,
        x, kept, r, W, state, lam, z,
    )  # fmt: skip
    if nk < 0:
        return None
    res = finished(code, obj, x, W, lam, state, z, nf, limit >= max_iter)
    if res is not None:  # the common case, without conclude's unpacking
        return res, kept[:nk].copy()
    res = conclude(
        code, obj, qp.q, qp.h, b, nf, st, d, x, W, r, lam, state, z, max_iter=max_iter,
        time_limit=time_limit, t_start=t_start, feas_tol=feas_tol, dual_tol=dual_tol,
        dep_tol=dep_tol, step_tol=step_tol, chol=qp.chol, chol_inv=d.chol_inv, A=qp.A,
    )  # fmt: skip
    return res, kept[:nk].copy()


def resume_scratch(N: int, m: int, n_fixed: int) -> tuple[np.ndarray, ...]:
    """Work arrays for :func:`resume` on a window of 2N variables and m rows:
    W, r, lam, state (those of :func:`walkqp.solver.structured.buffers`) and the kept rows (m,)."""
    W, r, lam, state, _z = buffers(N, m, n_fixed)
    return W, r, lam, state, np.empty(max(m, 1), dtype=np.intp)


_EMPTY = np.zeros(0)
