"""How the runner calls an adapter: repeats in this process, or in an isolated worker.

The home-grown backend runs in process; every other backend runs in a worker
process (:mod:`walkqp.backends.isolation`) so that one that hangs or crashes
costs one failed row, not the run.  Each window is solved ``repeat`` times
with the same starting state, within a repeat budget; in both places the
harness times every ``solve`` call itself (``harness_s``, see
:mod:`walkqp.backends.harness`).
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from walkqp import backends
from walkqp.backends.formulations import mode as form_mode
from walkqp.backends.harness import solve_repeats
from walkqp.bench.plan import Combination, RunConfig
from walkqp.mpc.forms import CONDENSED, FormBuilder, FormedQP, to_condensed
from walkqp.mpc.qp import WindowQP


def adapter_settings(combo: Combination) -> tuple[str, dict[str, Any]]:
    """The factory spec and the extra settings of a combination's adapter.

    A non-condensed combination's adapter gets ``settings["formulation"]``
    (the canonical name, e.g. ``"sparse"``), so that an adapter that reads the
    window's OCP itself (:mod:`walkqp.backends.formulations`, ``mode="own"``)
    knows the form to assemble.
    """
    extra = dict(combo.extra)
    spec = extra.pop("callable", None) or combo.backend
    if combo.formulation != CONDENSED:
        extra["formulation"] = combo.formulation
    return spec, extra


class _WindowByWindow:
    """What a runner without a faster way does for a run of windows: one after another."""

    def solve_run(
        self,
        qps: Sequence[WindowQP],
        previous: Any,
        previous_qp: WindowQP | None,
        repeats: int,
        budget: float,
    ) -> Iterator[list[Any]]:
        """A run of consecutive windows of one warm/hot chain, one window after another.

        Window i is solved from the last outcome of window i - 1 when that one was
        found (``previous``, ``previous_qp`` for the first), then its last outcome
        is committed; its outcomes are yielded.  Every runner's ``solve_run`` does
        this; an isolated runner does it in its worker
        (:meth:`walkqp.backends.isolation.IsolatedAdapter.solve_chain`), without a
        round trip per window.
        """
        for qp in qps:
            outs = self.solve_many(qp, previous, previous_qp, repeats, budget)
            out = outs[-1]
            self.commit(qp, out)
            yield outs
            previous, previous_qp = (out, qp) if out.found else (None, None)


# ------------------------------------------------------------------ adapters


class _InProcess(_WindowByWindow):
    """Runs an adapter in this process, each solve timed by the harness clock, GC off.

    Every runner's ``solve_many`` takes ``first``: the untimed priming solve of a
    chain (:meth:`walkqp.bench.replay._Chain.prime`), which an isolated runner gives
    its worker's start-up time to answer (kernels compiled on first use).
    """

    def __init__(self, combo: Combination, time_limit: float | None) -> None:
        spec, extra = adapter_settings(combo)
        self.adapter = backends.make_adapter(spec, combo.variant, combo.settings, time_limit, extra)

    def reset(self) -> None:
        self.adapter.reset()

    def solve_many(
        self,
        qp: WindowQP,
        previous: Any,
        previous_qp: WindowQP | None,
        repeats: int,
        budget: float,
        first: bool = False,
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
    builder: Any = None,
) -> Any:
    """Where an adapter runs, and which form of the window it is handed.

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

    A combination in another formulation than ``condensed`` whose adapter
    takes formed windows (:func:`walkqp.backends.formulations.mode`) is
    wrapped in :class:`_Formed`: the runner keeps handing it condensed
    windows and outcomes in U; the adapter sees the
    :class:`walkqp.mpc.forms.FormedQP` of each (made by a
    :class:`walkqp.mpc.forms.FormBuilder` over ``builder``, the scenario's
    :class:`walkqp.mpc.window.WindowBuilder`) and its own outcomes in that form.
    """
    # no limit (--time-limit none) is None to the adapters: no solver limit of their own,
    # the worker's watchdog at walkqp.backends.isolation.DEFAULT_TIME_LIMIT
    limit = cfg.time_limit if math.isfinite(cfg.time_limit) else None
    try:
        if cpus is None and cfg.jobs <= 1 and (not cfg.isolate or combo.backend == "walkqp"):
            runner: Any = _InProcess(combo, limit)
        elif not cfg.isolate and cpus is not None:
            runner = _InProcess(combo, limit)
        else:
            runner = _Isolated(combo, limit, cpus or affinity)
        if combo.formulation == CONDENSED or form_mode(combo.backend, combo.variant) == "own":
            return runner
        if builder is None:
            runner.close()
            raise ValueError(
                f"formulation {combo.formulation!r} needs the scenario's window builder"
            )
        return _Formed(runner, FormBuilder(builder, combo.formulation))
    except Exception as exc:  # noqa: BLE001 - a user factory can raise anything
        return _Unbuildable(f"adapter could not be built: {type(exc).__name__}: {exc}")


class _Formed:
    """A runner handed the windows of one formulation, seen from the caller as a condensed one.

    :meth:`solve_many` forms the window (and the previous one) with the
    :class:`walkqp.mpc.forms.FormBuilder` (one FormedQP per window object, so
    a worker is sent each once), solves it, and returns the outcomes mapped
    to U (:func:`walkqp.mpc.forms.to_condensed`).  The outcome a caller hands
    back as ``previous`` (or commits) is traded for the form's own one; an
    outcome made by the caller (a budgeted closed loop's applied plan) is
    lifted into the form: the states by the dynamics from U
    (:meth:`walkqp.mpc.forms.FormedQP.lift`), the polygon multipliers through
    ``row_map``.
    """

    _KEEP = 4

    def __init__(self, inner: Any, forms: FormBuilder) -> None:
        self.inner, self.forms = inner, forms
        self._formed: list[tuple[WindowQP, FormedQP]] = []
        self._raw: list[tuple[Any, Any]] = []
        #: seconds the last new window took to form (the closed loop's window_build_s)
        self.last_build_s: float | None = None

    def form(self, qp: WindowQP | None) -> FormedQP | None:
        if qp is None:
            return None
        for w, f in self._formed:
            if w is qp:
                return f
        t0 = time.perf_counter_ns()
        f = self.forms.rebuild(qp)
        self.last_build_s = (time.perf_counter_ns() - t0) * 1e-9
        self._formed = [*self._formed, (qp, f)][-self._KEEP :]
        return f

    def raw(self, outcome: Any, qp: WindowQP | None) -> Any:
        """The form's outcome behind a mapped one (or the mapped one lifted into the form)."""
        if outcome is None:
            return None
        for mapped, raw in self._raw:
            if mapped is outcome:
                return raw
        F = self.form(qp)
        if F is None:
            return None
        out = copy.copy(outcome)
        out.info = dict(outcome.info)
        x = None if outcome.x is None else np.asarray(outcome.x, dtype=float)
        out.x = F.lift(x) if x is not None and x.shape == F.u_index.shape else None
        if outcome.z is not None and np.asarray(outcome.z).shape == F.row_map.shape:
            z = np.zeros(F.n_ineq)
            z[F.row_map] = outcome.z
            out.z = z
        else:
            out.z = None
        out.y = None
        if outcome.working_set is not None:
            ws = np.asarray(outcome.working_set, dtype=np.intp)
            out.working_set = F.row_map[ws[(ws >= 0) & (ws < F.row_map.shape[0])]]
        return out

    def reset(self) -> None:
        self._raw = []
        self.inner.reset()

    def solve_many(
        self,
        qp: WindowQP,
        previous: Any,
        previous_qp: WindowQP | None,
        repeats: int,
        budget: float,
        first: bool = False,
    ) -> list[Any]:
        F = self.form(qp)
        prev = self.raw(previous, previous_qp)
        outs = self.inner.solve_many(F, prev, self.form(previous_qp), repeats, budget, first)
        mapped = [to_condensed(F, o) for o in outs]
        if mapped:
            self._raw = [*self._raw, (mapped[-1], outs[-1])][-self._KEEP :]
        return mapped

    def solve_run(
        self,
        qps: Sequence[WindowQP],
        previous: Any,
        previous_qp: WindowQP | None,
        repeats: int,
        budget: float,
    ) -> Iterator[list[Any]]:
        """The inner runner's ``solve_run`` on the formed windows (all formed first), mapped to U."""
        prev = self.raw(previous, previous_qp)
        prev_F = self.form(previous_qp)
        Fs = [self.form(qp) for qp in qps]
        outcomes = self.inner.solve_run(Fs, prev, prev_F, repeats, budget)
        for F, outs in zip(Fs, outcomes, strict=False):  # a failure may cut the run short
            mapped = [to_condensed(F, o) for o in outs]
            if mapped:
                self._raw = [*self._raw, (mapped[-1], outs[-1])][-self._KEEP :]
            yield mapped

    def commit(self, qp: WindowQP, outcome: Any) -> None:
        self.inner.commit(self.form(qp), self.raw(outcome, qp))

    def close(self) -> None:
        self.inner.close()


class _Unbuildable(_WindowByWindow):
    """Stands in for an adapter whose factory failed: every solve is a failed outcome."""

    def __init__(self, reason: str) -> None:
        self.reason = reason

    def reset(self) -> None:
        pass

    def solve_many(
        self,
        qp: WindowQP,
        previous: Any,
        previous_qp: WindowQP | None,
        repeats: int,
        budget: float,
        first: bool = False,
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

        spec, extra = adapter_settings(combo)
        self.iso = IsolatedAdapter(
            spec, combo.variant, combo.settings, time_limit, extra, cpus=cpus
        )

    def reset(self) -> None:
        self.iso.reset()

    def solve_many(
        self,
        qp: WindowQP,
        previous: Any,
        previous_qp: WindowQP | None,
        repeats: int,
        budget: float,
        first: bool = False,
    ) -> list[Any]:
        # a worker's first solve may compile kernels (numba, first use of a type
        # signature): it may take as long as starting the worker (an untimed priming solve)
        grace = self.iso.startup_timeout_s if first else 0.0
        return list(self.iso.solve_many(qp, previous, previous_qp, repeats, budget, grace))

    def solve_run(
        self,
        qps: Sequence[WindowQP],
        previous: Any,
        previous_qp: WindowQP | None,
        repeats: int,
        budget: float,
    ) -> Iterator[list[Any]]:
        return self.iso.solve_chain(qps, previous, previous_qp, repeats, budget)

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
