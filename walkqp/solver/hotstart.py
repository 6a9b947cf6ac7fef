"""The paper's hot start: a guess of the active set and a feasible initial point.

Section III-C (guess) and III-D (feasible initial point) of Dimitrov et al.
(2008).  Both use the window layout only (which sample, polygon and edge each
row is), never the solution of the window being guessed.

Guess (III-C).  A row is the constraint c_k^j: edge j of the support polygon
of the sample at time t_k.  The next window's guess is built from the
previous window's final working set:

- o1, sliding: a constraint on a sample still inside the new window keeps its
  time, polygon and edge, so it moves to the new row index (with constant
  sampling the index drops by p^1, the row count of the sample that left:
  [100, 126, 266, 295, 296] -> [96, 122, 262, 291, 292] when p^1 = 4).  With
  variable sampling the time t_k may fall inside a new, longer interval; the
  constraint goes to the sample closing that interval, if it has the same
  polygon.
- split interval: when an edge is active at two adjacent samples and the new
  window samples the interval between them more finely (variable sampling:
  the fine front of the window grows), the new samples inside it get that
  edge too (the ZMP rides the edge from one end to the other, as after a
  push).
- end of the preview: a constraint on the *last* sample is an artefact of the
  finite preview (it bounds the ZMP where the preview ends); it follows the
  end of the window rather than time.  This holds for a lone row on the last
  sample, and under a constant grid also for two (a vertex) when the
  polygon of the last sample was seen by more than one sample (a vertex held
  at the end of the preview, as in turning walks; on a polygon seen by its
  one last sample the pair is o3's and slides by o1).  If the new last
  sample has the same
  polygon it is guessed on the new last sample; if the polygon changed to a
  double support, on the edge of the new polygon whose normal is closest.
  (Under variable sampling the rules of the next paragraph decide instead.)
- o3: when a new single support appears at the end of the preview, the two
  edges of the new foot facing away from the direction of travel (normal . d
  < 0 with d from the previous foot to the new one: the back edge and the
  inner side) are guessed active — "the last two regular constraints".  The
  irregular companion seen on HRP-2-like gains (alpha = 10, beta = 2): the
  inner side edge (the one facing the new foot) of the last sample of the
  previous single support becomes active too, and is guessed.

Turned feet (a yaw per footstep): edge j keeps its meaning from window to
window because a polygon's edge order depends on the polygon only
(:mod:`walkqp.mpc.gait`); the rules above read normals and centres only,
except "inner side" and "outer side", which are the foot's own left or right
(``_lateral``: the sign of the step along the foot's left direction
``[-sin yaw, cos yaw]``, the +-y of straight walks).

End of the preview under variable sampling (III-E.2).  The intervals tell
the schemes apart: a constant grid of T_N with its first interval split in
T_N / T_1 (constant sampling when T_1 = T_N, III-E.1 otherwise) has exactly
N = (t_N - t_1 + T_1) / T_N - 1 + T_N / T_1 samples; a finest-first
sequence of {20, 40, 60} ms (N = 32) has not.  Under variable sampling the
preview ends on a coarse grid that moves by T_1 per window while the support
changes stay put, so the grid phase of the last support cycles through
T_max / T_min = 3 windows and the end-of-preview constraints are set by that
phase, not carried over from the previous window:

- single support at the end: its outer side (the side away from the previous
  foot) is active at the last sample when its first sample closes a shortest
  interval (T_1, shorter than the interval after it: the sample whose interval
  length changes, once every third window) and the support ends less than
  3 T_N after the preview end, or when it ends exactly at the preview end;
- double support seen by its one last sample only: the edge on the outer side
  of the single support before it is active when that sample closes an
  interval no shorter than the one before (T_max: again every third window).

These two are irregular constraints in the paper's sense (tuned for alpha =
10, beta = 2, as o3's companion above).  Two rules hold with constant
sampling only: the release of the o3 back edge (under III-E.1 and III-E.2
that edge stays active) and, under III-E.1, the outer side of a support
ending exactly at the preview end (the split first interval leaves it
inactive; III-E.2 has it through the first rule above).

Feasible initial point (III-D, eq. 14).  Per axis ``U0 = Pzu^-1 (Z^f - Pzs
x_hat)``: each ZMP sample Z^f_k is placed at the centroid of its polygon,
on the midpoint of edge j if one row of the sample is guessed, or on the
vertex shared by two guessed adjacent edges.  Then U0 is feasible and the
guessed rows are active at it.  With fixed leading jerks (fast sampling,
16c) the trailing block of the triangular system is used: for lower
triangular Pzu, ``(Pzu^-1)[j:, j:] = (Pzu[j:, j:])^-1``.
"""

from __future__ import annotations

import bisect
import math
from typing import Any

import numpy as np
from numba import njit, types

from walkqp.mpc.footplan import Foot, rotation
from walkqp.mpc.gait import GeometryTable, geometry_table

__all__ = [
    "GeometryTable",
    "feasible_point",
    "free_feasible_point",
    "geometry_table",
    "guess_active_set",
    "guess_free_steps",
]
from walkqp.mpc.qp import WindowQP

_TOL_T = 1e-9


def _row_of(qp: WindowQP, k: int, polygon: int, edge: int) -> int | None:
    """Row index of edge ``edge`` of ``polygon`` at sample k, if that row exists."""
    lay = qp.layout
    if (
        k < 0
        or k >= lay.intervals.shape[0]
        or lay.sample_polygon.item(k) != polygon
        or lay.rows_per_sample.item(k) <= edge
    ):
        return None
    return lay.row_offsets.item(k) + edge


def _closest_edge(geo: GeometryTable, polygon: int, normal: np.ndarray) -> int:
    s, c = geo.start[polygon], geo.count[polygon]
    return int(np.argmax(geo.normals[s : s + c] @ normal))


def _lateral(d: np.ndarray, heading: float = 0.0) -> np.ndarray:
    """Unit lateral direction of a step d in the frame of a foot with yaw ``heading``.

    With ``v = [-sin heading, cos heading]`` the foot's left direction, the
    lateral direction is ``sign(d . v) v`` (+-y for feet aligned with x), or
    d itself (normalised) for a pure forward step.
    """
    if heading == 0.0:
        return (
            np.array([0.0, 1.0 if d[1] > 0 else -1.0])
            if abs(d[1]) > 1e-12
            else d / np.linalg.norm(d)
        )
    v = np.array([-np.sin(heading), np.cos(heading)])
    side = float(d @ v)
    return (1.0 if side > 0 else -1.0) * v if abs(side) > 1e-12 else d / np.linalg.norm(d)


def _heading(geo: GeometryTable, polygon: int) -> float:
    """Heading (radians) of a polygon of the table; 0 for tables without headings."""
    return 0.0 if geo.heading is None else geo.heading.item(polygon)


def _edge_towards(
    geo: GeometryTable, polygon: int, direction: np.ndarray, sign: float = 1.0
) -> int:
    """Edge of ``polygon`` whose outward normal is most (sign=1) or least (sign=-1) along ``direction``."""
    s, c = geo.start[polygon], geo.count[polygon]
    return int(np.argmax(sign * (geo.normals[s : s + c] @ direction)))


def _rows(out: list[int]) -> np.ndarray:
    """Sorted unique rows as an index array (numpy's default int is intp on 64-bit)."""
    return np.array(sorted(set(out))) if out else np.zeros(0, dtype=np.intp)


def guess_active_set(
    prev: WindowQP, working_set: np.ndarray, new: WindowQP, geo: GeometryTable
) -> np.ndarray:
    """The guess G for ``new`` from the previous window's final working set.

    Parameters
    ----------
    prev, new : consecutive windows.
    working_set : inequality rows of ``prev`` in its final working set (its
        active set at optimality, or the estimate of an interrupted solve).
    geo : polygon table of the gait.

    Returns
    -------
    Sorted, unique inequality row indices of ``new``.
    """
    pl, nl = prev.layout, new.layout
    last_prev, last_new = pl.intervals.shape[0] - 1, nl.intervals.shape[0] - 1
    new_span, prev_span = nl.polygon_span, pl.polygon_span
    last_poly = nl.sample_polygon.item(last_new)
    last_double = nl.sample_phase[last_new] == "double"
    times = nl.sample_times
    ints = nl.intervals
    t_end = times.item(last_new)
    # the kind of sampling, from the intervals alone: a constant grid of T_N covers
    # the preview (t_N - t_1 + T_1) with its first interval split into T_N / T_1
    # (III-E.1; T_1 = T_N: constant sampling, ``uniform``), or not (III-E.2)
    t_last, t_first = ints.item(last_new), ints.item(0)
    span = t_end - times.item(0) + t_first
    grid = abs(span / t_last - 1.0 + t_last / t_first - (last_new + 1)) < 1e-6
    uniform = grid and abs(t_first - t_last) < 1e-12
    # one gather per attribute, then plain Python over the few rows
    ws = np.asarray(working_set, dtype=np.intp)
    ks = pl.row_sample[ws]
    tks = pl.sample_times[ks]
    ks_ws = ks.tolist()
    polys, edges, tk_ws = pl.row_polygon[ws].tolist(), pl.row_edge[ws].tolist(), tks.tolist()
    at_last = ks_ws.count(last_prev)
    t_left = new.t + _TOL_T
    times_l: list[float] | None = None
    # _row_of inlined for the loop (it runs for every row of the working set)
    sp_item, off_item = nl.sample_polygon.item, nl.row_offsets.item
    out: list[int] = []
    runs: dict[int, tuple[int, int]] = {}
    for k, poly, edge, tk in zip(ks_ws, polys, edges, tk_ws, strict=True):
        if k == last_prev and (at_last == 1 or (grid and prev_span[poly][1] > prev_span[poly][0])):
            # end-of-preview constraint: follows the end of the window
            if not grid and (last_double or last_poly == poly):
                continue  # variable sampling: the terminal rules below decide
            if last_poly == poly:
                row = _row_of(new, last_new, poly, edge)
            elif last_double:
                row = _row_of(
                    new,
                    last_new,
                    last_poly,
                    _closest_edge(geo, last_poly, geo.normals[geo.start[poly] + edge]),
                )
            else:
                row = None  # a new single support: handled by o3 below
            if row is not None:
                out.append(row)
            continue
        if tk <= t_left:
            continue  # the sample left the window
        # o1: the first (last) sample of a polygon stays the first (last) sample of
        # that polygon; any other sample goes to the sample closing the interval
        # that holds t_k
        mine, before = new_span.get(poly), prev_span[poly]
        if mine is not None and k == before[0] and (before[1] > before[0] or at_last > 1):
            kn = mine[0]
        elif mine is not None and k == before[1] and k != last_prev:
            kn = mine[1]
        else:
            # the sample of the new window whose interval holds t_k (the same
            # time under constant sampling)
            if times_l is None:
                times_l = times.tolist()
            kn = bisect.bisect_left(times_l, tk - _TOL_T)
            if kn > last_new or sp_item(kn) != poly:
                continue  # (a sample of the same polygon has the same edges)
        out.append(off_item(kn) + edge)
        if grid:
            continue  # a constant grid never splits an interval of the previous window
        # edge active at two adjacent samples whose interval the new window splits
        # (its fine sampling grew): the ZMP rides the edge, so the new samples
        # inside that interval have it active too
        key = poly * 64 + edge
        seen = runs.get(key)
        if seen is not None and abs(seen[0] - k) == 1 and abs(seen[1] - kn) > 1:
            for j in range(min(seen[1], kn) + 1, max(seen[1], kn)):
                out.append(off_item(j) + edge)
        runs[key] = (k, kn)
    # the two rules below concern a single support at the end of the preview that is
    # new in this window or ends exactly there; in most windows neither applies
    new_foot = last_poly not in prev_span
    k0 = new_span[last_poly][0]
    if last_double:
        # variable sampling: a double support seen by one sample only, closing an
        # interval no shorter than the one before it, is pressed on its outer side
        # (the side of the single support before it)
        if (
            not grid
            and k0 == last_new
            and last_new > 0
            and ints.item(last_new) >= ints.item(k0 - 1) - 1e-12
        ):
            ps = nl.sample_polygon.item(k0 - 1)
            before = [
                p for p, (j0, _) in new_span.items() if p != ps and nl.sample_phase[j0] != "double"
            ]
            if before and nl.sample_phase[k0 - 1] != "double":
                out_dir = _lateral(geo.centre[ps] - geo.centre[before[-1]], _heading(geo, ps))
                row = _row_of(new, last_new, last_poly, _edge_towards(geo, last_poly, out_dir))
                if row is not None:
                    out.append(row)
        return _rows(out)
    to_end = geo.ends.item(last_poly) - t_end
    ends_here = uniform and abs(to_end) < 1e-9
    # variable sampling: the last support's first sample closes a shortest interval,
    # shorter than the next one (once every third window), and the support ends
    # less than 3 T_N after the preview; or it ends exactly at the preview end
    terminal = not grid and (
        abs(to_end) < 1e-9
        or (
            k0 < last_new
            and ints.item(k0) < ints.item(k0 + 1) - 1e-12
            and ints.item(k0) <= ints.item(0) + 1e-12
            and to_end < 3.0 * ints.item(last_new) - 1e-9
        )
    )
    if not (new_foot or ends_here or terminal):
        return _rows(out)
    phases = nl.sample_phase
    singles = [p for p, (k0, _) in new_span.items() if p != last_poly and phases[k0] != "double"]
    # o3: a new single support became visible at the end of the preview
    if new_foot and singles:
        before = singles[-1]
        d = geo.centre[last_poly] - geo.centre[before]
        s, c = geo.start[last_poly], geo.count[last_poly]
        along = geo.normals[s : s + c] @ d
        for j in [j for j in np.argsort(along)[:2] if along[j] < -1e-12]:
            row = _row_of(new, last_new, last_poly, int(j))
            if row is not None:
                out.append(row)
        first_b, last_b = new_span[before]
        inner = _edge_towards(geo, before, _lateral(d, _heading(geo, before)))
        # the irregular companion: the inner side of the previous foot, at its last sample
        if last_b < last_new:
            row = _row_of(new, last_b, before, inner)
            if row is not None:
                out.append(row)
        # ... and the back edge of that foot's o3 pair (at its first sample) is released
        if uniform and len(singles) >= 2:
            back = _edge_towards(geo, before, geo.centre[last_poly] - geo.centre[singles[-2]], -1.0)
            row = _row_of(new, first_b, before, back)
            if row is not None and back != inner:
                out = [r for r in out if r != row]
    # a single support ending exactly at the end of the preview: its outer side is active there
    if singles and (ends_here or terminal):
        d = geo.centre[last_poly] - geo.centre[singles[-1]]
        lateral = _lateral(d, _heading(geo, last_poly))
        row = _row_of(new, last_new, last_poly, _edge_towards(geo, last_poly, lateral))
        if row is not None:
            out.append(row)
    return _rows(out)


def feasible_point(
    qp: WindowQP, rows: np.ndarray, geo: GeometryTable
) -> tuple[np.ndarray, np.ndarray]:
    """U0 of eq. (14) with the ``rows`` active (Section III-D).

    Each sample's ZMP goes to its polygon's centroid, to the midpoint of a
    guessed edge, or to the vertex of two guessed adjacent edges.  Rows that
    cannot be active together at one sample (more than two, or two edges that
    are not adjacent) are dropped: the second return value is the rows kept.
    Samples whose jerks are fixed by equality rows (16c) keep them.
    """
    lay = qp.layout
    d = qp.precomputed
    poly = lay.sample_polygon
    Zf = geo.centroid[poly]  # (N, 2), a fresh array
    kept: list[int] = []
    by_sample: dict[int, list[int]] = {}
    for r in rows:
        by_sample.setdefault(int(lay.row_sample[r]), []).append(int(r))
    for k, rs in by_sample.items():
        p = int(poly[k])
        s, c = int(geo.start[p]), int(geo.count[p])
        rs.sort(key=lambda r: lay.row_edge[r])
        edges = [int(lay.row_edge[r]) for r in rs]
        if len(edges) >= 2 and edges[1] == edges[0] + 1:
            Zf[k] = geo.vertices[s + edges[1]]  # vertex b starts edge b and ends edge b - 1
            kept += rs[:2]
        elif len(edges) >= 2 and edges[0] == 0 and edges[-1] == c - 1:
            Zf[k] = geo.vertices[s]  # vertex 0 starts edge 0 and ends the last edge
            kept += [rs[0], rs[-1]]
        else:
            e = edges[0]
            Zf[k] = 0.5 * (geo.vertices[s + e] + geo.vertices[s + (e + 1) % c])
            kept.append(rs[0])
    j = lay.n_fixed
    if j == 0:
        U = d.Pzu_inv @ (Zf - d.pred.Pzs @ qp.state)  # eq. (14), both axes at once
    else:
        pred = d.pred
        fixed = np.column_stack([qp.b[:j], qp.b[j:]])
        free = Zf[j:] - pred.Pzs[j:] @ qp.state - pred.Pzu[j:, :j] @ fixed
        U = np.vstack([fixed, d.Pzu_inv[j:, j:] @ free])
    x0 = U.T.ravel()  # [U^x; U^y]
    kept.sort()
    return x0, np.asarray(kept, dtype=int)


# ------------------------------------------------- free footsteps (Herdt et al. 2010)
#
# A free-footstep window (walkqp.mpc.freesteps) has ZMP rows (sample, polygon, edge),
# the polygon being a foot (row_foot >= 0, fixed or variable) or the hull of two
# placed feet (row_foot = -1), then kinematic rows (step, edge).  The sliding guess
# (III-C) keys a ZMP row by its sample time, phase, foot and edge, and a kinematic row
# by its step and edge: at a support change the first step variable becomes a placed
# foot, so its kinematic rows leave and the others move up by one step (the key holds
# the foot id, not the position in x).

_ROW_ZMP, _ROW_STEP = 0, 1


def _is_free(qp: WindowQP) -> bool:
    return qp.layout.row_kind is not None


class _FreeRows:
    """Row lookups in a free-step layout: (sample, foot, edge) and (step, edge) -> row.

    Reads the layout's arrays through Python lists of the few entries it needs
    (o3 for a new step, :func:`_new_step_rows`, looks up a handful of rows: numpy's
    per-element indexing would cost more than the lookups)."""

    def __init__(self, lay: Any) -> None:
        self.lay = lay
        self.N = N = lay.n_samples
        self.times = lay.sample_times.tolist()
        self.offsets = lay.row_offsets.tolist()
        self.per_sample = lay.rows_per_sample.tolist()
        m_z = self.offsets[-1] + self.per_sample[-1] if N else 0
        feet = lay.row_foot[m_z:].tolist()
        self.steps: dict[int, tuple[int, int]] = {}
        start = m_z
        for f in lay.step_foot:
            c = feet.count(f)
            self.steps[f] = (start, c)
            start += c

    def sample_at(self, t: float) -> int | None:
        """The sample at time t, if the window has one."""
        times = self.times
        k = bisect.bisect_left(times, t - _TOL_T)
        return k if k < self.N and abs(times[k] - t) < _TOL_T else None

    def zmp(self, k: int | None, foot: int, edge: int) -> int | None:
        if k is None or edge >= self.per_sample[k]:
            return None
        s = self.offsets[k]
        return s + edge if self.lay.row_foot.item(s) == foot else None

    def step(self, f: int, edge: int) -> int | None:
        s = self.steps.get(f)
        return None if s is None or edge >= s[1] else s[0] + edge

    def step_rows(self, f: int) -> list[int]:
        s = self.steps.get(f)
        return [] if s is None else list(range(s[0], s[0] + s[1]))


def _mirrored(normal: np.ndarray, yaw_from: float, yaw_to: float) -> np.ndarray:
    """A normal in the frame of yaw ``yaw_from``, mirrored left/right, in the frame ``yaw_to``."""
    local = rotation(yaw_from).T @ normal
    return rotation(yaw_to) @ np.array([local[0], -local[1]])


#: verdicts of :func:`_slide_free`: the guess is complete; a new step entered the
#: preview (the Python rules of :func:`_new_step_rows` follow); the samples may call
#: for the outer side rule (call again with the phases' verdict and the side); a working
#: row is out of range, or a window has no samples
_DONE, _NEW_STEPS, _NEED_OUTER, _OUT_OF_RANGE = 0, 1, 2, 3
#: ``outer`` of :func:`_slide_free`: not yet known; the rule holds (the side given); not
_OUTER_UNKNOWN, _OUTER_HOLDS, _OUTER_NOT = 0, 1, 2


@njit(cache=True, nogil=True)
def _first_of(poly, k):  # noqa: ANN001, ANN202
    """The first sample of the polygon of sample k: ``polygon_span[poly[k]][0]``, the span
    being derived from ``sample_polygon`` (:class:`walkqp.mpc.qp.WindowLayout`, and the
    free-step builder's pattern)."""
    p = poly[k]
    j = 0
    while poly[j] != p:
        j += 1
    return j


def _slide_free_signatures() -> list:
    """The two signatures of :func:`_slide_free`: its arrays all writable (windows after a
    pipe), all read-only (the shared rows of windows built in this process).  Compiled
    (or loaded from numba's cache) at import, never in a timed solve; a window with
    some arrays read-only takes the second (a safe conversion, no new compilation)."""
    out = []
    for ro in (False, True):
        i1 = types.Array(types.int64, 1, "C", readonly=ro)
        f1 = types.Array(types.float64, 1, "C", readonly=ro)
        f2 = types.Array(types.float64, 2, "C", readonly=ro)
        ret = types.Tuple((types.int64, types.Array(types.int64, 1, "C"), types.int64))
        prev_args = (i1, i1, i1, i1, i1, i1, i1, f1, i1)  # ws, kind .. offsets, times, steps
        new_args = (i1, i1, i1, i1, f1, i1, f2)  # foot .. per_sample, times, steps, normals
        out.append(ret(*prev_args, *new_args, types.int64, types.float64, types.float64))
    return out


@njit(_slide_free_signatures(), cache=True, nogil=True)
def _slide_free(
    ws,
    p_kind,
    p_sample,
    p_foot,
    p_edge,
    p_poly,
    p_offsets,
    p_times,
    p_steps,
    n_foot,
    n_poly,
    n_offsets,
    n_per_sample,
    n_times,
    n_steps,
    n_normal,
    outer,
    out_x,
    out_y,
):
    """The compiled part of :func:`guess_free_steps`: (verdict, rows, irregular row).

    ``p_*`` the previous window's layout arrays, ``n_*`` the new window's
    (``*_steps`` its ``step_ids``); ``outer`` says whether the irregular outer side
    rule holds (``_OUTER_HOLDS``: ``(out_x, out_y)`` is the outer side of the foot of
    the new last sample), as far as the sample phases (strings) go, which the kernel
    does not read.  The rules of the previous working set's rows (kinematic, end of
    the window, o1) and the irregular outer side, as in the Python rules they
    replace.  ``_DONE``: rows is the guess, sorted and unique; ``_NEW_STEPS``: rows
    are those of the working set's rows in their order (duplicates kept) and the
    irregular row (-1 for none) is apart, for :func:`_new_step_rows`;
    ``_NEED_OUTER``: ``outer`` is ``_OUTER_UNKNOWN`` and the samples (the last
    support as long as the double support before it) call for the rule: k0, the
    first sample of the last polygon, in the third place (the caller reads the
    phases, in one window in about forty); ``_OUT_OF_RANGE``: the offending index
    in the third place (0 with no rows: a window without samples).

    The outer side's dots ``n . v`` are ``n_x v_x + n_y v_y``, where numpy's ``@``
    (BLAS) may fuse a multiply-add: they can differ in the last bit, which could
    change the row only at a tie of two edges or a dot within a bit of ``1 - 1e-6``
    (with yaw 0, ``v = (0, +-1)``, they are exact).
    """
    m = p_kind.shape[0]
    n_ws = ws.shape[0]
    N_prev, N_new = p_poly.shape[0], n_poly.shape[0]
    rows = np.empty(n_ws + 1, dtype=np.int64)
    if N_prev == 0 or N_new == 0:
        return _OUT_OF_RANGE, rows[:0].copy(), 0
    at_last = 0
    for i in range(n_ws):
        r = ws[i]
        if r < -m or r >= m:
            return _OUT_OF_RANGE, rows[:0].copy(), r
        if r < 0:
            r += m
        if p_kind[r] == _ROW_ZMP and p_sample[r] == N_prev - 1:
            at_last += 1
    seen_before = _first_of(p_poly, N_prev - 1) < N_prev - 1
    # the kinematic rows of each step of the new window: contiguous, step by step
    n_st = n_steps.shape[0]
    m_z = n_offsets[N_new - 1] + n_per_sample[N_new - 1]
    st_start = np.empty(n_st, dtype=np.int64)
    st_count = np.empty(n_st, dtype=np.int64)
    s0 = m_z
    for j in range(n_st):
        c = 0
        for r in range(m_z, n_foot.shape[0]):
            if n_foot[r] == n_steps[j]:
                c += 1
        st_start[j] = s0
        st_count[j] = c
        s0 += c
    last_new = n_foot[n_offsets[N_new - 1]]
    n = 0
    for i in range(n_ws):
        r = ws[i]
        if r < 0:
            r += m
        foot, edge = p_foot[r], p_edge[r]
        if p_kind[r] == _ROW_STEP:  # (f, e) while f is a variable
            j = n_st - 1
            while j >= 0 and n_steps[j] != foot:
                j -= 1
            if j >= 0 and edge < st_count[j]:
                rows[n] = st_start[j] + edge
                n += 1
            continue
        k = p_sample[r]
        kp_foot = p_foot[p_offsets[k]]
        if (
            k == N_prev - 1
            and at_last == 1
            and seen_before
            and p_poly[k] == n_poly[N_new - 1]
            and kp_foot == last_new
        ):
            kn = N_new - 1  # a lone row on the last sample follows the end of the window
        else:
            t = p_times[k]  # o1: the sample at the same time (bisect_left, then the match)
            lo, hi = 0, N_new
            while lo < hi:
                mid = (lo + hi) // 2
                if n_times[mid] < t - _TOL_T:
                    lo = mid + 1
                else:
                    hi = mid
            if not (lo < N_new and abs(n_times[lo] - t) < _TOL_T):
                continue
            kn = lo
            if not (p_poly[k] == n_poly[kn] and kp_foot == n_foot[n_offsets[kn]]):
                continue
        if edge < n_per_sample[kn] and n_foot[n_offsets[kn]] == foot:
            rows[n] = n_offsets[kn] + edge
            n += 1
    # irregular: the outer side of a single support at the end of the preview that has
    # lasted as long as the double support before it
    irregular = -1
    k0 = _first_of(n_poly, N_new - 1)
    if last_new >= 0 and k0 > 0 and outer != _OUTER_NOT:
        d0 = _first_of(n_poly, k0 - 1)
        c = n_per_sample[N_new - 1]
        if N_new - k0 == k0 - d0 and d0 > 0 and c > 0:
            if outer == _OUTER_UNKNOWN:
                return _NEED_OUTER, rows[:0].copy(), k0
            s = n_offsets[N_new - 1]
            best, j = n_normal[s, 0] * out_x + n_normal[s, 1] * out_y, 0
            for e in range(1, c):  # np.argmax: the first maximum, or the first NaN
                if np.isnan(best):
                    break
                v = n_normal[s + e, 0] * out_x + n_normal[s + e, 1] * out_y
                if np.isnan(v) or v > best:
                    best, j = v, e
            if best > 1.0 - 1e-6:
                irregular = s + j
    new_step = False
    if p_steps.shape[0] > 0:
        for j in range(n_st):
            known = False
            for i in range(p_steps.shape[0]):
                if p_steps[i] == n_steps[j]:
                    known = True
            if not known:
                new_step = True
    if new_step:
        return _NEW_STEPS, rows[:n].copy(), irregular
    if irregular >= 0:
        rows[n] = irregular
        n += 1
    # sorted and unique (a handful of rows: insertion sort)
    for i in range(1, n):
        v = rows[i]
        j = i - 1
        while j >= 0 and rows[j] > v:
            rows[j + 1] = rows[j]
            j -= 1
        rows[j + 1] = v
    u = 0
    for i in range(n):
        if u == 0 or rows[i] != rows[u - 1]:
            rows[u] = rows[i]
            u += 1
    return _DONE, rows[:u].copy(), irregular


def guess_free_steps(prev: WindowQP, working_set: np.ndarray, new: WindowQP) -> np.ndarray:
    """The sliding guess (III-C) for a free-footstep window ``new`` from ``prev``'s working set.

    Rules (constant sampling, the only scheme of free steps):

    - o1: a ZMP row on a sample still in the window keeps its time, phase, foot and
      edge; a row whose polygon changed (a double support whose landed foot was
      placed: the foot's rectangle becomes the hull of both feet) is dropped;
    - a lone row on the last sample follows the end of the preview when the last
      polygon is the same and was seen before the last sample; otherwise (a polygon
      that first appeared on the last sample, or a new polygon at the end) it keeps
      its time, as o1;
    - a kinematic row (step f, edge e) stays on (f, e) while f is a variable;
    - o3 for steps: a step that appears at the end of the preview gets, mirrored
      left/right, the kinematic edges of the previous window's last step and the ZMP
      edge of that step's last sample, on the new last sample;
    - a single support that appears at the end of the preview on a foot already in it
      (after its double support) gets its outer side active on the last sample.

    Compiled (:func:`_slide_free`, numba, on the layouts' arrays): the rules of the
    working set's rows (kinematic, end of the preview, o1) and the last rule, the
    outer side, whose phase test (strings) is read here when the samples call for
    it, with a second call of the kernel (a window in about forty); the guess is
    sorted and made unique there.  Only when a new step entered the preview (a window
    in about forty too) does o3 for steps run in Python (:func:`_new_step_rows`) on
    the compiled rows.  The rows are those of the Python rules this replaced
    (``tests/test_guess_free_fast.py`` compares them on every window pair of the free
    scenarios).
    """
    pl, nl = prev.layout, new.layout
    ws = working_set
    if type(ws) is not np.ndarray or ws.dtype != np.intp or not ws.flags.c_contiguous:
        ws = np.ascontiguousarray(ws, dtype=np.intp)
    args = (
        ws, pl.row_kind, pl.row_sample, pl.row_foot, pl.row_edge, pl.sample_polygon,
        pl.row_offsets, pl.sample_times, pl.step_ids, nl.row_foot, nl.sample_polygon,
        nl.row_offsets, nl.rows_per_sample, nl.sample_times, nl.step_ids, nl.row_normal,
    )  # fmt: skip
    verdict, rows, irregular = _slide_free(*args, _OUTER_UNKNOWN, 0.0, 0.0)
    if verdict == _NEED_OUTER:
        phase, k0 = nl.sample_phase, irregular
        if phase[-1] != "double" and phase[k0 - 1] == "double":
            # lateral(last_foot, inner=False): R(yaw) @ [0, side]
            plan, foot = new.geometry, nl.row_foot.item(nl.row_offsets.item(-1))
            side = 1.0 if plan.side[foot] == "left" else -1.0
            c, s = math.cos(plan.yaw(foot)), math.sin(plan.yaw(foot))
            lat = (c * 0.0 + -s * side, s * 0.0 + c * side)
            verdict, rows, irregular = _slide_free(*args, _OUTER_HOLDS, *lat)
        else:
            verdict, rows, irregular = _slide_free(*args, _OUTER_NOT, 0.0, 0.0)
    if verdict == _DONE:
        return rows
    if verdict == _OUT_OF_RANGE:
        if pl.sample_polygon.shape[0] == 0 or nl.sample_polygon.shape[0] == 0:
            raise IndexError("a window with no samples")
        raise IndexError(
            f"index {irregular} is out of bounds for axis 0 with size {pl.row_kind.shape[0]}"
        )
    out = _new_step_rows(prev, ws, new, rows.tolist())
    if irregular >= 0:
        out.append(irregular)
    return _rows(out)


def _new_step_rows(prev: WindowQP, ws: np.ndarray, new: WindowQP, out: list[int]) -> list[int]:
    """o3 for steps (:func:`guess_free_steps`) on ``out``, the rows of ``ws``'s rules.

    A step of ``new`` that ``prev`` had not (with ``prev`` having steps): the mirrored
    kinematic edges of ``prev``'s last step g; when g's last sample had a ZMP row
    of ``ws`` and the new last sample is the new step's, those rows slid by time
    are dropped and the inner sides (g's at that sample, the new foot's at the
    last sample) are guessed.  Returns the new list.
    """
    pl, nl = prev.layout, new.layout
    plan = new.geometry
    N_prev, N_new = pl.n_samples, nl.n_samples
    look = _FreeRows(nl)

    def by_normal(candidates: list[int], normal: np.ndarray) -> None:
        if candidates:
            dots = nl.row_normal[candidates] @ normal
            j = int(np.argmax(dots))
            if dots[j] > 1.0 - 1e-6:
                out.append(candidates[j])

    def sample_rows(k: int) -> list[int]:
        s = look.offsets[k]
        return list(range(s, s + look.per_sample[k]))

    def lateral(foot: int, inner: bool) -> np.ndarray:
        side = 1.0 if plan.side[foot] == "left" else -1.0
        return rotation(plan.yaw(foot)) @ np.array([0.0, -side if inner else side])

    wsl = ws.tolist()
    kind_ws = pl.row_kind[ws].tolist()
    sample_ws = pl.row_sample[ws].tolist()
    foot_ws = pl.row_foot[ws].tolist()
    zmp_i = [i for i, kd in enumerate(kind_ws) if kd == _ROW_ZMP]
    new_steps = [f for f in nl.step_foot if f not in pl.step_foot]
    last_foot = nl.row_foot.item(look.offsets[N_new - 1])
    g = pl.step_foot[-1]
    pressed = [wsl[i] for i in zmp_i if sample_ws[i] == N_prev - 1 and foot_ws[i] == g]
    for f in new_steps:
        rows_f = look.step_rows(f)
        yg, yf = plan.yaw(plan.prev_of[g]), plan.yaw(plan.prev_of[f])
        for i, r in enumerate(wsl):
            if kind_ws[i] == _ROW_STEP and foot_ws[i] == g:
                by_normal(rows_f, _mirrored(pl.row_normal[r], yg, yf))
    if pressed and last_foot in new_steps:
        # the previous step turns its inner side to the new one, which is pressed
        # on its inner side at its first sample
        kn = look.sample_at(pl.sample_times.item(N_prev - 1))
        slid = {look.zmp(kn, g, pl.row_edge.item(r)) for r in pressed}
        out = [r for r in out if r not in slid]
        if kn is not None and nl.row_foot.item(look.offsets[kn]) == g:
            by_normal(sample_rows(kn), lateral(g, inner=True))
        by_normal(sample_rows(N_new - 1), lateral(last_foot, inner=True))
    return out


def free_feasible_point(
    qp: WindowQP,
    rows: np.ndarray,
    prev: WindowQP | None = None,
    prev_x: np.ndarray | None = None,
    tol: float = 1e-9,
) -> tuple[np.ndarray, np.ndarray]:
    """A feasible x0 = [U0^x, U0^y, F0^x, F0^y] of a free-footstep window (III-D extended).

    The step plan F0 is the previous solution's footsteps (the same foot ids: the plan
    shifted by the steps placed since), a new step at the centre of its reach polygon
    from the foot it steps from; if that plan breaks a kinematic row (it cannot when
    ``prev`` is the window before), every step goes to the centre of its reach polygon.
    Each ZMP sample Z^f_k is at the centre of its polygon (its foot at F0, or the hull),
    on the midpoint of a guessed edge, or on the vertex of two guessed adjacent edges,
    and ``U0 = Pzu^-1 (Z^f - Pzs x_hat)`` per axis (eq. 14).  Returns x0 and the
    guessed rows active at it (the others are dropped).
    """
    lay, d, plan = qp.layout, qp.precomputed, qp.geometry
    N, m = lay.n_samples, lay.n_steps
    placed = {int(r[0]): (np.array(r[1:3]), float(r[3])) for r in lay.placed}
    old: dict[int, np.ndarray] = {}
    if prev is not None and prev_x is not None and prev.layout.step_foot:
        Np, mp = prev.layout.n_samples, prev.layout.n_steps
        for j, f in enumerate(prev.layout.step_foot):
            old[f] = np.array([prev_x[2 * Np + j], prev_x[2 * Np + mp + j]])

    def plan_steps(use_old: bool) -> np.ndarray:
        F = np.zeros((m, 2))
        where = {f: pos for f, (pos, _) in placed.items()}
        for j, f in enumerate(lay.step_foot):
            if use_old and f in old:
                F[j] = old[f]
            else:
                p = plan.prev_of[f]
                yaw = placed[p][1] if p in placed else plan.yaw(p)
                F[j] = where[p] + rotation(yaw) @ plan.reach[plan.side[f]].centre
            where[f] = F[j]
        return F

    kin = np.flatnonzero(lay.row_kind == _ROW_STEP)
    F = plan_steps(True)
    xF = np.concatenate([F[:, 0], F[:, 1]])
    if len(kin) and np.max(qp.G[kin, 2 * N :] @ xF - qp.h[kin]) > tol:
        F = plan_steps(False)
        xF = np.concatenate([F[:, 0], F[:, 1]])
    var = {f: j for j, f in enumerate(lay.step_foot)}
    by_sample: dict[int, list[int]] = {}
    for r in rows:
        if lay.row_kind[r] == _ROW_ZMP:
            by_sample.setdefault(int(lay.row_sample[r]), []).append(int(r))
    Zf = np.zeros((N, 2))
    for k in range(N):
        s, c = int(lay.row_offsets[k]), int(lay.rows_per_sample[k])
        foot = int(lay.row_foot[s])
        if foot >= 0:
            yaw = placed[foot][1] if foot in placed else plan.yaw(foot)
            R = rotation(yaw)
            centre = placed[foot][0] if foot in placed else F[var[foot]]
            verts = plan.foot.vertices @ R.T + centre
        else:
            ph = plan.timeline.phases[int(lay.sample_polygon[k])]
            a, b = min(ph.feet), max(ph.feet)
            verts = plan.hull(_as_foot(a, placed, plan), _as_foot(b, placed, plan)).vertices
            centre = verts.mean(axis=0)
        edges = sorted(int(lay.row_edge[r]) for r in by_sample.get(k, []))
        if len(edges) >= 2 and edges[1] == edges[0] + 1:
            Zf[k] = verts[edges[1]]
        elif len(edges) >= 2 and edges[0] == 0 and edges[-1] == c - 1:
            Zf[k] = verts[0]
        elif edges:
            e = edges[0]
            Zf[k] = 0.5 * (verts[e] + verts[(e + 1) % c])
        else:
            Zf[k] = centre if foot >= 0 else verts.mean(axis=0)
    U = d.Pzu_inv @ (Zf - d.pred.Pzs @ qp.state)  # eq. (14), both axes
    x0 = np.concatenate([U[:, 0], U[:, 1], xF])
    res = qp.G @ x0 - qp.h
    rows = np.asarray(rows, dtype=np.intp)
    kept = rows[np.abs(res[rows]) <= tol] if len(rows) else rows
    return x0, np.sort(kept).astype(int)


def _as_foot(i: int, placed: dict, plan: Any) -> Foot:
    """A foot of a window's ``placed`` table as a :class:`walkqp.mpc.footplan.Foot`."""
    pos, yaw = placed[i]
    return Foot(i, plan.side[i], float(pos[0]), float(pos[1]), yaw)
