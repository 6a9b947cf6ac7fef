"""The structure of a window QP, and the tables that make the dense build a gather.

Every inequality row r of a window (eq. 5, 9, 10) constrains one ZMP sample
k_r with one unit edge normal a_r = (a_x, a_y) and offset b_r::

    a_x z^x_k + a_y z^y_k <= b_r,     Z = Pzs x_hat + Pzu U     (7)

so with Z0 = Pzs [x_hat, y_hat] (N, 2), the free response of both axes,

    (G U)_r = a_x (Pzu U^x)_k + a_y (Pzu U^y)_k
    h_r     = b_r - a_x Z0^x_k - a_y Z0^y_k

and the dense row is ``G_r = [a_x Pzu_k, a_y Pzu_k]`` (Pzu_k row k of the N x N
lower-triangular Pzu).  :class:`WindowStructure` holds exactly these pieces
(what a structured solver needs instead of the dense 2N-column G);
:class:`RowTable` holds, for one sampling sequence, every product
``[a_x Pzu_k, a_y Pzu_k]`` for every distinct normal a of the gait and every
sample k, so that the dense G of any window is one row gather
``table[normal_id * N + k]``: the products are computed once per sequence,
not once per window.  :class:`EdgeTable` is the gait's polygons as one flat
table of rows, each with the id of its (exactly) distinct normal.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from walkqp.mpc.gait import Timeline

_KIND_CODE = {"left": 0, "right": 1, "double": 2}


@dataclass(frozen=True)
class EdgeTable:
    """Every support polygon of a timeline as one flat table of edge rows.

    Phase p owns rows ``start[p] : start[p] + count[p]`` (edge j of phase p is
    row ``start[p] + j``, in the polygon's edge order).

    Attributes
    ----------
    start, count : (n_phases,) int
    normals : (n_rows, 2) unit outward normals a_r.
    offsets : (n_rows,) b_r of ``a_r . z <= b_r``.
    normal_id : (n_rows,) int, index of each row's normal in ``unique_normals``.
    unique_normals : (S, 2) the distinct normals (exact float equality).
    centres : (n_phases, 2) S_ref of each phase (eq. 11).
    kinds : (n_phases,) object array of ``"left"``/``"right"``/``"double"``.
    signature : (n_phases,) int, ``4 count + kind code``: two runs of phases
        with equal signatures have the same rows and support kinds.
    """

    start: np.ndarray
    count: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    normal_id: np.ndarray
    unique_normals: np.ndarray
    centres: np.ndarray
    kinds: np.ndarray
    signature: np.ndarray

    @classmethod
    def from_timeline(cls, timeline: Timeline) -> EdgeTable:
        ph = timeline.phases
        count = np.array([p.polygon.n_edges for p in ph], dtype=int)
        start = np.concatenate(([0], np.cumsum(count)[:-1])).astype(int)
        normals = np.vstack([p.polygon.normals for p in ph])
        unique, inverse = np.unique(normals, axis=0, return_inverse=True)
        kinds = np.empty(len(ph), dtype=object)
        kinds[:] = [p.kind for p in ph]
        return cls(
            start=start,
            count=count,
            normals=normals,
            offsets=np.concatenate([p.polygon.offsets for p in ph]),
            normal_id=np.asarray(inverse, dtype=np.intp).reshape(-1),
            unique_normals=unique,
            centres=np.array([p.polygon.centre for p in ph]),
            kinds=kinds,
            signature=4 * count + np.array([_KIND_CODE[p.kind] for p in ph], dtype=int),
        )


@dataclass(frozen=True)
class RowTable:
    """All dense constraint rows of one sampling sequence, for every distinct normal.

    ``rows[s * N + k] = [a^s_x Pzu_k, a^s_y Pzu_k]`` (2N columns), so that the
    dense G of a window is ``rows[normal_id * N + row_sample]`` (``edge_row``
    is ``normal_id * N`` for each row of the :class:`EdgeTable`), bit for bit
    the product ``a_r * Pzu_k`` (each entry is the same single float product).
    Size ``S N 2N`` doubles.
    """

    N: int
    rows: np.ndarray
    edge_row: np.ndarray

    @classmethod
    def build(cls, Pzu: np.ndarray, edges: EdgeTable) -> RowTable:
        """The table of one sequence's Pzu (N, N) for the gait's distinct normals."""
        N = Pzu.shape[0]
        un = edges.unique_normals
        rows = (un[:, None, :, None] * Pzu[None, :, None, :]).reshape(un.shape[0] * N, 2 * N)
        return cls(N=N, rows=rows, edge_row=edges.normal_id * N)

    def gather(self, normal_id: np.ndarray, row_sample: np.ndarray) -> np.ndarray:
        """Dense G (m, 2N) of rows with these normal ids and sample indices."""
        return self.rows.take(normal_id * self.N + row_sample, axis=0)


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class RowPattern:
    """The row bookkeeping of every window with one relative phase pattern.

    A window's samples 0..N-1 lie in phases ``phase = p0 + rel`` (nondecreasing);
    its rows are those of samples ``first..N-1``.  Everything here depends
    only on ``(first, rel)`` and the signatures of phases p0..p0 + rel[-1]
    (their edge counts and support kinds), not on p0 itself, so windows one
    gait period apart share it.  The arrays are read-only (shared).

    Attributes
    ----------
    row_sample, row_edge : (m,) int, the sample and edge index of each row.
    rel_flat : (m,) int, each row's index in the :class:`EdgeTable` minus ``start[p0]``.
    rel_polygon : (m,) int, each row's phase minus p0.
    rows_per_sample, row_offsets : (N,) int (0 rows before ``first``).
    runs : tuple of (phase - p0, first sample, last sample), one per phase, in order.
    sample_phase : tuple of str, the support kind of each sample.
    """

    row_sample: np.ndarray
    row_edge: np.ndarray
    rel_flat: np.ndarray
    rel_polygon: np.ndarray
    rows_per_sample: np.ndarray
    row_offsets: np.ndarray
    runs: tuple[tuple[int, int, int], ...]
    sample_phase: tuple[str, ...]

    @classmethod
    def build(cls, phase: np.ndarray, first: int, edges: EdgeTable) -> RowPattern:
        """The pattern of a window with (absolute, nondecreasing) ``phase`` per sample."""
        N = phase.shape[0]
        p0 = int(phase[0])
        rows_per = np.zeros(N, dtype=int)
        rows_per[first:] = edges.count[phase[first:]]
        row_offsets = np.concatenate(([0], np.cumsum(rows_per)[:-1])).astype(int)
        row_sample = np.repeat(np.arange(N), rows_per)
        row_edge = np.arange(row_sample.shape[0]) - row_offsets[row_sample]
        row_polygon = phase[row_sample]
        flat = edges.start[row_polygon] + row_edge
        cut = np.flatnonzero(phase[1:] != phase[:-1])
        run_first = np.concatenate(([0], cut + 1)).tolist()
        run_last = np.concatenate((cut, [N - 1])).tolist()
        runs = tuple((int(phase[a]) - p0, a, b) for a, b in zip(run_first, run_last, strict=True))
        sample_phase: tuple[str, ...] = ()
        for rel, a, b in runs:
            sample_phase += (str(edges.kinds[p0 + rel]),) * (b - a + 1)
        return cls(
            row_sample=_readonly(row_sample),
            row_edge=_readonly(row_edge),
            rel_flat=_readonly(flat - edges.start[p0]),
            rel_polygon=_readonly(row_polygon - p0),
            rows_per_sample=_readonly(rows_per),
            row_offsets=_readonly(row_offsets),
            runs=runs,
            sample_phase=sample_phase,
        )

    def polygon_span(self, p0: int) -> dict[int, tuple[int, int]]:
        """Polygon id -> (first sample, last sample) for a window starting in phase p0."""
        return {p0 + r: (a, b) for r, a, b in self.runs}


def dense_rows(normals: np.ndarray, Pzu: np.ndarray, row_sample: np.ndarray) -> np.ndarray:
    """``[a_x Pzu_k, a_y Pzu_k]`` for each row (m, 2N), by one broadcast product.

    Same floats as :meth:`RowTable.gather`; used where a table is not kept
    (a table over the size limit) and for a few working rows.
    """
    m, N = row_sample.shape[0], Pzu.shape[0]
    return (normals[:, :, None] * Pzu[row_sample][:, None, :]).reshape(m, 2 * N)


@dataclass(frozen=True)
class WindowStructure:
    """What a structured solver needs of a window's constraints, without the dense G.

    With ``U = [U^x; U^y]`` (2N,), row r constrains sample ``k = row_sample[r]``::

        (G U)_r = nx_r (Pzu U^x)_k + ny_r (Pzu U^y)_k
        h_r     = offsets_r - nx_r Z0[k, 0] - ny_r Z0[k, 1]

    Attributes
    ----------
    row_sample : (m,) int, the sample k of each row.
    normals : (m, 2) unit outward normal (nx, ny) of each row.
    offsets : (m,) the polygon offset b_r of each row (``a_r . z <= b_r``).
    Pzu : (N, N) lower-triangular ZMP jerk response (eq. 7), the same for both axes.
    Pzs : (N, 3) ZMP state response (eq. 7).
    state : (3, 2) the window's x_hat, y_hat.
    Z0 : (N, 2) ``Pzs [x_hat, y_hat]``: the ZMP with zero jerk, per axis
        (computed on first read).
    """

    row_sample: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    Pzu: np.ndarray
    Pzs: np.ndarray
    state: np.ndarray

    @cached_property
    def Z0(self) -> np.ndarray:
        return self.Pzs @ self.state

    @property
    def N(self) -> int:
        return int(self.Pzu.shape[0])

    @property
    def m(self) -> int:
        return int(self.row_sample.shape[0])

    def zmp(self, U: np.ndarray) -> np.ndarray:
        """Z = Z0 + Pzu [U^x, U^y] (N, 2): two triangular products (eq. 7)."""
        N = self.N
        return self.Z0 + self.Pzu @ np.column_stack([U[:N], U[N:]])

    def GU(self, U: np.ndarray) -> np.ndarray:
        """G U (m,) through the two products Pzu U^x, Pzu U^y and the normals."""
        N = self.N
        zx = self.Pzu @ U[:N]
        zy = self.Pzu @ U[N:]
        k = self.row_sample
        return self.normals[:, 0] * zx[k] + self.normals[:, 1] * zy[k]

    def h(self) -> np.ndarray:
        """h (m,) = b - nx Z0^x_k - ny Z0^y_k."""
        k = self.row_sample
        return (
            self.offsets - self.normals[:, 0] * self.Z0[k, 0] - self.normals[:, 1] * self.Z0[k, 1]
        )

    def slack(self, U: np.ndarray) -> np.ndarray:
        """h - G U (m,): >= 0 on feasible rows, as distances in metres (unit normals)."""
        Z = self.zmp(U)
        k = self.row_sample
        return self.offsets - self.normals[:, 0] * Z[k, 0] - self.normals[:, 1] * Z[k, 1]

    def G_rows(self, rows: np.ndarray) -> np.ndarray:
        """The dense rows ``G[rows]`` (len(rows), 2N), e.g. the working set's."""
        rows = np.asarray(rows, dtype=np.intp)
        return dense_rows(self.normals[rows], self.Pzu, self.row_sample[rows])

    def dense_G(self) -> np.ndarray:
        """The whole dense G (m, 2N)."""
        return dense_rows(self.normals, self.Pzu, self.row_sample)
