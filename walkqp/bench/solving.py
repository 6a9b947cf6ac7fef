"""How the runner calls an adapter: repeats in this process, or in an isolated worker.

The home-grown backend runs in process; every other backend runs in a worker
process (:mod:`walkqp.backends.isolation`) so that one that hangs or crashes
costs one failed row, not the run.  Each window is solved ``repeat`` times
with the same starting state, within a repeat budget; in both places the
harness times every ``solve`` call itself (``harness_s``, see
:mod:`walkqp.backends.harness`).
"""

from __future__ import annotations

from typing import Any

from walkqp import backends
from walkqp.backends.harness import solve_repeats
from walkqp.bench.plan import Combination, RunConfig
from walkqp.mpc.qp import WindowQP

# ------------------------------------------------------------------ adapters


class _InProcess:
    """Runs an adapter in this process, each solve timed by the harness clock, GC off."""

    def __init__(self, combo: Combination, time_limit: float) -> None:
        extra = dict(combo.extra)
        spec = extra.pop("callable", None) or combo.backend
        self.adapter = backends.make_adapter(spec, combo.variant, combo.settings, time_limit, extra)

    def reset(self) -> None:
        self.adapter.reset()

    def solve_many(
        self, qp: WindowQP, previous: Any, previous_qp: WindowQP | None, repeats: int, budget: float
    ) -> list[Any]:
        return solve_repeats(self.adapter, qp, previous, previous_qp, repeats, budget)

    def commit(self, qp: WindowQP, outcome: Any) -> None:
        self.adapter.commit(qp, outcome)

    def close(self) -> None:
        pass


def open_adapter(combo: Combination, cfg: RunConfig) -> Any:
    """In-process for the home-grown solver (when running one job), else in a worker process."""
    if cfg.jobs <= 1 and (not cfg.isolate or combo.backend == "walkqp"):
        return _InProcess(combo, cfg.time_limit)
    return _Isolated(combo, cfg.time_limit)


class _Isolated:
    """Runs an adapter in a worker process (:class:`walkqp.backends.isolation.IsolatedAdapter`).

    The window is sent once; the worker stops repeating when the solve
    times exceed the repeat budget or a solve fails.
    """

    def __init__(self, combo: Combination, time_limit: float) -> None:
        from walkqp.backends.isolation import IsolatedAdapter

        extra = dict(combo.extra)
        spec = extra.pop("callable", None) or combo.backend
        self.iso = IsolatedAdapter(spec, combo.variant, combo.settings, time_limit, extra)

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
