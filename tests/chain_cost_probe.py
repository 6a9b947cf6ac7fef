"""What a window costs the runner beyond its solves: one round trip per window against a run.

Not a test (pytest does not collect it): a measurement script for
:meth:`walkqp.backends.isolation.IsolatedAdapter.solve_chain`.  A pinned worker
(core 1, this process on core 0, as in a timed round) solves the 300 nominal
windows with 5 repeats within the 2 ms repeat budget, first window by window
(``solve_many`` then ``commit``), then in runs of 10 (``solve_chain``), each
mode in a fresh worker, ``--rounds`` times alternately.  It prints, per mode,
the wall time per window, the harness time of its solves and the difference
(the runner's cost per window), median and min-max over the rounds.

    python tests/chain_cost_probe.py [--backend walkqp --variant guess] [--rounds 3]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def one_pass(iso, ro, ws, mode: str) -> tuple[float, float]:
    """(wall, harness) seconds per window of one pass over ``ws``."""
    first = iso.solve_many(ro.prime.qp, None, None, 1, 0.0)[-1]
    iso.commit(ro.prime.qp, first)
    prev, pq = (first, ro.prime.qp) if first.found else (None, None)
    h = 0.0
    t = time.perf_counter()
    if mode == "window":
        for qp in ws:
            outs = iso.solve_many(qp, prev, pq, 5, 0.002)
            iso.commit(qp, outs[-1])
            h += sum(o.harness_s for o in outs)
            prev, pq = (outs[-1], qp) if outs[-1].found else (None, None)
    else:
        for i in range(0, len(ws), 10):
            run = ws[i : i + 10]
            for qp, outs in zip(run, iso.solve_chain(run, prev, pq, 5, 0.002), strict=False):
                h += sum(o.harness_s for o in outs)
                prev, pq = (outs[-1], qp) if outs[-1].found else (None, None)
    return (time.perf_counter() - t) / len(ws), h / len(ws)


def main() -> None:
    from walkqp.backends.isolation import IsolatedAdapter
    from walkqp.bench.runner import reference_rollout
    from walkqp.bench.solving import fresh_fork_server
    from walkqp.mpc.scenario import load_scenario

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="nominal")
    p.add_argument("--backend", default="walkqp")
    p.add_argument("--variant", default="guess")
    p.add_argument("--rounds", type=int, default=3)
    a = p.parse_args()
    ro = reference_rollout(load_scenario(a.scenario))
    ws = [w.qp for w in ro.windows if w.x is not None]
    cores = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cores[0]})
    got: dict[str, list[tuple[float, float]]] = {"window": [], "run": []}
    for _ in range(a.rounds):
        for mode in got:
            fresh_fork_server()
            with IsolatedAdapter(
                a.backend, a.variant, "high_accuracy", 0.02, None, cpus={cores[-1]}
            ) as iso:
                got[mode].append(one_pass(iso, ro, ws, mode))
    for mode, v in got.items():
        wall = np.array([w for w, _ in v]) * 1e3
        over = np.array([w - h for w, h in v]) * 1e3
        print(
            f"{a.backend}/{a.variant} by {mode:6s}: {np.median(wall):.3f} ms per window "
            f"[{wall.min():.3f}, {wall.max():.3f}], of which beyond the solves "
            f"{np.median(over):.3f} ms [{over.min():.3f}, {over.max():.3f}] ({a.rounds} rounds)"
        )


if __name__ == "__main__":
    main()
