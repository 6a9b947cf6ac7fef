"""Warm-start shifting: the previous window's primal, duals and working set, one sample on.

``x = [U^x; U^y]`` with ``N = qp.layout.n_samples`` jerks per axis; the warm
start drops the first jerk of each axis and repeats the last one
(:func:`shift_primal`).  If ``previous_qp`` has another ``n_samples``, no shift
is applied (and no warm start at all if the sizes differ).  Dual / working
set shifts (:func:`row_shift_map`) map each row of the new window to the row of
the previous window with the same polygon id and edge and the next sample
(``row_sample + 1``); unmatched rows start inactive (zero multiplier).  Warm
data is only taken from a ``previous`` outcome with ``found`` True.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from walkqp.backends.contract import SolveOutcome, _active_mask
from walkqp.mpc.qp import WindowQP


def shift_primal(
    qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
) -> np.ndarray | None:
    """Previous window's x shifted by one sample, or None if unusable.

    ``x = [U^x; U^y]`` with ``N`` jerks per axis: drop the first jerk of each
    axis and repeat the last one.  Falls back to the unshifted x when the
    previous window had another number of samples (or the layout is not
    ``2 N`` variables), and to None when the sizes differ or ``previous`` is
    missing, failed or non-finite.
    """
    if previous is None or not previous.found or previous.x is None:
        return None
    if getattr(qp, "formulation", "condensed") != "condensed":
        return _shift_formed(qp, previous, previous_qp)
    x = np.asarray(previous.x, dtype=float)
    n = qp.n_vars
    if x.shape != (n,) or not np.all(np.isfinite(x)):
        return None
    try:
        N = int(qp.layout.n_samples)
        N_prev = int(previous_qp.layout.n_samples) if previous_qp is not None else -1
    except (AttributeError, TypeError, ValueError):
        return x.copy()
    if N_prev != N or 2 * N != n or N < 1:
        return x.copy()
    out = np.empty_like(x)
    for a in range(2):
        seg = x[a * N : (a + 1) * N]
        out[a * N : (a + 1) * N - 1] = seg[1:]
        out[(a + 1) * N - 1] = seg[-1]
    return out


def _shift_jerks(U: np.ndarray, N: int) -> np.ndarray:
    """``[U^x; U^y]`` one sample on: the first jerk of each axis dropped, the last repeated."""
    out = np.empty_like(U)
    for a in range(2):
        seg = U[a * N : (a + 1) * N]
        out[a * N : (a + 1) * N - 1] = seg[1:]
        out[(a + 1) * N - 1] = seg[-1]
    return out


def _shift_formed(qp: Any, previous: SolveOutcome, previous_qp: Any) -> np.ndarray | None:
    """The warm start of a formed window (:class:`walkqp.mpc.forms.FormedQP`): shift, then lift.

    The previous form's jerks ``U = w[u_index]`` are shifted one sample as in
    the condensed form, and the new form's states follow from them by the
    dynamics from the new window's state (``qp.lift``), so the start satisfies
    the dynamics rows exactly.  None when the previous window is missing or
    another size.
    """
    x = np.asarray(previous.x, dtype=float)
    if previous_qp is None or x.shape != (previous_qp.n_vars,) or not np.all(np.isfinite(x)):
        return None
    U = x[previous_qp.u_index]
    if U.shape != qp.u_index.shape:
        return None
    N = int(qp.layout.n_samples)
    if int(previous_qp.layout.n_samples) == N and N >= 1:
        U = _shift_jerks(U, N)
    return qp.lift(U)


def row_shift_map(prev_layout: Any, layout: Any) -> np.ndarray | None:
    """For each inequality row of ``layout``, the row of ``prev_layout`` it continues.

    Row ``i`` of the new window continues row ``j`` of the previous one when
    they have the same polygon id and edge index and
    ``prev.row_sample[j] == row_sample[i] + 1`` (one sample later in the
    previous window's numbering).  Returns an int array with ``-1`` for rows
    without predecessor, or None when the layouts lack the row bookkeeping or
    have different ``n_samples``.
    """
    try:
        ps = np.asarray(prev_layout.row_sample, dtype=int)
        pp = np.asarray(prev_layout.row_polygon, dtype=int)
        pe = np.asarray(prev_layout.row_edge, dtype=int)
        cs = np.asarray(layout.row_sample, dtype=int)
        cp = np.asarray(layout.row_polygon, dtype=int)
        ce = np.asarray(layout.row_edge, dtype=int)
        if int(prev_layout.n_samples) != int(layout.n_samples):
            return None
    except (AttributeError, TypeError, ValueError):
        return None
    if not (ps.shape == pp.shape == pe.shape and cs.shape == cp.shape == ce.shape):
        return None
    keys = {
        (int(s) - 1, int(p), int(e)): j
        for j, (s, p, e) in enumerate(zip(ps, pp, pe, strict=True))
        if s >= 1
    }
    return np.array(
        [keys.get((int(s), int(p), int(e)), -1) for s, p, e in zip(cs, cp, ce, strict=True)],
        dtype=int,
    )


class _ShiftCache:
    """Caches the row map between two layouts (the runner repeats solves)."""

    def __init__(self) -> None:
        self._key: tuple[int, int] | None = None
        self._refs: tuple[Any, Any] | None = None
        self._map: np.ndarray | None = None

    def get(self, prev_qp: WindowQP | None, qp: WindowQP) -> np.ndarray | None:
        if prev_qp is None:
            return None
        key = (id(prev_qp.layout), id(qp.layout))
        if key != self._key:
            self._map = row_shift_map(prev_qp.layout, qp.layout)
            if self._map is not None and (
                self._map.shape[0] != qp.n_ineq or np.any(self._map >= prev_qp.n_ineq)
            ):
                self._map = None
            self._key = key
            self._refs = (prev_qp.layout, qp.layout)  # keep ids valid
        return self._map

    def clear(self) -> None:
        self._key = self._refs = self._map = None


def _shift_rows(
    values: np.ndarray | None, m_prev: int, m: int, row_map: np.ndarray | None, fill: Any = 0.0
) -> np.ndarray | None:
    """Map per-row values of the previous window onto the current rows."""
    if values is None:
        return None
    values = np.asarray(values)
    if values.shape[0] != m_prev:
        return None
    if row_map is None:
        return values.copy() if m_prev == m else None
    out = np.full(m, fill, dtype=values.dtype)
    ok = row_map >= 0
    out[ok] = values[row_map[ok]]
    return out


def _warm_duals(
    qp: WindowQP,
    previous: SolveOutcome | None,
    previous_qp: WindowQP | None,
    cache: _ShiftCache,
) -> tuple[np.ndarray, np.ndarray]:
    """Shifted (z, y) of the previous outcome, zeros where unknown."""
    m, meq = qp.n_ineq, qp.n_eq
    z = np.zeros(m)
    y = np.zeros(meq)
    if previous is None or not previous.found or previous_qp is None:
        return z, y
    row_map = cache.get(previous_qp, qp)
    zs = _shift_rows(previous.z, previous_qp.n_ineq, m, row_map)
    if zs is not None and np.all(np.isfinite(zs)):
        z = np.maximum(zs, 0.0)
    if previous.y is not None and np.asarray(previous.y).shape == (meq,):
        ys = np.asarray(previous.y, dtype=float)
        if np.all(np.isfinite(ys)):
            y = ys.copy()
    return z, y


def _warm_working_set(
    qp: WindowQP,
    previous: SolveOutcome | None,
    previous_qp: WindowQP | None,
    cache: _ShiftCache,
) -> np.ndarray:
    """Boolean mask of current rows active in the previous (shifted) working set."""
    m = qp.n_ineq
    active = np.zeros(m, dtype=bool)
    if previous is None or not previous.found or previous_qp is None:
        return active
    mp = previous_qp.n_ineq
    prev_active = np.zeros(mp, dtype=bool)
    if previous.working_set is not None:
        ws = np.asarray(previous.working_set, dtype=int)
        ws = ws[(ws >= 0) & (ws < mp)]
        prev_active[ws] = True
    elif previous.z is not None and np.asarray(previous.z).shape == (mp,):
        prev_active = _active_mask(previous.z)
    else:
        return active
    shifted = _shift_rows(prev_active, mp, m, cache.get(previous_qp, qp), fill=False)
    return active if shifted is None else shifted.astype(bool)
