"""The active-set guess (III-C, III-E) precomputed per pair of window layouts.

:func:`walkqp.solver.hotstart.guess_active_set` is the reference and the
statement of the rules; this module computes the same guess
``G(W) = guess_active_set(prev, W, new, geo)`` in a few look-ups, because
almost everything the rules read does not depend on the working set W:

- the layouts of the previous and the new window (which sample, polygon and
  edge each row is, the sample times and intervals), and the geometry table
  of the gait, do not depend on the state: windows built at the same
  ``(t0, t_now)`` share one frozen :class:`walkqp.mpc.qp.WindowLayout`
  (:meth:`walkqp.mpc.window.WindowBuilder.frame`), so a pair of layouts
  identifies everything but W;
- each rule but one maps a *single* row of W, or adds rows that depend on no
  row of W at all.

Write ``r`` for a row of the previous window, ``k(r)`` its sample, ``K`` the
last sample and ``n_K(W) = #{r in W : k(r) = K}`` (with multiplicity, as the
reference counts).  Then, with ``s(r)`` the image of r (a row of the new
window, or none)::

    G(W) = ( { s_lo(r) : r in W }  U  split(W)  U  B )  minus {rel}  U  A    if n_K(W) <= 1
    G(W) = ( { s_hi(r) : r in W }  U  split(W)  U  B )  minus {rel}  U  A    if n_K(W) >= 2

- ``s_lo(r)``: o1 (the constraint slides to the sample of the new window at
  the same time, or to the first / last sample of its polygon), and for a
  row on the last sample, the end-of-preview rule (the row follows the end of
  the window: same polygon -> the new last sample; a new double support ->
  the edge with the closest normal; under variable sampling the terminal
  rules decide, so no image);
- ``s_hi(r)``: o1 for every row, the last sample included, and the first
  sample of a polygon seen by one sample only keeps its place as the first
  sample of that polygon (the reference's ``at_last > 1`` case); but under a
  constant grid, rows on the last sample of a polygon seen by more than one
  sample follow the end of the window, as in ``s_lo`` (a vertex held at the
  end of the preview, seen in turning walks);
- ``B``: the state-free additions: o3's pair on a new single support at the
  end of the preview and its irregular companion (the inner side of the
  previous foot), or the double-support rule of III-E.2; ``rel``: the
  release of the back edge of the previous foot's o3 pair (constant
  sampling); ``A``: the outer side of a single support that ends at the end
  of the preview (the terminal rules, added after the release);
- ``split(W)`` (variable sampling only): for two rows of W with the same
  polygon and edge on adjacent samples k, k+1 whose images are more than one
  sample apart, the rows of that edge on every new sample in between.  It is
  the only rule on pairs of rows, and depends on the order of W (the
  reference pairs each row with the last earlier row of the same edge); it
  is evaluated only when the pair of layouts has two adjacent samples whose
  images are more than one sample apart and W has two rows on such samples.

A :class:`PairMap` holds ``s_lo``, ``s_hi`` and the rows of the last sample
as compact arrays (``array('i')`` and ``bytes``: about 3 kB for 310 rows),
``B``, ``rel``, ``A`` as sets, and the split data when it can apply.  The maps
are cached per ``(prev layout, new layout, geometry, t_new)`` (bounded,
oldest first out); a map keeps references to its layouts and geometry, so
the ``id()`` in its key is never reused while it is cached.
"""

from __future__ import annotations

from array import array
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from walkqp.mpc.gait import GeometryTable
from walkqp.mpc.qp import WindowLayout, WindowQP
from walkqp.mpc.sampling import SamplingError
from walkqp.mpc.window import WindowBuilder
from walkqp.solver import compiled
from walkqp.solver.hotstart import _TOL_T, _closest_edge, _edge_towards, _heading, _lateral

__all__ = [
    "DEFAULT_MAX_PAIRS",
    "PairMap",
    "build_pair_map",
    "cache_size",
    "clear_cache",
    "guess_rows",
    "pair_map",
    "prepare_builder",
    "prepare_pairs",
]

DEFAULT_MAX_PAIRS = 4096


@dataclass(frozen=True, eq=False)
class SplitMap:
    """What the split-interval rule needs, for one of the two cases of ``n_K``.

    Attributes
    ----------
    candidate : per previous row, 1 when its sample and an adjacent one of the
        same polygon have o1 images more than one new sample apart (the rule
        can fire only on two such rows), else 0.
    sample : per previous row, the new sample its o1 image is on, or -1 when
        the row has no o1 image (it left the window, its polygon is gone, or
        it follows the end-of-preview rule).
    prev_sample : per previous row, its sample k.
    key : per previous row, ``polygon * 64 + edge`` (the reference's key).
    edge : per previous row, its edge j.
    offsets : first row of each new sample.
    """

    candidate: bytes
    sample: array
    prev_sample: array
    key: array
    edge: array
    offsets: array

    def rows(self, wl: list[int], out: set[int]) -> None:
        """Add to ``out`` the rows the split-interval rule guesses for W (in W's order).

        For each row r of W with an o1 image on new sample kn, paired with the
        last earlier row r' of W with the same polygon and edge (and an o1
        image kn'): if k(r) and k(r') are adjacent and ``|kn - kn'| > 1``, the
        edge's rows on the new samples strictly between kn and kn' are added.
        """
        candidate = self.candidate
        n = 0
        for r in wl:
            n += candidate[r]
        if n < 2:
            return
        sample, ks, keys, edges, off = (
            self.sample,
            self.prev_sample,
            self.key,
            self.edge,
            self.offsets,
        )
        runs: dict[int, tuple[int, int]] = {}
        for r in wl:
            kn = sample[r]
            if kn < 0:
                continue
            k, key = ks[r], keys[r]
            seen = runs.get(key)
            if seen is not None and abs(seen[0] - k) == 1 and abs(seen[1] - kn) > 1:
                e = edges[r]
                out.update(off[j] + e for j in range(min(seen[1], kn) + 1, max(seen[1], kn)))
            runs[key] = (k, kn)


@dataclass(frozen=True, eq=False)
class PairMap:
    """The guess of one pair of consecutive windows, as look-ups (see the module docstring).

    Attributes
    ----------
    prev, new, geo, t_new : what the map was built from (kept so that the ids
        of the cache key stay taken).
    lo, hi : per previous row, ``s_lo(r)`` and ``s_hi(r)``: its row in the new
        window, or -1.
    last : per previous row, 1 when it is on the last sample K, else 0.
    base : ``(B U A) minus {rel}``, the state-free rows.
    release : ``rel`` when it is not in A, else -1.
    split_lo, split_hi : the split-interval data for ``n_K <= 1`` and
        ``n_K >= 2``, or None when the rule cannot apply to any W.
    kernel : what the compiled guess (:func:`walkqp.solver.compiled.guess_first`)
        reads: all of the above in one int64 array
        (:func:`walkqp.solver.compiled.pack_guess_tables`; the split maps as
        (5, m), 0 columns when there is no split rule).
    """

    prev: WindowLayout
    new: WindowLayout
    geo: GeometryTable
    t_new: float
    lo: array
    hi: array
    last: bytes
    base: frozenset[int]
    release: int
    split_lo: SplitMap | None
    split_hi: SplitMap | None
    kernel: np.ndarray | None = None

    def guess(self, working_set: np.ndarray | Iterable[int]) -> np.ndarray:
        """G(W): sorted unique row indices of the new window (intp)."""
        wl = np.asarray(working_set, dtype=np.intp).tolist()
        last = self.last
        n_last = 0
        for r in wl:
            n_last += last[r]
        table, split = (self.lo, self.split_lo) if n_last < 2 else (self.hi, self.split_hi)
        out = {table[r] for r in wl}
        if split is not None:
            split.rows(wl, out)
        out |= self.base
        out.discard(-1)
        out.discard(self.release)
        # numpy's default integer is intp (numpy >= 2), as in the reference's result
        return np.array(sorted(out)) if out else np.zeros(0, dtype=np.intp)


def _row_in(lay: WindowLayout, k: int, polygon: int, edge: int) -> int:
    """Row of edge ``edge`` of ``polygon`` at sample k of ``lay``, or -1 (hotstart's ``_row_of``)."""
    if (
        k < 0
        or k >= lay.intervals.shape[0]
        or lay.sample_polygon.item(k) != polygon
        or lay.rows_per_sample.item(k) <= edge
    ):
        return -1
    return lay.row_offsets.item(k) + edge


def _o1_samples(pl: WindowLayout, nl: WindowLayout, t_new: float) -> tuple[np.ndarray, np.ndarray]:
    """Per previous sample k, the new sample its constraints slide to under o1, or -1.

    A sample at or before ``t_new`` has left the window.  The first sample of
    a polygon stays its first sample (if the polygon has more than one sample
    in the previous window, or, second array, in every case: two or more
    working rows on the last sample), the last sample its last one (unless it
    is the last sample of the window); any other sample goes to the new sample
    whose interval holds t_k (the first t_n >= t_k - tol, the reference's
    ``bisect_left``), if that sample has the same polygon.

    Returns
    -------
    (s_lo, s_hi) : (N_prev,) intp arrays, for ``n_K <= 1`` and ``n_K >= 2``.
    """
    last_prev, last_new = pl.intervals.shape[0] - 1, nl.intervals.shape[0] - 1
    poly = pl.sample_polygon
    tk = pl.sample_times
    # any sample: the new sample closing the interval that holds t_k, if same polygon
    kb = np.searchsorted(nl.sample_times, tk - _TOL_T, side="left")
    same = nl.sample_polygon[np.minimum(kb, last_new)] == poly
    s_lo = np.where((kb <= last_new) & same, kb, -1)
    s_hi = s_lo.copy()
    new_span = nl.polygon_span
    for p, (first, last) in pl.polygon_span.items():
        mine = new_span.get(p)
        if mine is None:
            continue
        if last != last_prev:  # the last sample of a polygon stays its last sample
            s_lo[last] = s_hi[last] = mine[1]
        s_hi[first] = mine[0]  # the first stays the first (before the rule above)
        if last > first:
            s_lo[first] = mine[0]
    left = tk <= t_new + _TOL_T
    s_lo[left] = -1
    s_hi[left] = -1
    return s_lo, s_hi


def _ints(a: np.ndarray, code: str = "i") -> array:
    """A numpy integer array as a compact :class:`array.array` (C int, or ``"q"``: int64)."""
    return array(code, a.astype(np.intc if code == "i" else np.int64).tobytes())


def _sampling_kind(nl: WindowLayout) -> tuple[bool, bool]:
    """(grid, uniform) of the new window, from its intervals (as the reference decides).

    ``grid``: a constant grid of T_N with its first interval split in T_N / T_1
    (III-E.1, or constant sampling), i.e. N = (t_N - t_1 + T_1) / T_N - 1 + T_N / T_1;
    ``uniform``: grid and T_1 = T_N.
    """
    ints, times = nl.intervals, nl.sample_times
    last_new = ints.shape[0] - 1
    t_last, t_first = ints.item(last_new), ints.item(0)
    span = times.item(last_new) - times.item(0) + t_first
    grid = abs(span / t_last - 1.0 + t_last / t_first - (last_new + 1)) < 1e-6
    return grid, grid and abs(t_first - t_last) < 1e-12


def _state_free(
    pl: WindowLayout, nl: WindowLayout, geo: GeometryTable, grid: bool, uniform: bool
) -> tuple[list[int], int, list[int]]:
    """The rows the rules add whatever W is: (B, rel, A) of the module docstring.

    Double support on the last sample (III-E.2, variable sampling): seen by
    that one sample only, closing an interval no shorter than the one before,
    it is pressed on the outer side of the single support before it (B).
    Single support on the last sample: when it is new (not in the previous
    window), o3's two edges facing away from the step d (normal . d < 0) at
    the last sample, and the companion, the inner side of the previous foot
    at its last sample (B); under constant sampling the back edge of the
    previous foot's o3 pair, at its first sample, is released (rel); when
    the support ends at the preview end (constant sampling) or meets the
    terminal rule of III-E.2 (its first sample closes a shortest interval,
    shorter than the next, and it ends less than 3 T_N after the preview), its
    outer side at the last sample (A).  Rows that do not exist are -1.
    """
    before_rows: list[int] = []
    after_rows: list[int] = []
    release = -1
    last_new = nl.intervals.shape[0] - 1
    new_span = nl.polygon_span
    ints = nl.intervals
    phases = nl.sample_phase
    last_poly = nl.sample_polygon.item(last_new)
    k0 = new_span[last_poly][0]
    if phases[last_new] == "double":
        if (
            not grid
            and k0 == last_new
            and last_new > 0
            and ints.item(last_new) >= ints.item(k0 - 1) - 1e-12
        ):
            ps = nl.sample_polygon.item(k0 - 1)
            others = [p for p, (j0, _) in new_span.items() if p != ps and phases[j0] != "double"]
            if others and phases[k0 - 1] != "double":
                out_dir = _lateral(geo.centre[ps] - geo.centre[others[-1]], _heading(geo, ps))
                before_rows.append(
                    _row_in(nl, last_new, last_poly, _edge_towards(geo, last_poly, out_dir))
                )
        return before_rows, release, after_rows
    new_foot = last_poly not in pl.polygon_span
    to_end = geo.ends.item(last_poly) - nl.sample_times.item(last_new)
    ends_here = uniform and abs(to_end) < 1e-9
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
        return before_rows, release, after_rows
    singles = [p for p, (j0, _) in new_span.items() if p != last_poly and phases[j0] != "double"]
    if new_foot and singles:
        prev_foot = singles[-1]
        d = geo.centre[last_poly] - geo.centre[prev_foot]
        s, c = geo.start[last_poly], geo.count[last_poly]
        along = geo.normals[s : s + c] @ d
        for j in [j for j in np.argsort(along)[:2] if along[j] < -1e-12]:
            before_rows.append(_row_in(nl, last_new, last_poly, int(j)))
        first_b, last_b = new_span[prev_foot]
        inner = _edge_towards(geo, prev_foot, _lateral(d, _heading(geo, prev_foot)))
        if last_b < last_new:
            before_rows.append(_row_in(nl, last_b, prev_foot, inner))
        if uniform and len(singles) >= 2:
            back = _edge_towards(
                geo, prev_foot, geo.centre[last_poly] - geo.centre[singles[-2]], -1.0
            )
            row = _row_in(nl, first_b, prev_foot, back)
            if row >= 0 and back != inner:
                release = row
    if singles and (ends_here or terminal):
        d = geo.centre[last_poly] - geo.centre[singles[-1]]
        after_rows.append(
            _row_in(
                nl,
                last_new,
                last_poly,
                _edge_towards(geo, last_poly, _lateral(d, _heading(geo, last_poly))),
            )
        )
    return before_rows, release, after_rows


def _end_rows(pl: WindowLayout, nl: WindowLayout, geo: GeometryTable, grid: bool) -> dict[int, int]:
    """Edge -> new row of a lone working row on the previous last sample (end of preview).

    The constraint follows the end of the window: same polygon on the new last
    sample -> the same edge there; a new double support there -> its edge
    whose normal is closest; a new single support -> none (o3 decides).
    Under variable sampling (not ``grid``) the terminal rules decide when the
    last sample is a double support or keeps its polygon: none.
    """
    last_prev, last_new = pl.intervals.shape[0] - 1, nl.intervals.shape[0] - 1
    poly = pl.sample_polygon.item(last_prev)
    last_poly = nl.sample_polygon.item(last_new)
    last_double = nl.sample_phase[last_new] == "double"
    out: dict[int, int] = {}
    for edge in range(pl.rows_per_sample.item(last_prev)):
        row = -1
        if not grid and (last_double or last_poly == poly):
            row = -1
        elif last_poly == poly:
            row = _row_in(nl, last_new, poly, edge)
        elif last_double:
            normal = geo.normals[geo.start[poly] + edge]
            row = _row_in(nl, last_new, last_poly, _closest_edge(geo, last_poly, normal))
        out[edge] = row
    return out


def _split_map(
    pl: WindowLayout, nl: WindowLayout, samples: np.ndarray, skip_last: bool
) -> SplitMap | None:
    """The split-interval data for the o1 images ``samples``, or None when it cannot fire.

    It can fire only for two adjacent previous samples of the same polygon
    whose images are more than one new sample apart (rows of the last sample
    are left out when they follow the end-of-preview rule, ``skip_last``).
    """
    kn = samples.copy()
    if skip_last:
        kn[-1] = -1
    poly = pl.sample_polygon
    a, b = kn[:-1], kn[1:]
    gap = (a >= 0) & (b >= 0) & (poly[:-1] == poly[1:]) & (np.abs(b - a) > 1)
    if not gap.any():
        return None
    gapped = np.zeros(kn.shape[0], dtype=bool)
    gapped[:-1] |= gap
    gapped[1:] |= gap
    ks = pl.row_sample
    return SplitMap(
        candidate=gapped[ks].astype(np.uint8).tobytes(),
        sample=_ints(kn[ks]),
        prev_sample=_ints(ks),
        key=_ints(pl.row_polygon.astype(np.int64) * 64 + pl.row_edge, "q"),
        edge=_ints(pl.row_edge),
        offsets=_ints(nl.row_offsets, "q"),
    )


def build_pair_map(pl: WindowLayout, nl: WindowLayout, geo: GeometryTable, t_new: float) -> PairMap:
    """The :class:`PairMap` of the windows with layouts ``pl`` then ``nl`` (not cached).

    ``t_new`` is the new window's time ``new.t`` (a sample at or before it has
    left the window).  Row r on sample k with edge j has the image
    ``offsets_new[s(k)] + j`` when ``s(k) >= 0`` (o1), and the end-of-preview
    row of edge j when k = K and ``n_K <= 1``.
    """
    grid, uniform = _sampling_kind(nl)
    last_prev = pl.intervals.shape[0] - 1
    off_new = nl.row_offsets
    ks, edges = pl.row_sample, pl.row_edge
    s_lo, s_hi = _o1_samples(pl, nl, t_new)
    on_last = ks == last_prev

    def images(s: np.ndarray) -> np.ndarray:
        kn = s[ks]
        return np.where(kn >= 0, off_new[np.maximum(kn, 0)] + edges, -1)

    lo, hi = images(s_lo), images(s_hi)
    ends = _end_rows(pl, nl, geo, grid)
    lo[on_last] = np.array([ends[j] for j in range(len(ends))], dtype=np.intp)[edges[on_last]]
    # two or more rows on the last sample of a polygon seen by more than one sample (a
    # vertex held at the end of the preview): they follow the end of the window too
    # (constant grid), as a lone row does
    poly_last = pl.sample_polygon.item(last_prev)
    first_k, last_k = pl.polygon_span[poly_last]
    if grid and last_k > first_k:
        hi[on_last] = lo[on_last]
    before_rows, release, after_rows = _state_free(pl, nl, geo, grid, uniform)
    after = set(after_rows)
    if release in after:
        release = -1
    base = (set(before_rows) | after) - {release, -1}
    split_lo = None if grid else _split_map(pl, nl, s_lo, True)
    split_hi = None if grid else _split_map(pl, nl, s_hi, False)
    return PairMap(
        prev=pl,
        new=nl,
        geo=geo,
        t_new=float(t_new),
        lo=_ints(lo),
        hi=_ints(hi),
        last=on_last.astype(np.uint8).tobytes(),
        base=frozenset(base),
        release=release,
        split_lo=split_lo,
        split_hi=split_hi,
        kernel=compiled.pack_guess_tables(
            lo,
            hi,
            on_last,
            np.array(sorted(base), dtype=np.int64),
            int(release),
            _split_arrays(split_lo),
            _split_arrays(split_hi),
            nl.row_offsets,
        ),  # fmt: skip
    )


_NO_SPLIT = np.zeros((5, 0), dtype=np.int64)


def _split_arrays(sm: SplitMap | None) -> np.ndarray:
    """A :class:`SplitMap` as the compiled guess reads it: (5, m) int64 rows candidate,
    sample, prev_sample, key, edge (0 columns: no rule; the offsets are the new layout's)."""
    if sm is None:
        return _NO_SPLIT
    cols = [np.frombuffer(sm.candidate, dtype=np.uint8)]
    cols += [np.asarray(a) for a in (sm.sample, sm.prev_sample, sm.key, sm.edge)]
    return np.ascontiguousarray(np.stack(cols), dtype=np.int64)


class _PairCache:
    """Bounded map (prev layout, new layout, geometry, t_new) -> :class:`PairMap`, oldest out first."""

    def __init__(self, max_pairs: int = DEFAULT_MAX_PAIRS) -> None:
        self.max_pairs = int(max_pairs)
        self.maps: dict[tuple[int, int, int, float], PairMap] = {}

    def get(self, pl: WindowLayout, nl: WindowLayout, geo: GeometryTable, t_new: float) -> PairMap:
        key = (id(pl), id(nl), id(geo), t_new)
        pm = self.maps.get(key)
        if pm is None:
            pm = build_pair_map(pl, nl, geo, t_new)
            if len(self.maps) >= self.max_pairs:
                del self.maps[next(iter(self.maps))]
            self.maps[key] = pm
        return pm


_CACHE = _PairCache()
_MAPS = _CACHE.maps  # the hot path's look-up, without the attribute access


def pair_map(prev: WindowQP, new: WindowQP, geo: GeometryTable) -> PairMap:
    """The cached :class:`PairMap` of two consecutive windows (built on first use)."""
    return _CACHE.get(prev.layout, new.layout, geo, new.t)


def guess_rows(
    prev_qp: WindowQP, working_set: np.ndarray | Iterable[int], new_qp: WindowQP, geo: GeometryTable
) -> np.ndarray:
    """The guess of :func:`walkqp.solver.hotstart.guess_active_set`, from the pair's cached map.

    Parameters
    ----------
    prev_qp, new_qp : consecutive windows.
    working_set : 1-D inequality rows of ``prev_qp`` in its final working set.
    geo : polygon table of the gait.

    Returns
    -------
    Sorted, unique inequality row indices of ``new_qp`` (intp), equal to
    ``guess_active_set(prev_qp, working_set, new_qp, geo)``.
    """
    pl, nl, t_new = prev_qp.layout, new_qp.layout, new_qp.t
    pm = _MAPS.get((id(pl), id(nl), id(geo), t_new))
    if pm is None:
        pm = _CACHE.get(pl, nl, geo, t_new)
    return pm.guess(working_set)


def prepare_pairs(qps: Iterable[WindowQP], geo: GeometryTable | None = None) -> int:
    """Build the maps of every consecutive pair of ``qps`` ahead of time (e.g. before a timed replay).

    The maps depend on the layouts only, which a predefined footstep plan
    fixes in advance (as :meth:`walkqp.mpc.window.WindowBuilder.precompute_all`
    builds the frames).  ``geo`` defaults to each new window's ``geometry``.
    Returns the number of pairs visited.
    """
    n = 0
    prev = None
    for qp in qps:
        if prev is not None:
            pair_map(prev, qp, geo if geo is not None else qp.geometry)
            n += 1
        prev = qp
    return n


def prepare_builder(builder: WindowBuilder) -> int:
    """Build the maps of every consecutive pair of windows a rollout of ``builder`` meets.

    The windows are those of :meth:`walkqp.mpc.window.WindowBuilder.window_times`
    (settling included), built as :func:`walkqp.mpc.closedloop.rollout` builds
    them (``fast``: with the ``j`` jerks applied since ``t0`` fixed, eq. 16c)
    from a zero state: the layouts do not depend on the state, and the builder
    hands the same layout objects to the rollout's windows as long as it keeps
    their frames (``max_patterns``).  Stops at the first window that cannot be
    sampled (where the rollout stops).  Returns the number of pairs visited.
    """
    dt = builder.scenario.sampling.control_dt
    zero = np.zeros((3, 2))
    qps: list[WindowQP] = []
    for t0, t_now in builder.window_times():
        n_fixed = 0 if t_now is None else int(round((t_now - t0) / dt))
        try:
            qps.append(
                builder.build(t0, zero, t_now=t_now, fixed=np.zeros((n_fixed, 2)), lazy_G=True)
            )
        except SamplingError:
            break
    return prepare_pairs(qps, builder.geometry)


def cache_size() -> int:
    """Number of pair maps cached."""
    return len(_CACHE.maps)


def clear_cache(max_pairs: int | None = None) -> None:
    """Empty the cache (and set its bound to ``max_pairs`` if given)."""
    _CACHE.maps.clear()
    if max_pairs is not None:
        _CACHE.max_pairs = int(max_pairs)
