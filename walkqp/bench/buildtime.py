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
G deferred, and never built).  A free-footstep window
(:class:`walkqp.mpc.freesteps.FreeStepBuilder`) is the same: its structured
build defers G (``lazy_G``), which walkqp's structured kernel
(:mod:`walkqp.solver.freestruct`) never reads; the dense build forms it.  A backend handed another form of the window
(``sparse``, ``partial:M``: :mod:`walkqp.mpc.forms`) consumes that form, whose
build from the new state is :meth:`walkqp.mpc.forms.FormBuilder.rebuild`:
its path is the formulation's name.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Iterable

import numpy as np

from walkqp.backends.formulations import mode as form_mode
from walkqp.mpc.closedloop import Rollout
from walkqp.mpc.forms import CONDENSED, FormBuilder

#: the build path of each backend; every backend not listed takes the dense window
BUILD_PATH: dict[str, str] = {"walkqp": "structured"}
PATHS = ("dense", "structured")


def build_path(backend: str, formulation: str = CONDENSED, variant: str = "cold") -> str:
    """The window a backend consumes: ``"dense"`` unless :data:`BUILD_PATH` says otherwise.

    In another formulation than ``condensed`` the path is the formulation's
    name when the runner forms the window (:func:`walkqp.backends.formulations.mode`);
    a backend that assembles its own form from the condensed window keeps its path.
    """
    if formulation != CONDENSED and form_mode(backend, variant) == "formed":
        return formulation
    return BUILD_PATH.get(backend, "dense")


def time_builds(
    ro: Rollout, indices: Iterable[int], repeats: int = 5, formulations: Iterable[str] = ()
) -> dict[str, dict[int, float]]:
    """Median build time (s) per path and recorded window ``index`` of ``ro``.

    Returns ``{path: {index: seconds}}`` for the paths of :data:`PATHS` and
    each formulation of ``formulations`` other than ``condensed``; the builds
    of a window are timed alternately, side by side.

    Parameters
    ----------
    ro : the reference rollout whose windows are replayed (it holds the builder).
    indices : recorded window numbers to time.
    repeats : builds per window; the median is kept.
    formulations : the forms (``"sparse"``, ``"partial:5"``) to time besides the two paths.
    """
    by_index = {w.qp.index: w.qp for w in ro.windows if w.qp is not None}
    builder = ro.builder
    builder.precompute_all()
    forms = {f: FormBuilder(builder, f) for f in dict.fromkeys(formulations) if f != CONDENSED}
    out: dict[str, dict[int, float]] = {p: {} for p in (*PATHS, *forms)}
    perf = time.perf_counter_ns
    enabled = gc.isenabled()
    gc.disable()
    try:
        for i in indices:
            qp = by_index.get(i)
            if qp is None:
                continue
            builder.rebuild(qp)  # untimed: the caches of this window
            for fb in forms.values():
                fb.rebuild(qp)  # untimed: the form of its frame
            ts: dict[str, list[int]] = {p: [] for p in out}
            for _ in range(max(1, repeats)):
                t0 = perf()
                builder.rebuild(qp, lazy_G=False)
                t1 = perf()
                builder.rebuild(qp, lazy_G=True)
                t2 = perf()
                ts["dense"].append(t1 - t0)
                ts["structured"].append(t2 - t1)
                for f, fb in forms.items():
                    t3 = perf()
                    fb.rebuild(qp)
                    ts[f].append(perf() - t3)
            for p in out:
                out[p][i] = float(np.median(ts[p])) * 1e-9
    finally:
        if enabled:
            gc.enable()
    return out


def compare_builds(
    ro: Rollout, formulations: Iterable[str], repeats: int = 5
) -> dict[str, tuple[float, float, float, float]]:
    """Each form's build against the condensed (dense) build, side by side on every window of ``ro``.

    Returns ``{path: (median build s, median of the per-window ratio to the
    dense build, its 5th and 95th percentiles)}`` from :func:`time_builds`.
    """
    indices = [w.qp.index for w in ro.windows if w.qp is not None]
    t = time_builds(ro, indices, repeats, formulations)
    dense = np.array([t["dense"][i] for i in indices])
    out = {}
    for path, by in t.items():
        x = np.array([by[i] for i in indices])
        r = x / dense
        out[path] = (
            float(np.median(x)),
            float(np.median(r)),
            float(np.percentile(r, 5)),
            float(np.percentile(r, 95)),
        )
    return out


def main(argv: list[str] | None = None) -> int:
    """``python -m walkqp.bench.buildtime [SCENARIO] [FORM ...]``: the build of each form against the dense one.

    Builds every recorded window of the scenario's reference rollout (default
    nominal) in every form (default sparse, partial:5, partial:15, partial:25),
    5 times each, alternately, and prints the median build and the median
    per-window ratio to the condensed build with its 5-95 % range.
    """
    import sys

    from walkqp.mpc.closedloop import rollout
    from walkqp.mpc.scenario import load_scenario

    args = list(sys.argv[1:] if argv is None else argv)
    name = args.pop(0) if args else "nominal"
    forms = args or ["sparse", "partial:5", "partial:15", "partial:25"]
    ro = rollout(load_scenario(name))
    res = compare_builds(ro, forms)
    n = sum(w.qp is not None for w in ro.windows)
    print(f"{name}: {n} windows x 5 builds per path, side by side")
    for path, (med, r, lo, hi) in res.items():
        print(
            f"  {path:<11} median {med * 1e6:7.2f} us   / dense {r:.3f} [p5 {lo:.3f}, p95 {hi:.3f}]"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
