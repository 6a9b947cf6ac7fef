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


def open_adapter(combo: Combination, cfg: RunConfig, cpus: set[int] | None = None) -> Any:
    """Where an adapter runs.

    In this process for the home-grown solver when one job runs (or with
    ``isolate`` off), else in a worker process; a worker given ``cpus`` (a
    timed backend, :func:`walkqp.bench.replay.replay`) is pinned to them, and
    then the home-grown solver runs in a pinned worker too, like every other
    timed backend.  An adapter that cannot be built (its factory raises, in
    this process or in the worker) gives a :class:`_Unbuildable` runner: every
    window of the combination becomes a failed ``status="error"`` row saying
    why, and the run goes on with the other combinations.
    """
    try:
        if cpus is None and cfg.jobs <= 1 and (not cfg.isolate or combo.backend == "walkqp"):
            return _InProcess(combo, cfg.time_limit)
        if not cfg.isolate and cpus is not None:
            return _InProcess(combo, cfg.time_limit)
        return _Isolated(combo, cfg.time_limit, cpus)
    except Exception as exc:  # noqa: BLE001 - a user factory can raise anything
        return _Unbuildable(f"adapter could not be built: {type(exc).__name__}: {exc}")


class _Unbuildable:
    """Stands in for an adapter whose factory failed: every solve is a failed outcome."""

    def __init__(self, reason: str) -> None:
        self.reason = reason

    def reset(self) -> None:
        pass

    def solve_many(
        self, qp: WindowQP, previous: Any, previous_qp: WindowQP | None, repeats: int, budget: float
    ) -> list[Any]:
        return [backends.SolveOutcome.failure("error", self.reason)]

    def commit(self, qp: WindowQP, outcome: Any) -> None:
        pass

    def close(self) -> None:
        pass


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
