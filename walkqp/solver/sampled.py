r"""Constraint rows that are sampled, weighted rows of one small matrix: G without the dense G.

The walking window's inequality rows (Dimitrov et al., eq. 5, 9, 10) are

    G_r = [a^x_r M_{k_r},  a^y_r M_{k_r}]          (one row r per edge of a sample k_r)

with M = Pzu (N x N, lower triangular, eq. 7) and a_r a unit normal: G = E (I_2 (x) M)
with E holding one normal per row.  :class:`SampledRows` is that operator.  It has
the part of the ndarray interface the active-set method uses (``shape``, ``dot``,
``@``, row indexing, ``take``) so the same code runs on it or on a dense array,
with the same iterates:

* ``G x`` costs one (N x N) x (N x 2) product ``Z = M [x^x, x^y]`` and a gather
  ``a^x_r Z_{k_r, x} + a^y_r Z_{k_r, y}``, instead of an (m x 2N) product: at
  N = 75, m ~ 316, about 11 k multiply-adds instead of 47 k, and no 380 kB G to
  read;
* only the rows the method needs (the working set, a blocking row) are formed
  densely, when it needs them.

The solver knows nothing of walking: any G of this form fits.
"""

from __future__ import annotations

import numpy as np


class SampledRows:
    """``G`` with row r = ``[nx_r M[k_r], ny_r M[k_r]]`` for an (N, N) matrix M.

    Parameters
    ----------
    M : (N, N) array (e.g. Pzu).
    k : (m,) int array, the row of M each constraint samples.
    normals : (m, 2) array, (nx_r, ny_r) per constraint.
    """

    __slots__ = ("M", "k", "nx", "ny", "N", "m", "_k2", "shape", "size")
    ndim = 2
    dtype = np.dtype(float)

    def __init__(self, M: np.ndarray, k: np.ndarray, normals: np.ndarray) -> None:
        self.M = np.asarray(M, dtype=float)
        self.k = np.asarray(k, dtype=np.intp)
        normals = np.asarray(normals, dtype=float)
        self.nx = np.ascontiguousarray(normals[:, 0])
        self.ny = np.ascontiguousarray(normals[:, 1])
        self.N = int(self.M.shape[0])
        self.m = int(self.k.shape[0])
        self._k2 = 2 * self.k  # index of Z[k, 0] in Z.ravel() for a C-ordered (N, 2) Z
        self.shape = (self.m, 2 * self.N)
        self.size = self.m * 2 * self.N

    def dot(self, x: np.ndarray) -> np.ndarray:
        """``G x`` (m,) as ``nx * (M x^x)[k] + ny * (M x^y)[k]``."""
        x = np.asarray(x, dtype=float)
        if x.ndim != 1:
            return self.dense().dot(x)
        Z = self.M.dot(x.reshape(2, self.N).T).ravel()  # (N, 2) C-ordered: [zx_0, zy_0, ...]
        out = self.nx * Z.take(self._k2)
        out += self.ny * Z.take(self._k2 + 1)
        return out

    __matmul__ = dot

    def rows(self, idx: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The dense rows ``G[idx]`` (len(idx), 2N), into ``out`` if given."""
        idx = np.asarray(idx, dtype=np.intp).reshape(-1)
        N = self.N
        Mk = self.M.take(self.k.take(idx), axis=0)
        if out is None:
            out = np.empty((idx.shape[0], 2 * N))
        np.multiply(self.nx.take(idx)[:, None], Mk, out=out[:, :N])
        np.multiply(self.ny.take(idx)[:, None], Mk, out=out[:, N:])
        return out

    def take(self, idx: np.ndarray, axis: int = 0, out: np.ndarray | None = None) -> np.ndarray:
        """``ndarray.take`` along the rows (axis 0 only)."""
        if axis != 0:
            raise ValueError("SampledRows.take: rows only (axis=0)")
        return self.rows(idx, out)

    def __getitem__(self, key: object) -> np.ndarray:
        """Row ``i`` (2N,), or the rows of an index list / array / boolean mask (k, 2N)."""
        if isinstance(key, (int, np.integer)):
            i = int(key)
            if i < 0:
                i += self.m
            return self.rows(np.array([i]))[0]
        arr = np.asarray(key)
        if arr.dtype == bool:
            arr = np.flatnonzero(arr)
        return self.rows(arr)

    def __len__(self) -> int:
        return self.m

    def dense(self) -> np.ndarray:
        """The whole dense G (m, 2N)."""
        return self.rows(np.arange(self.m))

    def __array__(self, dtype: object = None, copy: object = None) -> np.ndarray:
        d = self.dense()
        return d if dtype is None else d.astype(dtype)
