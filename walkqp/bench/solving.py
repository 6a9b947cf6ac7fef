"""How the runner calls an adapter: repeats in this process, or in an isolated worker.

The home-grown backend runs in process; every other backend runs in a worker
process (:mod:`walkqp.backends.isolation`) so that one that hangs or crashes
costs one failed row, not the run.  Each window is solved ``repeat`` times
with the same starting state, within a repeat budget; in both places the
harness times every ``solve`` call itself (``harness_s``, see
:mod:`walkqp.backends.harness`).
"""

from __future__ import annotations

import math
from typing import Any

from walkqp import backends
from walkqp.backends.harness import solve_repeats
from walkqp.bench.plan import Combination, RunConfig
from walkqp.mpc.qp import WindowQP

# ------------------------------------------------------------------ adapters


class _InProcess:
    """Runs an adapter in this process, each solve timed by the harness clock, GC off."""

    def __init__(self, combo: Combination, time_limit: float | None) -> None:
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


def open_adapter(
    combo: Combination,
    cfg: RunConfig,
    cpus: set[int] | None = None,
    affinity: set[int] | None = None,
) -> Any:
    """Where an adapter runs.

    In this process for the home-grown solver when one job runs (or with
    ``isolate`` off), else in a worker process; a worker given ``cpus`` (a
    timed backend, :func:`walkqp.bench.replay.replay`) is pinned to them, and
    then the home-grown solver runs in a pinned worker too, like every other
    timed backend.  ``affinity`` (the untimed pool: every core the run may
    use) is set on a worker without forcing isolation: a worker inherits the
    affinity of the fork server it is forked from, and a fork server started
    while the parent was pinned to one core would otherwise put every untimed
    worker on that one core (``--jobs 2`` ran on one core that way).  An adapter that cannot be built (its factory raises, in
    this process or in the worker) gives a :class:`_Unbuildable` runner: every
    window of the combination becomes a failed ``status="error"`` row saying
    why, and the run goes on with the other combinations.
    """
    # no limit (--time-limit none) is None to the adapters: no solver limit of their own,
    # the worker's watchdog at walkqp.backends.isolation.DEFAULT_TIME_LIMIT
    limit = cfg.time_limit if math.isfinite(cfg.time_limit) else None
    try:
        if cpus is None and cfg.jobs <= 1 and (not cfg.isolate or combo.backend == "walkqp"):
            return _InProcess(combo, limit)
        if not cfg.isolate and cpus is not None:
            return _InProcess(combo, limit)
        return _Isolated(combo, limit, cpus or affinity)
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

    def __init__(
        self, combo: Combination, time_limit: float | None, cpus: set[int] | None = None
    ) -> None:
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


def fresh_fork_server() -> bool:
    """Stop the fork server, so that the next worker starts a new one; True if it was stopped.

    Workers are forks of :mod:`multiprocessing`'s fork server
    (:mod:`walkqp.backends.isolation`), and a fork keeps its parent's memory
    layout: every worker of one fork server shares its address-space layout
    (ASLR is drawn at ``exec``), its loaded libraries and its heap.  A new fork
    server is a new ``exec``, so the workers of each timed round sample that
    process-level state afresh (Mytkowicz et al. 2009: layout alone moves
    times by tens of percent), as two separate runs would.  Nothing is
    stopped while a worker started by this process is alive (a fork server's
    children report their exit status through it) or before a fork server
    runs; the next worker then starts a new fork server with the same preload.
    """
    import multiprocessing as mp
    from multiprocessing import forkserver

    server = getattr(forkserver, "_forkserver", None)
    if server is None or getattr(server, "_forkserver_pid", None) is None:
        return False
    if mp.active_children():
        return False
    try:
        server._stop()
    except Exception:  # noqa: BLE001 - private API: without it the old server is kept
        return False
    return True
