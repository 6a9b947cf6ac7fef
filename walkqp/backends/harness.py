"""The harness clock: every adapter call timed by the caller, not only by the adapter.

An adapter reports its own times (``solve_s``, ``build_s``, ``wall_s``, see
:mod:`walkqp.backends.contract`), and a faulty or dishonest one can report
anything: an adapter that sleeps 0.5 s and says ``solve_s = 1e-5`` would pass
any time limit.  So the code that calls ``solve`` (the worker process of
:mod:`walkqp.backends.isolation`, and the in-process runner of
:mod:`walkqp.bench.solving`) times each call itself with ``perf_counter_ns``,
the garbage collector off, and stamps the outcome's ``harness_s``:

    harness_s = t_return - t_call

The time-limit rule and the repeat budget use ``limit_time(out) = max(solve_s,
harness_s)``, so an adapter can never make itself faster than the harness saw
it.  :func:`time_flag` flags an outcome whose adapter accounts for much less
than the harness measured.

On a loaded machine the thread can be preempted in the few microseconds
between the harness's clock and the adapter's own (measured here: 4 of 3000
quadprog solves at load 8 on 2 cores had a gap over 1 ms, every one with an
involuntary context switch).  So the harness also reads the thread's
run-queue wait (the second field of Linux's ``/proc/<pid>/task/<tid>/schedstat``:
time spent runnable but not running) before and after the call, stores it as
``info["harness_wait_s"]``, and the flag compares the adapter's account with
``harness_s - harness_wait_s``: time the thread spent waiting for a CPU is the
machine's, not the adapter's.  Where schedstat is unavailable the wait counts 0.
"""

from __future__ import annotations

import gc
import math
import os
import threading
import time
from collections.abc import Sequence
from typing import Any

from walkqp.backends.contract import SolveOutcome, sanitize_outcome
from walkqp.mpc.qp import WindowQP

__all__ = [
    "busy_time",
    "run_queue_wait_ns",
    "FLAG_BELOW_HARNESS",
    "FLAG_MIN_GAP_S",
    "FLAG_RATIO",
    "claimed_time",
    "limit_time",
    "median_finite",
    "solve_repeats",
    "time_flag",
    "timed_solve",
]

#: ``time_flag`` value of an outcome whose adapter's own account is far below the harness clock.
FLAG_BELOW_HARNESS = "adapter_time_below_harness"

#: Flag when the adapter's account is below this fraction of the harness time ...
FLAG_RATIO = 0.5

#: ... and more than this many seconds below it (the harness's own overhead is microseconds).
FLAG_MIN_GAP_S = 1e-3


_SCHEDSTAT = threading.local()


def run_queue_wait_ns() -> int | None:
    """This thread's total run-queue wait in ns (Linux schedstat), or None where unavailable."""
    fd = getattr(_SCHEDSTAT, "fd", None)
    if fd is None or _SCHEDSTAT.pid != os.getpid():  # a forked child opens its own
        if getattr(_SCHEDSTAT, "missing", False):
            return None
        try:
            fd = os.open(f"/proc/self/task/{threading.get_native_id()}/schedstat", os.O_RDONLY)
        except OSError:
            _SCHEDSTAT.missing = True
            return None
        _SCHEDSTAT.fd, _SCHEDSTAT.pid = fd, os.getpid()
    try:
        return int(os.pread(fd, 128, 0).split()[1])
    except (OSError, ValueError, IndexError):
        return None


def _finite(v: Any) -> bool:
    if v is None or isinstance(v, bool):
        return False
    try:
        return math.isfinite(float(v))
    except (TypeError, ValueError):
        return False


def timed_solve(
    adapter: Any,
    qp: WindowQP,
    previous: Any,
    previous_qp: WindowQP | None,
    catch: type[BaseException] = Exception,
) -> SolveOutcome:
    """One ``adapter.solve`` timed by the harness; the outcome sanitised, ``harness_s`` set.

    The clock runs around the adapter call only (the sanitising of
    :func:`walkqp.backends.contract.sanitize_outcome` comes after it), with
    the garbage collector off; the thread's run-queue wait over the call goes
    to ``info["harness_wait_s"]`` (0 where the kernel does not report it).
    An exception of type ``catch`` escaping the
    adapter becomes a ``status="error"`` outcome whose ``solve_s`` and
    ``wall_s`` are the harness time (the call took that long).  Whatever the
    adapter put in ``harness_s`` is overwritten.
    """
    enabled = gc.isenabled()
    w0 = run_queue_wait_ns()
    t0 = time.perf_counter_ns()
    gc.disable()
    try:
        raw = adapter.solve(qp, previous, previous_qp)
        t1 = time.perf_counter_ns()
    except catch as exc:  # a crashing adapter is a failed row, not a crashed run
        t1 = time.perf_counter_ns()
        elapsed = (t1 - t0) * 1e-9
        raw = SolveOutcome.failure(
            "error", f"{type(exc).__name__}: {exc}", solve_s=elapsed, wall_s=elapsed
        )
    finally:
        if enabled:
            gc.enable()
    w1 = run_queue_wait_ns()
    out = sanitize_outcome(raw)
    out.harness_s = (t1 - t0) * 1e-9
    out.info["harness_wait_s"] = (w1 - w0) * 1e-9 if w0 is not None and w1 is not None else 0.0
    return out


def limit_time(out: Any) -> float:
    """The time an outcome counts for against limits: ``max(solve_s, harness_s)`` (finite ones).

    NaN when neither is finite.
    """
    pair = (getattr(out, "solve_s", math.nan), getattr(out, "harness_s", math.nan))
    vals = [float(v) for v in pair if _finite(v)]
    return max(vals) if vals else math.nan


def solve_repeats(
    adapter: Any,
    qp: WindowQP,
    previous: Any,
    previous_qp: WindowQP | None,
    repeats: int,
    budget: float,
    catch: type[BaseException] = Exception,
) -> list[SolveOutcome]:
    """Up to ``repeats`` back-to-back :func:`timed_solve` calls with the same starting state.

    Repeating stops after a failed solve, or once the repeats' :func:`limit_time`
    add up to more than ``budget`` seconds: a slow solve is not repeated, and
    an adapter under-reporting its time cannot buy itself more repeats.

    A *reference entry* (one that is told the answer, not a controller: walkqp's
    ``oracle`` and ``floor`` variants solve on the true active set, found by a
    quadprog solve) may define ``prepare(qp)``: the harness calls it once before
    the repeats, outside their clock, times it itself and records it in each
    outcome's ``info["prepare_s"]``.  Otherwise that reference solve (about 2 ms
    on a free-step window) would land in the first repeat's ``harness_s`` and use
    up the repeat budget, leaving the entry one cold solve where the others get
    five.  Only walkqp's adapter defines it (``tests/test_harness_trust.py``
    checks every backend), so no solver can move its work out of the clock.
    """
    outs: list[SolveOutcome] = []
    spent = 0.0
    prepare_s = _prepare(adapter, qp)
    for _ in range(max(1, int(repeats))):
        out = timed_solve(adapter, qp, previous, previous_qp, catch)
        if prepare_s is not None:
            out.info["prepare_s"] = prepare_s
        outs.append(out)
        t = limit_time(out)
        spent += t if math.isfinite(t) else 0.0
        if not out.found or spent > budget:
            break
    return outs


def _prepare(adapter: Any, qp: WindowQP) -> float | None:
    """``adapter.prepare(qp)`` timed by the harness (s), None when the adapter has none.

    An exception is not recorded here: the solve that follows meets the same
    problem and becomes a failed row with its reason."""
    prepare = getattr(adapter, "prepare", None)
    if prepare is None:
        return None
    t0 = time.perf_counter_ns()
    try:
        prepare(qp)
    except Exception:  # noqa: BLE001 - the solve records the failure
        pass
    return (time.perf_counter_ns() - t0) * 1e-9


def busy_time(out: Any) -> float:
    """``harness_s - info["harness_wait_s"]``: the call's time less the thread's wait for a CPU.

    NaN when the harness did not time the call.
    """
    h = getattr(out, "harness_s", math.nan)
    if not _finite(h):
        return math.nan
    wait = getattr(out, "info", {}).get("harness_wait_s", 0.0)
    return max(0.0, float(h) - (float(wait) if _finite(wait) else 0.0))


def claimed_time(out: Any) -> float:
    """The adapter's own account of the whole call: ``max(wall_s, solve_s + build_s, solve_s)``.

    Missing or non-finite entries are left out (``build_s`` counts 0 when
    missing); 0 when the adapter reports no finite time at all.  An honest
    adapter's ``wall_s`` covers its whole ``solve`` call, so this is the
    harness time less the call overhead (microseconds).
    """
    solve = getattr(out, "solve_s", math.nan)
    build = getattr(out, "build_s", None)
    wall = getattr(out, "wall_s", math.nan)
    cands = [float(v) for v in (wall, solve) if _finite(v)]
    if _finite(solve):
        cands.append(float(solve) + (float(build) if _finite(build) else 0.0))
    return max(cands) if cands else 0.0


def time_flag(claimed_s: float, harness_s: float) -> str:
    """:data:`FLAG_BELOW_HARNESS` when the adapter's account is far below the harness clock, else ``""``.

    The rule: ``claimed_s < FLAG_RATIO * harness_s`` and ``harness_s -
    claimed_s > FLAG_MIN_GAP_S``, where the runner passes the
    :func:`busy_time` as ``harness_s`` (the run-queue wait taken out).  The
    ratio keeps a slow but honest call (its own account within a factor 2 of
    the harness) unflagged; the absolute gap keeps the harness's overhead (a
    few microseconds of Python call, far below 1 ms) from ever flagging a fast
    honest call.
    """
    if not (math.isfinite(harness_s) and math.isfinite(claimed_s)):
        return ""
    if claimed_s < FLAG_RATIO * harness_s and harness_s - claimed_s > FLAG_MIN_GAP_S:
        return FLAG_BELOW_HARNESS
    return ""


def median_finite(values: Sequence[float]) -> float:
    """Median of the finite values (NaN when there is none)."""
    vals = sorted(float(v) for v in values if _finite(v))
    if not vals:
        return math.nan
    k = len(vals) // 2
    return vals[k] if len(vals) % 2 else 0.5 * (vals[k - 1] + vals[k])
