"""Per-window cost of the guess: the reference rule loop against the precomputed pair maps.

Not a test (no timed assertions in the suite): a measurement, run by hand::

    .venv/bin/python tests/guessmap_timing.py nominal variable --repeats 5
    .venv/bin/python tests/guessmap_timing.py nominal variable --adapter --repeats 3

For each scenario's reference rollout, every pair of consecutive recorded
windows, with the previous window's true active set: in one process, with the
garbage collector off, the two functions are timed side by side, window by
window (``timeit``: the best of 3 runs of ``--number`` calls each), in
``--repeats`` rounds.  Per round: the median over windows of each, their
ratio, the p99 of ``guess_rows``.  Printed: the median over rounds with the
min-max over rounds.  The pair maps are built before the timed rounds (as
:func:`walkqp.solver.guessmap.prepare_builder` would before a run); their
build cost (a pair met for the first time) is timed apart.

``--adapter``: the home-grown backend's own ``solve_s`` (guess, first
subproblem, and the rest of the method when needed) for ``guess`` with the
reference guess, ``guess`` with ``guess_rows`` (swapped in for the run of that
chain only, without editing the adapter), and ``oracle``: side by side window
by window (each window solved 5 times per variant, the median kept; each
variant carries its own chain), in ``--repeats`` rounds of fresh adapters;
the medians over windows and the ratios to ``oracle``.
"""

from __future__ import annotations

import argparse
import gc
import timeit
from collections.abc import Callable

import numpy as np

import walkqp.backends.walkqp as homegrown
from walkqp.mpc.closedloop import rollout
from walkqp.mpc.scenario import load_scenario
from walkqp.solver.guessmap import build_pair_map, guess_rows, prepare_pairs
from walkqp.solver.hotstart import guess_active_set


def _best(f, number: int) -> float:
    return min(timeit.repeat(f, number=number, repeat=3)) / number


def measure(name: str, repeats: int, number: int) -> dict[str, tuple[float, float, float]]:
    """Median over rounds and (min, max) over rounds of each quantity, in microseconds."""
    ro = rollout(load_scenario(name))
    wins = ro.windows
    pairs = [
        (a.qp, np.asarray(a.active, dtype=np.intp), w.qp)
        for a, w in zip(wins[:-1], wins[1:], strict=True)
    ]
    prepare_pairs([p[0] for p in pairs] + [pairs[-1][2]])
    for a, ws, w in pairs:  # same answers, and every map is there
        assert guess_rows(a, ws, w, w.geometry).tolist() == (
            guess_active_set(a, ws, w, w.geometry).tolist()
        )
    rounds = []
    gc.disable()
    try:
        for _ in range(repeats):
            ref, new = [], []
            for a, ws, w in pairs:
                geo = w.geometry
                ref.append(_best(lambda: guess_active_set(a, ws, w, geo), number))  # noqa: B023
                new.append(_best(lambda: guess_rows(a, ws, w, geo), number))  # noqa: B023
            r, g = np.median(ref), np.median(new)
            rounds.append((r * 1e6, g * 1e6, r / g, np.percentile(new, 99) * 1e6))
        build = [
            _best(lambda: build_pair_map(a.layout, w.layout, w.geometry, w.t), 5)  # noqa: B023
            for a, _, w in pairs
        ]
    finally:
        gc.enable()
    arr = np.array(rounds)
    keys = ("guess_active_set_us", "guess_rows_us", "ratio_ref_over_rows", "guess_rows_p99_us")
    out = {
        k: (float(np.median(arr[:, i])), arr[:, i].min(), arr[:, i].max())
        for i, k in enumerate(keys)
    }
    b = np.array(build) * 1e6
    out["pair_map_build_us"] = (float(np.median(b)), float(b.min()), float(np.percentile(b, 99)))
    return out


def _solve(ad, qp, prev, prev_qp, guess: Callable | None, times: int = 5):
    """``times`` solves of one window (``guess`` swapped in if given); the median solve_s."""
    ref = homegrown.guess_active_set
    if guess is not None:
        homegrown.guess_active_set = guess
    try:
        outs = [ad.solve(qp, prev, prev_qp) for _ in range(times)]
    finally:
        homegrown.guess_active_set = ref
    return outs[-1], float(np.median([o.solve_s for o in outs]))


def measure_adapter(name: str, repeats: int) -> dict[str, tuple[float, float, float]]:
    """The adapter's solve_s for guess (reference), guess (guess_rows) and oracle, in us."""
    ro = rollout(load_scenario(name))
    qps = [ro.prime.qp] + [w.qp for w in ro.windows]
    prepare_pairs(qps)
    chains = {
        "guess_ref": ("guess", None),
        "guess_rows": ("guess", guess_rows),
        "oracle": ("oracle", None),
    }
    rounds = []
    gc.disable()
    try:
        for _ in range(repeats):
            ads = {
                k: homegrown.make_adapter(v, {"settings_profile": "high_accuracy"})
                for k, (v, _) in chains.items()
            }
            prev = {k: None for k in chains}
            ts: dict[str, list[float]] = {k: [] for k in chains}
            for i, qp in enumerate(qps):
                for k, (_, g) in chains.items():
                    out, t = _solve(ads[k], qp, prev[k], qps[i - 1] if i else None, g)
                    assert out.status == "optimal", (name, k, qp.index, out.status)
                    prev[k] = out
                    if i:  # the settling window only primes the chains
                        ts[k].append(t)
            med = {k: float(np.median(v)) for k, v in ts.items()}
            rounds.append(
                (
                    med["guess_ref"] * 1e6,
                    med["guess_rows"] * 1e6,
                    med["oracle"] * 1e6,
                    med["guess_ref"] / med["oracle"],
                    med["guess_rows"] / med["oracle"],
                )
            )
    finally:
        gc.enable()
    arr = np.array(rounds)
    keys = ("guess_ref_us", "guess_rows_us", "oracle_us", "guess_ref/oracle", "guess_rows/oracle")
    return {
        k: (float(np.median(arr[:, i])), arr[:, i].min(), arr[:, i].max())
        for i, k in enumerate(keys)
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=["nominal", "variable"])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--number", type=int, default=20)
    ap.add_argument("--adapter", action="store_true", help="time the adapter's solve instead")
    args = ap.parse_args()
    for name in args.scenarios:
        if args.adapter:
            res = measure_adapter(name, args.repeats)
        else:
            res = measure(name, args.repeats, args.number)
        print(f"{name} ({args.repeats} rounds; median [min, max] over rounds, per-window medians)")
        for k, (m, lo, hi) in res.items():
            span = "[median over windows, min, p99]" if k == "pair_map_build_us" else ""
            print(f"  {k:24s} {m:8.2f}  [{lo:.2f}, {hi:.2f}] {span}")


if __name__ == "__main__":
    main()
