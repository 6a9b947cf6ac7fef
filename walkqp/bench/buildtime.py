"""The window update as a timed quantity: what a controller pays before it can solve.

A controller's step is *update the window QP from the new state, then solve
it*.  The benchmark replays windows that were built once, so the update is
timed apart: each recorded window is built again from its own state
(:meth:`walkqp.mpc.window.WindowBuilder.rebuild`), ``repeats`` times back to
back with the garbage collector off, and the median is kept.  Every sampling
sequence is precomputed before the first timed build, so the first use of a
sequence (variable sampling) never falls in a timed window: an on-line
controller precomputes them off line (Section III-E).

Which build a backend needs is its *path*: every dense backend consumes the
full ``(P, q, G, h)`` of eq. (12)-(13) (``"dense"``: G gathered from the
per-sequence row table); the home-grown solver reads its constraints through
``qp.structure`` (``G = E Pzu``, :class:`walkqp.solver.sampled.SampledRows`)
and needs q, h and the structure only (``"structured"``: the same build with
G deferred, and never built).
"""

from __future__ import annotations

import gc
import time
from collections.abc import Iterable

import numpy as np

from walkqp.mpc.closedloop import Rollout

#: the build path of each backend; every backend not listed takes the dense window
BUILD_PATH: dict[str, str] = {"walkqp": "structured"}
PATHS = ("dense", "structured")


def build_path(backend: str) -> str:
    """The window a backend consumes: ``"dense"`` unless :data:`BUILD_PATH` says otherwise."""
    return BUILD_PATH.get(backend, "dense")


def time_builds(
    ro: Rollout, indices: Iterable[int], repeats: int = 5
) -> dict[str, dict[int, float]]:
    """Median build time (s) per path and recorded window ``index`` of ``ro``.

    Returns ``{path: {index: seconds}}`` for the paths of :data:`PATHS`; the
    two builds of a window are timed alternately, side by side.

    Parameters
    ----------
    ro : the reference rollout whose windows are replayed (it holds the builder).
    indices : recorded window numbers to time.
    repeats : builds per window; the median is kept.
    """
    by_index = {w.qp.index: w.qp for w in ro.windows if w.qp is not None}
    builder = ro.builder
    builder.precompute_all()
    out: dict[str, dict[int, float]] = {p: {} for p in PATHS}
    perf = time.perf_counter_ns
    enabled = gc.isenabled()
    gc.disable()
    try:
        for i in indices:
            qp = by_index.get(i)
            if qp is None:
                continue
            builder.rebuild(qp)  # untimed: the caches of this window
            ts: dict[str, list[int]] = {p: [] for p in PATHS}
            for _ in range(max(1, repeats)):
                t0 = perf()
                builder.rebuild(qp, lazy_G=False)
                t1 = perf()
                builder.rebuild(qp, lazy_G=True)
                t2 = perf()
                ts["dense"].append(t1 - t0)
                ts["structured"].append(t2 - t1)
            for p in PATHS:
                out[p][i] = float(np.median(ts[p])) * 1e-9
    finally:
        if enabled:
            gc.enable()
    return out
