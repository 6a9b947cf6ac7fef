"""Sampling schemes of the preview window (Sections III-A and III-E).

A scheme maps the start time t_0 of a window (and, for fast sampling, the
sub-step inside the current 20 ms interval) to the sequence {T_k}.  Sequences
are identified by a small integer *sampling id*: every matrix that depends
only on {T_k} (Ps, Pu, Pu^-1, the Hessian, its Cholesky factor) is computed
once per id (the paper's off-line precomputation).

- ``constant``: T_k = T for all k, N = T^p / T (75 at 20 ms for 1.5 s).
- ``variable`` (III-E.2): N intervals drawn from a finite set (20, 40, 60 ms),
  summing to T^p (c3), with a boundary at every support change (c2).  Among
  the admissible sequences we take the one that is finest first: at each
  position the shortest interval after which the rest can still be completed.
  That rule depends only on where the support changes fall in the preview, so
  on a periodic gait the sequences repeat with the gait period: a circular
  pattern (c1) of (T^s + T^d) / T_min sequences (40 for 0.7 s, 0.1 s, 20 ms).
- ``fast`` (III-E.1): the ``constant`` grid with its first interval split into
  T / dt sub-intervals; N and the Hessian stay constant and the sub-intervals
  already applied are fixed by equality constraints (16c).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache

from walkqp.mpc.gait import Timeline
from walkqp.mpc.scenario import Sampling


class SamplingError(ValueError):
    """No admissible sequence exists for a window (criteria c2-c3 cannot hold)."""


def _units(x: float, base: float) -> int:
    return int(round(x / base))


@cache
def _counts(length: int, parts: tuple[int, ...]) -> int:
    """Bitmask of the numbers of parts (from ``parts``) that sum exactly to ``length``."""
    reach = [0] * (length + 1)
    reach[0] = 1
    for s in range(1, length + 1):
        m = 0
        for p in parts:
            if p <= s:
                m |= reach[s - p] << 1
        reach[s] = m
    return reach[length]


def _feasible(segments: tuple[int, ...], n: int, parts: tuple[int, ...]) -> bool:
    """Can the segments be split into exactly ``n`` parts in total?"""
    total = 1
    for seg in segments:
        c = _counts(seg, parts)
        acc = 0
        bit = 0
        while c >> bit:
            if (c >> bit) & 1:
                acc |= total << bit
            bit += 1
        total = acc & ((1 << (n + 1)) - 1)
        if not total:
            return False
    return bool((total >> n) & 1)


@cache
def finest_first(segments: tuple[int, ...], n: int, parts: tuple[int, ...]) -> tuple[int, ...]:
    """The finest-first sequence of ``n`` parts covering ``segments`` exactly.

    Each segment (a stretch between two support changes, in units of the
    smallest interval) is covered by whole parts; at every position the
    smallest part is chosen after which the remainder is still feasible.

    Raises
    ------
    SamplingError
        If no sequence of ``n`` parts covers the segments.
    """
    if not _feasible(segments, n, parts):
        raise SamplingError(f"no {n} intervals from {parts} cover segments {segments}")
    out: list[int] = []
    segs = list(segments)
    left = n
    while segs:
        for p in sorted(parts):
            if p > segs[0]:
                continue
            rest = ((segs[0] - p,) if segs[0] > p else ()) + tuple(segs[1:])
            if (not rest and left == 1) or (rest and _feasible(rest, left - 1, parts)):
                out.append(p)
                left -= 1
                if segs[0] == p:
                    segs.pop(0)
                else:
                    segs[0] -= p
                break
        else:  # pragma: no cover - excluded by the feasibility check above
            raise SamplingError(f"no admissible part at {segments}")
    return tuple(out)


@dataclass
class SamplingScheme:
    """Window start time -> sequence {T_k} and its id.

    Attributes
    ----------
    config : Sampling
    preview : float
        T^p, the preview length in seconds.
    timeline : Timeline
        Needed by the ``variable`` scheme to place the support changes.
    """

    config: Sampling
    preview: float
    timeline: Timeline
    _ids: dict[tuple[int, ...], int] = field(default_factory=dict)
    _seqs: list[tuple[float, ...]] = field(default_factory=list)
    _fixed_units: tuple[int, ...] | None = None

    @property
    def base(self) -> float:
        """Grid unit of the sequences (seconds)."""
        c = self.config
        return (
            c.control_period
            if c.scheme == "fast"
            else (min(c.intervals) if c.scheme == "variable" else c.period)
        )

    @property
    def substeps(self) -> int:
        """Windows per regular interval: T / dt for ``fast``, 1 otherwise."""
        c = self.config
        return _units(c.period, c.control_period) if c.scheme == "fast" else 1

    def units(self, t0: float) -> tuple[int, ...]:
        """The sequence for a window whose grid starts at ``t0``, in grid units."""
        c = self.config
        if c.scheme == "constant":
            return (1,) * _units(self.preview, c.period)
        if c.scheme == "fast":
            k = self.substeps
            return (1,) * k + (k,) * (_units(self.preview, c.period) - 1)
        base = self.base
        total = _units(self.preview, base)
        cuts = sorted(
            {_units(tc - t0, base) for tc in self.timeline.change_times(t0, t0 + self.preview)}
        )
        bounds = [0, *[u for u in cuts if 0 < u < total], total]
        segments = tuple(b - a for a, b in zip(bounds[:-1], bounds[1:], strict=True))
        parts = tuple(sorted({_units(T, base) for T in c.intervals}))
        try:
            return finest_first(segments, c.n_intervals, parts)
        except SamplingError as exc:
            raise SamplingError(f"window at t = {t0:.3f} s: {exc}") from None

    def sequence(self, t0: float) -> tuple[int, tuple[float, ...]]:
        """``(sampling_id, (T_1, ..., T_N))`` for a window whose grid starts at ``t0``."""
        if self.config.scheme != "variable":
            u = self._fixed_units
            if u is None:
                u = self._fixed_units = self.units(t0)
        else:
            u = self.units(t0)
        sid = self._ids.get(u)
        if sid is None:
            sid = self._ids[u] = len(self._seqs)
            self._seqs.append(tuple(k * self.base for k in u))
        return sid, self._seqs[sid]

    def intervals_of(self, sampling_id: int) -> tuple[float, ...]:
        return self._seqs[sampling_id]

    @property
    def n_sequences(self) -> int:
        return len(self._seqs)
