"""Where the guess's cost over the oracle goes: warm loops against the benchmark's per-window calls.

Not a test (pytest does not collect it): a measurement script.

    .venv/bin/python tests/guess_cost_probe.py [SCENARIO] [--windows 100:140]

For each window of the range it solves the window with walkqp ``guess`` (in
a worker process, as the benchmark does, and in this process), then times in
a loop of one window:

- ``compiled.first_subproblem`` on the solution's working set (what oracle
  pays);
- ``compiled.guess_first`` from the previous working set and the pair's
  tables (what guess pays);
- the adapter's whole ``solve`` for ``guess`` and ``oracle`` (their
  ``solve_s``, median of 50).

It prints the medians over the windows, in process and in the worker.
"""

from __future__ import annotations

import argparse
import sys
import timeit
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


class Probe:
    """A walkqp guess adapter that also times the pieces in loops and says so in ``reason``."""

    def __init__(self, variant, settings):
        from walkqp.backends.walkqp import make_adapter

        self.g, self.o = make_adapter("guess", {}), make_adapter("oracle", {})
        self.backend, self.variant, self.settings_profile = "probe", variant, "high_accuracy"

    def reset(self):
        self.g.reset()

    def commit(self, qp, outcome):
        pass

    def solve(self, qp, previous, previous_qp):
        from walkqp.solver import compiled, guessmap

        out = self.g.solve(qp, previous, previous_qp)
        if previous is None or previous_qp is None:
            return out
        ws = np.ascontiguousarray(previous.working_set, dtype=np.intp)
        pm = guessmap.pair_map(previous_qp, qp, qp.geometry)
        act = np.asarray(out.working_set, dtype=np.intp)
        nf = qp.layout.n_fixed if qp.A is not None else 0

        def first():
            compiled.first_subproblem(qp.q, qp.h, qp.b, nf, qp.structure, qp.precomputed, act)

        def guess_first():
            compiled.guess_first(ws, pm.kernel, qp.q, qp.h, qp.b, nf, qp.structure, qp.precomputed)

        t = [min(timeit.repeat(f, number=200, repeat=3)) / 200 * 1e6 for f in (first, guess_first)]
        for ad in (self.g, self.o):
            ad.solve(qp, previous, previous_qp)
            t.append(
                np.median([ad.solve(qp, previous, previous_qp).solve_s for _ in range(50)]) * 1e6
            )
        out.reason = "probe " + " ".join(f"{v:.3f}" for v in t)
        return out


def make(variant, settings):
    return Probe(variant, settings)


def main() -> None:
    from walkqp.backends.isolation import IsolatedAdapter
    from walkqp.mpc.closedloop import rollout
    from walkqp.mpc.scenario import load_scenario

    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", nargs="?", default="nominal")
    ap.add_argument("--windows", default="100:140")
    args = ap.parse_args()
    a, b = (int(v) for v in args.windows.split(":"))
    ro = rollout(load_scenario(args.scenario))
    wins = ro.windows[a:b]
    labels = "first_subproblem, guess_first (loops, us); adapter guess, oracle solve_s (us)"

    def run(ad) -> np.ndarray:
        prev = pq = None
        rows = []
        for w in wins:
            o = (
                ad.solve_many(w.qp, prev, pq, 1)[-1]
                if hasattr(ad, "solve_many")
                else ad.solve(w.qp, prev, pq)
            )
            prev, pq = o, w.qp
            if o.reason.startswith("probe"):
                rows.append([float(v) for v in o.reason.split()[1:]])
        return np.median(rows, axis=0)

    m = run(make("guess", {}))
    print(f"in process : {labels}: {np.round(m, 2)}  guess/oracle {m[2] / m[3]:.3f}")
    with IsolatedAdapter("guess_cost_probe:make", "guess", "high_accuracy", time_limit=5.0) as iso:
        m = run(iso)
    print(f"in a worker: {labels}: {np.round(m, 2)}  guess/oracle {m[2] / m[3]:.3f}")


if __name__ == "__main__":
    main()
