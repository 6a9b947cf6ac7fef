r"""The feasible initial point of Section III-D (eq. 14), compiled.

The same point as :func:`walkqp.solver.hotstart.feasible_point`: each sample's
ZMP Z^f_k goes to its polygon's centroid, to the midpoint of its guessed edge,
or to the vertex shared by two guessed adjacent edges, and per axis

    U0 = Pzu^-1 (Z^f - Pzs x_hat)                                  (14)

with, when the first j jerks are fixed by (16c), the trailing block of the
lower-triangular system: ``U0[j:] = (Pzu[j:, j:])^-1 (Z^f[j:] - Pzs[j:] x_hat
- Pzu[j:, :j] U_fixed)`` and ``(Pzu^-1)[j:, j:] = (Pzu[j:, j:])^-1``.  Rows that
cannot be active together at one sample (more than two, or two edges that are
not adjacent) are dropped, as there.  The rows must be sorted and unique (a
guess is): a window numbers its rows sample by sample, edge by edge, so the
rows of one sample are then consecutive and in edge order.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types

from walkqp.solver.compiled import F1, F1W, F2, I1, I1W, LAYOUT_I1, signatures


@njit(
    signatures(
        types.int64,
        I1, LAYOUT_I1, LAYOUT_I1, LAYOUT_I1, I1, I1, F2, F2, F2, F2, F2, F1, F1, types.int64,
        F1W, I1W,
    ),
    cache=True, nogil=True, fastmath=True,
)  # fmt: skip
def _point(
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
    Pzu,
    state,
    b,
    n_fixed,
    x,
    kept,
):  # noqa: ANN001, ANN202
    """x0 (2N,) and the kept rows (their count returned; -1 if ``rows`` is not sorted unique)."""
    N = Pzu.shape[0]
    Zf = np.empty((N, 2))
    for k in range(N):
        p = sample_polygon[k]
        Zf[k, 0] = centroid[p, 0]
        Zf[k, 1] = centroid[p, 1]
    nk = 0
    i = 0
    n = rows.shape[0]
    while i < n:
        if i and rows[i] <= rows[i - 1]:
            return -1
        k = row_sample[rows[i]]
        j = i
        while j + 1 < n and row_sample[rows[j + 1]] == k:
            j += 1
            if rows[j] <= rows[j - 1]:
                return -1
        p = sample_polygon[k]
        s = start[p]
        c = count[p]
        e0 = row_edge[rows[i]]
        e1 = row_edge[rows[i + 1]] if j > i else -1
        el = row_edge[rows[j]]
        if j > i and e1 == e0 + 1:
            Zf[k, 0] = vertices[s + e1, 0]  # vertex b starts edge b and ends edge b - 1
            Zf[k, 1] = vertices[s + e1, 1]
            kept[nk] = rows[i]
            kept[nk + 1] = rows[i + 1]
            nk += 2
        elif j > i and e0 == 0 and el == c - 1:
            Zf[k, 0] = vertices[s, 0]  # vertex 0 starts edge 0 and ends the last edge
            Zf[k, 1] = vertices[s, 1]
            kept[nk] = rows[i]
            kept[nk + 1] = rows[j]
            nk += 2
        else:
            a = s + e0
            bb = s + (e0 + 1) % c
            Zf[k, 0] = 0.5 * (vertices[a, 0] + vertices[bb, 0])
            Zf[k, 1] = 0.5 * (vertices[a, 1] + vertices[bb, 1])
            kept[nk] = rows[i]
            nk += 1
        i = j + 1
    jf = n_fixed
    # right-hand side of the free part: Z^f - Pzs x_hat - Pzu[:, :j] U_fixed
    F = np.empty((N, 2))
    for k in range(N):
        for a in range(2):
            v = Zf[k, a] - (
                Pzs[k, 0] * state[a] + Pzs[k, 1] * state[2 + a] + Pzs[k, 2] * state[4 + a]
            )
            for t in range(min(jf, k + 1)):
                v -= Pzu[k, t] * b[a * jf + t]
            F[k, a] = v
    for t in range(jf):
        x[t] = b[t]
        x[N + t] = b[jf + t]
    for k in range(jf, N):
        sx = 0.0
        sy = 0.0
        for t in range(jf, k + 1):
            sx += Pzu_inv[k, t] * F[t, 0]
            sy += Pzu_inv[k, t] * F[t, 1]
        x[k] = sx
        x[N + k] = sy
    return nk


def feasible_point(
    qp: object, rows: np.ndarray, geo: object
) -> tuple[np.ndarray, np.ndarray] | None:
    """U0 of eq. (14) with ``rows`` active, as :func:`walkqp.solver.hotstart.feasible_point`.

    Returns (x0, kept rows), or None when ``rows`` is not sorted and unique
    (the caller then takes the Python version).
    """
    lay, d = qp.layout, qp.precomputed
    N = d.Pzu_inv.shape[0]
    r = np.asarray(rows, dtype=np.intp)
    x = np.empty(2 * N)
    kept = np.empty(max(r.shape[0], 1), dtype=np.intp)
    nf = lay.n_fixed if qp.b is not None else 0
    nk = _point(
        r, lay.row_sample, lay.row_edge, lay.sample_polygon, geo.start, geo.count, geo.vertices,
        geo.centroid, d.Pzu_inv, d.pred.Pzs, d.pred.Pzu, qp.state.reshape(-1),
        _EMPTY if qp.b is None else qp.b, nf, x, kept,
    )  # fmt: skip
    if nk < 0:
        return None
    return x, kept[:nk]


_EMPTY = np.zeros(0)
