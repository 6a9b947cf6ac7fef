"""How the runner calls an adapter: repeats in this process, or in an isolated worker.

The home-grown backend runs in process; every other backend runs in a worker
process (:mod:`walkqp.backends.isolation`) so that one that hangs or crashes
costs one failed row, not the run.  Each window is solved ``repeat`` times
with the same starting state, within a repeat budget.
"""

from __future__ import annotations

import gc
import math
from typing import Any

from walkqp import backends
from walkqp.bench.plan import Combination, RunConfig
from walkqp.mpc.qp import WindowQP

# ------------------------------------------------------------------ adapters


class _InProcess:
    """Runs an adapter in this process, GC off around each solve."""

    def __init__(self, combo: Combination, time_limit: float) -> None:
        extra = dict(combo.extra)
        spec = extra.pop("callable", None) or combo.backend
        self.adapter = backends.make_adapter(spec, combo.variant, combo.settings, time_limit, extra)

    def reset(self) -> None:
        self.adapter.reset()

    def solve_many(
        self, qp: WindowQP, previous: Any, previous_qp: WindowQP | None, repeats: int, budget: float
    ) -> list[Any]:
        outs = []
        spent = 0.0
        for _ in range(repeats):
            enabled = gc.isenabled()
            gc.disable()
            try:
                out = backends.sanitize_outcome(self.adapter.solve(qp, previous, previous_qp))
            except Exception as exc:  # noqa: BLE001 - a crashing adapter is a failed row
                out = backends.SolveOutcome.failure("error", f"{type(exc).__name__}: {exc}")
            finally:
                if enabled:
                    gc.enable()
            outs.append(out)
            spent += out.solve_s if math.isfinite(out.solve_s) else 0.0
            if not out.found or spent > budget:
                break
        return outs

    def commit(self, qp: WindowQP, outcome: Any) -> None:
        self.adapter.commit(qp, outcome)

    def close(self) -> None:
        pass


def open_adapter(combo: Combination, cfg: RunConfig, cpus: set[int] | None = None) -> Any:
    """Where an adapter runs.

    In this process for the home-grown solver when one job runs (or with
    ``isolate`` off), else in a worker process; a worker given ``cpus`` (a
    timed backend, :func:`walkqp.bench.replay.replay`) is pinned to them, and
    then the home-grown solver runs in a pinned worker too, like every other
    timed backend.
    """
    if cpus is None and cfg.jobs <= 1 and (not cfg.isolate or combo.backend == "walkqp"):
        return _InProcess(combo, cfg.time_limit)
    if not cfg.isolate and cpus is not None:
        return _InProcess(combo, cfg.time_limit)
    return _Isolated(combo, cfg.time_limit, cpus)


class _Isolated:
    """Runs an adapter in a worker process (:class:`walkqp.backends.isolation.IsolatedAdapter`).

    The window is sent once; the worker stops repeating when the solve
    times exceed the repeat budget or a solve fails.
    """

    def __init__(self, combo: Combination, time_limit: float, cpus: set[int] | None = None) -> None:
        from walkqp.backends.isolation import IsolatedAdapter

        extra = dict(combo.extra)
        spec = extra.pop("callable", None) or combo.backend
        self.iso = IsolatedAdapter(
            spec, combo.variant, combo.settings, time_limit, extra, cpus=cpus
        )

    def reset(self) -> None:
        self.iso.reset()

    def solve_many(
        self, qp: WindowQP, previous: Any, previous_qp: WindowQP | None, repeats: int, budget: float
    ) -> list[Any]:
        return list(self.iso.solve_many(qp, previous, previous_qp, repeats, budget))

    def commit(self, qp: WindowQP, outcome: Any) -> None:
        self.iso.commit(qp, outcome)

    def close(self) -> None:
        self.iso.close()
