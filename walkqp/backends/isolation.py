"""Run an adapter in a worker process, with a time limit per solve.

Backends without a time limit of their own (cvxopt, ecos, piqp, proxqp,
quadprog, pyqpmad, user callables, see
:func:`walkqp.backends.has_native_time_limit`) can hang or crash the
benchmark.  :class:`IsolatedAdapter` builds the adapter inside a worker
process, which therefore holds the adapter's persistent (hot-start) state, and
talks to it over a pipe:

* ``solve_many(qp, previous, previous_qp, repeats)`` sends the window once and
  receives the ``repeats`` outcomes, each timed *inside* the worker (the
  adapter's own ``solve_s`` / ``build_s`` / ``wall_s``, and the worker's
  clock around the adapter call, ``harness_s``, see
  :mod:`walkqp.backends.harness`; no IPC included; ``info["ipc_wall_s"]``
  holds the parent's round trip for the whole batch).
  The repeats run back to back and their outcomes are sent after the last
  one: a pipe write between two repeats wakes the parent, and the context
  switch that follows lands in the next repeat's time, which distorts the
  fastest entries most.
* ``solve_chain(windows, previous, previous_qp, repeats)`` sends a run of
  consecutive windows of one warm/hot chain at once: the worker solves each,
  commits it and starts the next from it, and streams each window's outcomes
  back as it finishes, so a window costs no round trip (two wake-ups of a
  sleeping process) and the parent makes its rows meanwhile.
* If the worker does not answer within ``time_limit * repeats + margin_s``
  seconds it is killed and the missing repeats are returned as
  ``status="timeout"`` outcomes; if it dies (segfault, ``os._exit``...) they
  are ``status="crash"`` with the exit code / signal in ``reason``.  Outcomes
  received before the failure (earlier windows) are kept; the repeats of the
  window that failed all become failures, since they travel together.
* The next call starts a fresh worker: the persistent state (factorizations,
  working set) is lost, which the first outcome after the restart notes with
  ``info["worker_restarted"] = True`` and ``info["note"]``.
* An exception escaping the adapter's ``solve`` (a user adapter breaking the
  contract) becomes a ``status="error"`` outcome; outcomes pass through
  :func:`walkqp.backends.sanitize_outcome` (NaN check) in the worker.

Start method: ``forkserver`` by default (``spawn`` where unavailable).  Plain
``fork`` copies the parent at an arbitrary point: the parent has run solvers
that use OpenMP / BLAS thread pools (HiGHS, PIQP, Clarabel, ...) and a forked
child of a multi-threaded process can deadlock in them.  ``spawn`` is safe but
pays a fresh interpreter plus the numpy / scipy / qpsolvers imports at every
worker (re)start (0.7 s measured here).  The fork server is a clean,
single-threaded process started once (0.5 s) that preloads those modules and
has run no solver, so each new worker is a cheap fork of it (10 ms).  As with
any ``spawn``/``forkserver`` use, a script creating isolated adapters must
guard its entry point with ``if __name__ == "__main__":`` (the workers
re-import the main module).  The parent's ``sys.path`` is sent to every
worker so that ``module:function`` factories importable in the parent (e.g.
from a test directory) are importable in the worker.

Each window crosses the pipe once (later messages refer to it by a token),
the precomputed sampling data attached to it (``WindowQP.precomputed``) once
per object, and P not at all when it is that data's Hessian.

Use as a context manager, or call :meth:`IsolatedAdapter.close`; a finalizer
also stops the worker at interpreter exit.  Workers are always joined after
being stopped or killed, so no zombie is left behind.
"""

from __future__ import annotations

import atexit
import dataclasses
import math
import multiprocessing as mp
import os
import signal
import sys
import time
import traceback
import weakref
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from walkqp.backends.contract import SolveOutcome
from walkqp.backends.harness import solve_repeats
from walkqp.backends.registry import make_adapter
from walkqp.mpc.lazy import Deferred
from walkqp.mpc.qp import WindowQP

__all__ = ["IsolatedAdapter", "DEFAULT_TIME_LIMIT", "default_start_method"]

#: Windows the worker keeps (the current one, its predecessor, one spare).
_WINDOW_CACHE = 3

#: Per-solve time limit used when none is given (qpbenchmark's runtime tolerance).
DEFAULT_TIME_LIMIT = 10.0

_PRELOAD = [
    "numpy",
    "scipy.linalg",
    "scipy.sparse",
    "qpsolvers",
    "walkqp.mpc.qp",
    "walkqp.backends",
]


_USED_FORKSERVER = False


def _stop_helpers() -> None:
    """At exit, stop (and reap) the fork server and resource tracker we started.

    They would otherwise exit on their own after the parent, as orphans, and
    linger as zombies where PID 1 does not reap promptly.
    """
    if not _USED_FORKSERVER:
        return
    try:
        from multiprocessing import forkserver

        forkserver._forkserver._stop()
    except Exception:  # noqa: BLE001 - private API, best effort
        pass
    try:
        from multiprocessing import resource_tracker

        resource_tracker._resource_tracker._stop()
    except Exception:  # noqa: BLE001
        pass


atexit.register(_stop_helpers)


def default_start_method() -> str:
    """``"forkserver"`` where available, else ``"spawn"``."""
    return "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"


# --------------------------------------------------------------------------
# Worker side
# --------------------------------------------------------------------------


def _silence_stdout() -> None:
    """Send the worker's file descriptor 1 to /dev/null.

    Some solver libraries print banners from C code (HiGHS prints one per
    solve) that would flood the benchmark's output; the worker talks to the
    parent over its pipe only.  Standard error is kept for real errors.
    """
    import os

    try:
        sys.stdout.flush()
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, 1)
        os.close(fd)
    except OSError:
        pass


def _worker_main(
    conn: Any,
    factory_spec: str,
    variant: str,
    settings_profile: str,
    time_limit: float | None,
    extra_settings: dict[str, Any] | None,
    sys_path: list[str],
) -> None:
    """Worker loop: build the adapter, then serve solve / commit / reset."""
    _silence_stdout()
    for p in reversed(sys_path):
        if p not in sys.path:
            sys.path.insert(0, p)
    try:
        adapter = make_adapter(factory_spec, variant, settings_profile, time_limit, extra_settings)
    except BaseException as exc:  # noqa: BLE001 - reported to the parent
        conn.send(("init_error", type(exc).__name__, str(exc), traceback.format_exc()))
        conn.close()
        return
    conn.send(("ready", None))
    pre_cache: dict[int, Any] = {}
    windows: dict[int, WindowQP] = {}  # the last few windows received, by token

    def decode(enc: Any) -> WindowQP | None:
        """Rebuild a window sent by :meth:`_Worker.encode` (or fetch a cached one)."""
        if enc is None:
            return None
        if enc[0] == "ref":
            return windows[enc[1]]
        _, token, qp, pre_id, p_from_pre, new_pre = enc
        if new_pre is not None:
            pre_cache.clear()
            pre_cache[new_pre[0]] = new_pre[1]
        if pre_id is not None:
            pre = pre_cache.get(pre_id)
            extra: dict[str, Any] = {"P": pre.H} if p_from_pre else {}
            st = qp.structure
            if st is not None and st.Pzu is None:
                st = dataclasses.replace(st, Pzu=pre.pred.Pzu, Pzs=pre.pred.Pzs)
                extra["structure"] = st
                if isinstance(qp.__dict__.get("G"), str):  # _G_FROM_STRUCTURE
                    extra["G"] = st.dense_G()  # before any clock: the adapters read a built G
            qp = dataclasses.replace(qp, precomputed=pre, **extra)
        windows[token] = qp
        for old in sorted(windows)[:-_WINDOW_CACHE]:
            del windows[old]
        return qp

    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        kind = msg[0]
        if kind == "solve":
            _, qp_enc, previous, prev_enc, repeats, budget = msg
            qp = decode(qp_enc)
            prev_qp = decode(prev_enc)
            # each call timed by the harness clock too, GC off; a slow or failing
            # solve is not repeated (the repeat budget counts max(solve_s, harness_s))
            outs = solve_repeats(adapter, qp, previous, prev_qp, repeats, budget, BaseException)
            # all repeats in one message: one pickle, one write, one wake-up of the parent
            # (they are all done before any is sent, so nothing is held back)
            conn.send(("outcomes", outs))
        elif kind == "chain":
            # a run of consecutive windows of one warm/hot chain: each solved, committed
            # and used as the next one's previous window here, its outcomes streamed back
            _, encs, previous, prev_enc, repeats, budget = msg
            prev_qp = decode(prev_enc)
            for i, enc in enumerate(encs):
                qp = decode(enc)
                outs = solve_repeats(adapter, qp, previous, prev_qp, repeats, budget, BaseException)
                out = outs[-1]
                try:
                    adapter.commit(qp, out)
                except BaseException:  # noqa: BLE001 - as an acknowledged commit's error: ignored
                    pass
                conn.send(("chain", i, outs))
                previous, prev_qp = (out, qp) if out.found else (None, None)
        elif kind == "commit":
            _, qp_enc, outcome = msg
            try:
                adapter.commit(decode(qp_enc), outcome)
                conn.send(("ack", None))
            except BaseException as exc:  # noqa: BLE001
                conn.send(("ack", f"{type(exc).__name__}: {exc}"))
        elif kind == "reset":
            try:
                adapter.reset()
                conn.send(("ack", None))
            except BaseException as exc:  # noqa: BLE001
                conn.send(("ack", f"{type(exc).__name__}: {exc}"))
        elif kind == "close":
            conn.close()
            return


# --------------------------------------------------------------------------
# Parent side
# --------------------------------------------------------------------------

#: what a window sent to a worker holds for G when the worker rebuilds it from the structure
_G_FROM_STRUCTURE = "from structure"
_G_CHECKED: dict[int, tuple[WindowQP, bool]] = {}


def g_from_structure(qp: WindowQP, st: Any) -> bool:
    """Whether ``qp.G`` is exactly ``st.dense_G()`` (the same floats), so that it need not travel.

    A window's builder makes G from its structure (``dense_rows``, or the row
    table's gather of the same products), but a hand-made or edited window may
    not: the arrays are compared, once per window (a lazy G is built for the
    comparison only, the window's own stays unbuilt).
    """
    hit = _G_CHECKED.get(id(qp))
    if hit is not None and hit[0] is qp:
        return hit[1]
    raw = qp.__dict__.get("G")
    G = raw() if isinstance(raw, Deferred) else raw
    try:
        ref = st.dense_G()
        ok = bool(
            isinstance(G, np.ndarray) and G.shape == ref.shape and G.dtype == ref.dtype
            and np.array_equal(G, ref)
        )  # fmt: skip
    except Exception:  # noqa: BLE001 - a structure that cannot rebuild G: send G
        ok = False
    if len(_G_CHECKED) >= 16:
        _G_CHECKED.clear()
    _G_CHECKED[id(qp)] = (qp, ok)
    return ok


_ERROR_TYPES: dict[str, type[BaseException]] = {
    "KeyError": KeyError,
    "ValueError": ValueError,
    "TypeError": TypeError,
    "ImportError": ImportError,
    "ModuleNotFoundError": ModuleNotFoundError,
    "BackendUnavailableError": ImportError,
    "AttributeError": AttributeError,
}


class _Worker:
    """One worker process and its pipe."""

    def __init__(self, ctx: Any, args: tuple, startup_timeout_s: float) -> None:
        parent_conn, child_conn = ctx.Pipe(duplex=True)
        self.process = ctx.Process(target=_worker_main, args=(child_conn, *args), daemon=True)
        self.process.start()
        child_conn.close()
        self.conn = parent_conn
        self.sent_pre: Any = None  # precomputed object last sent (kept alive: ids stay valid)
        self.sent_windows: list[tuple[int, WindowQP]] = []  # mirrors the worker's window cache
        self.next_token = 0
        if not self.conn.poll(startup_timeout_s):
            self.kill()
            raise RuntimeError(f"worker did not start within {startup_timeout_s} s")
        try:
            msg = self.conn.recv()
        except EOFError:
            code = self.exit_description()
            self.kill()
            raise RuntimeError(f"worker died during start-up ({code})") from None
        if msg[0] == "init_error":
            self.kill()
            _, name, text, tb = msg
            exc_type = _ERROR_TYPES.get(name, RuntimeError)
            if exc_type is KeyError:
                raise KeyError(text.strip("'\"")) from None
            raise exc_type(f"{text}") from None

    def encode(self, qp: WindowQP | None) -> Any:
        """What to send for ``qp``: a reference when the worker already has it.

        A window travels once: later messages about it (the next window's
        ``previous_qp``, the commit) send its token.  Its precomputed sampling
        data is sent once per object, and P is not sent when it is that data's
        Hessian (the builder shares one P per sampling sequence), which the
        worker restores from it.  The row structure (``qp.structure``, what the
        structured home-grown solver reads) is sent without its Pzu and Pzs
        when they are the sampling data's, and restored from it likewise; the
        dense G then stays behind too when it is the structure's product
        (:func:`g_from_structure`), and the worker rebuilds it on receipt,
        before any clock starts.
        """
        if qp is None:
            return None
        for token, sent in self.sent_windows:
            if sent is qp:
                return ("ref", token)
        pre = qp.precomputed
        pre_id = new_pre = None
        p_from_pre = False
        changes: dict[str, Any] = {}
        st = getattr(qp, "structure", None)
        if st is not None and pre is not None:
            # the structure travels without its (N, N) matrices when they are the
            # sampling data's (sent once): the worker puts them back
            pred = getattr(pre, "pred", None)
            if pred is not None and st.Pzu is pred.Pzu and st.Pzs is pred.Pzs:
                changes["structure"] = dataclasses.replace(st, Pzu=None, Pzs=None)
                if g_from_structure(qp, st):
                    # nor does the dense G (m x 2N, 400 kB on nominal: 260 us to pickle,
                    # 230 us to unpickle, several pipe buffers): the worker rebuilds it
                    changes["G"] = _G_FROM_STRUCTURE
        if pre is not None:
            if self.sent_pre is not pre:
                self.sent_pre = pre
                new_pre = (id(pre), pre)
            pre_id = id(pre)
            changes["precomputed"] = None
            if qp.P is getattr(pre, "H", None):
                changes["P"] = None
                p_from_pre = True
        token = self.next_token
        self.next_token += 1
        self.sent_windows = [*self.sent_windows, (token, qp)][-_WINDOW_CACHE:]
        return (
            "new",
            token,
            dataclasses.replace(qp, **changes) if changes else qp,
            pre_id,
            p_from_pre,
            new_pre,
        )

    def alive(self) -> bool:
        return self.process.is_alive()

    def exit_description(self) -> str:
        self.process.join(timeout=1.0)
        code = self.process.exitcode
        if code is None:
            return "still running"
        if code < 0:
            try:
                return f"killed by signal {signal.Signals(-code).name}"
            except ValueError:
                return f"killed by signal {-code}"
        return f"exit code {code}"

    def kill(self) -> None:
        proc = self.process
        if proc.is_alive():
            proc.terminate()
            proc.join(timeout=1.0)
        if proc.is_alive():
            proc.kill()
            proc.join(timeout=5.0)
        else:
            proc.join(timeout=1.0)
        try:
            self.conn.close()
        except OSError:
            pass
        try:
            proc.close()
        except ValueError:
            pass

    def close(self, timeout: float = 2.0) -> None:
        try:
            if self.process.is_alive():
                self.conn.send(("close",))
                self.process.join(timeout=timeout)
        except (OSError, ValueError, BrokenPipeError):
            pass
        self.kill()


def _finalize(holder: dict[str, Any]) -> None:
    worker = holder.get("worker")
    if worker is not None:
        holder["worker"] = None
        worker.close()


class IsolatedAdapter:
    """An adapter running in a worker process, with a time limit per solve.

    Parameters
    ----------
    factory_spec : a registered backend name (``"osqp"``) or a
        ``"module:function"`` user callable, as for
        :func:`walkqp.backends.make_adapter`.
    variant, settings_profile, extra_settings : as for ``make_adapter``.
    time_limit : per-solve time limit in seconds (default
        :data:`DEFAULT_TIME_LIMIT`); also passed to the adapter.
    margin_s : slack added to ``time_limit * repeats`` for IPC and start-up.
    startup_timeout_s : time allowed to start a worker and build the adapter.
    start_method : multiprocessing start method (default
        :func:`default_start_method`).
    cpus : processors the worker may run on (``os.sched_setaffinity``), e.g.
        one core of its own for a timed backend; None leaves it to the OS.

    Raises
    ------
    KeyError, ValueError, ImportError
        As ``make_adapter`` would, raised when the first worker is started
        (in the constructor).
    """

    def __init__(
        self,
        factory_spec: str,
        variant: str = "cold",
        settings_profile: str = "default",
        time_limit: float | None = None,
        extra_settings: dict[str, Any] | None = None,
        *,
        margin_s: float = 2.0,
        startup_timeout_s: float = 120.0,
        start_method: str | None = None,
        cpus: set[int] | None = None,
    ) -> None:
        self.factory_spec = factory_spec
        self.cpus = set(cpus) if cpus else None
        self.backend = factory_spec
        self.variant = variant
        self.settings_profile = settings_profile
        self.time_limit = DEFAULT_TIME_LIMIT if time_limit is None else float(time_limit)
        self.extra_settings = dict(extra_settings or {})
        self.margin_s = float(margin_s)
        self.startup_timeout_s = float(startup_timeout_s)
        self.start_method = start_method or default_start_method()
        self.restarts = 0
        self._ctx = mp.get_context(self.start_method)
        if self.start_method == "forkserver":
            global _USED_FORKSERVER
            _USED_FORKSERVER = True
            self._set_preload()
        self._holder: dict[str, Any] = {"worker": None}
        self._finalizer = weakref.finalize(self, _finalize, self._holder)
        self._pending_restart_note = False
        self._unacked = 0  # commits sent whose acknowledgement has not been read yet
        self._start()

    # -- worker management -------------------------------------------------

    def _set_preload(self) -> None:
        try:
            from multiprocessing import forkserver

            if getattr(forkserver._forkserver, "_forkserver_pid", None) is None:
                self._ctx.set_forkserver_preload(_PRELOAD)
        except Exception:  # noqa: BLE001 - preload is an optimisation only
            pass

    def _start(self) -> _Worker:
        args = (
            self.factory_spec,
            self.variant,
            self.settings_profile,
            self.time_limit,
            self.extra_settings,
            list(sys.path),
        )
        worker = _Worker(self._ctx, args, self.startup_timeout_s)
        self._unacked = 0
        if self.cpus and hasattr(os, "sched_setaffinity"):
            os.sched_setaffinity(worker.process.pid, self.cpus)
        self._holder["worker"] = worker
        return worker

    @property
    def _worker(self) -> _Worker | None:
        return self._holder["worker"]

    def _ensure_worker(self) -> _Worker:
        worker = self._worker
        if worker is None or not worker.alive():
            if worker is not None:
                worker.kill()
                self._holder["worker"] = None
            worker = self._start()
            self.restarts += 1
            self._pending_restart_note = True
        return worker

    def _drop_worker(self) -> None:
        worker = self._worker
        self._holder["worker"] = None
        if worker is not None:
            worker.kill()

    @property
    def pid(self) -> int | None:
        """Process id of the current worker (None when there is none)."""
        worker = self._worker
        return None if worker is None else worker.process.pid

    # -- adapter protocol ----------------------------------------------------

    def solve_many(
        self,
        qp: WindowQP,
        previous: SolveOutcome | None,
        previous_qp: WindowQP | None,
        repeats: int = 1,
        budget: float = math.inf,
        grace_s: float = 0.0,
    ) -> list[SolveOutcome]:
        """Solve ``qp`` up to ``repeats`` times in the worker; see the module docstring.

        ``grace_s`` adds to this call's deadline: a worker's first solve may
        compile kernels (numba compiles a kernel on its first call with a new
        type signature, seconds where its on-disk cache is cold), which a
        priming solve must be allowed to finish, or every fresh worker would
        be killed mid-compile and the cache never written.

        The worker stops repeating once the solve times add up to more than
        ``budget`` seconds, or after a failed solve, so fewer outcomes than
        ``repeats`` may come back (each repeat still counts in the deadline).
        """
        repeats = max(1, int(repeats))
        try:
            worker = self._ensure_worker()
        except Exception as exc:  # noqa: BLE001
            return [
                SolveOutcome.failure("error", f"cannot start worker: {exc}") for _ in range(repeats)
            ]
        qp_enc = worker.encode(qp)
        prev_enc = worker.encode(previous_qp)
        t_start = time.monotonic()
        deadline = t_start + self.time_limit * repeats + self.margin_s + max(0.0, grace_s)
        outcomes: list[SolveOutcome] = []
        failure: tuple[str, str] | None = None
        try:
            worker.conn.send(("solve", qp_enc, previous, prev_enc, repeats, budget))
        except (OSError, ValueError, BrokenPipeError) as exc:
            failure = ("crash", f"worker pipe broken: {exc}")
        t_last = time.monotonic()
        while failure is None:
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not worker.conn.poll(max(0.0, remaining)):
                failure = (
                    "timeout",
                    f"no answer within {self.time_limit * repeats + self.margin_s:.3g} s "
                    f"(time_limit={self.time_limit:g} s x {repeats} + margin {self.margin_s:g} s); "
                    "worker killed",
                )
                break
            try:
                msg = worker.conn.recv()
            except (EOFError, OSError):
                failure = ("crash", f"worker died ({worker.exit_description()})")
                break
            if msg[0] == "outcomes":
                outcomes.extend(msg[1])
                t_last = time.monotonic()
                break
            if msg[0] == "ack":  # a commit's, sent before this solve
                self._unacked = max(0, self._unacked - 1)
        ipc_wall = time.monotonic() - t_start
        if failure is not None:
            outcomes = self._failed(failure, outcomes, repeats, time.monotonic() - t_last)
        else:
            self._note_restart(outcomes)
        for out in outcomes:
            out.info["ipc_wall_s"] = ipc_wall
        return outcomes

    def solve_chain(
        self,
        qps: Sequence[WindowQP],
        previous: SolveOutcome | None,
        previous_qp: WindowQP | None,
        repeats: int = 1,
        budget: float = math.inf,
    ) -> Iterator[list[SolveOutcome]]:
        """Solve consecutive windows of one chain in the worker; yield each window's outcomes.

        What ``solve_many`` then ``commit`` do window by window, in one message:
        window i is solved (up to ``repeats`` times within ``budget``) from the
        previous window's last outcome when that one was found (``previous``,
        ``previous_qp`` for the first), its last outcome is committed, and its
        outcomes are sent back as soon as they are ready, so the caller makes
        window i's row while the worker solves window i + 1.  The worker never
        waits for the caller between windows: the two wake-ups of a round trip
        per window are paid once per run (``tests/chain_cost_probe.py``, pinned
        worker, 300 nominal windows: the runner's cost beyond the solves falls
        from 1.2 to 0.83 ms a window for walkqp guess, 1.5 to 0.79 ms for
        pyqpmad hot, medians of 3 rounds on an idle 2-core EPYC).

        Each window has the deadline of :meth:`solve_many`, ``time_limit *
        repeats + margin_s``, counted from the arrival of the window before
        it.  On a timeout or a crash the window's outcomes are failures, as
        in :meth:`solve_many`, the worker is dropped and the iteration stops:
        the caller goes on from the next window (a fresh worker, the chain's
        state lost).  A caller that stops iterating early also drops the
        worker (its remaining outcomes would still be in the pipe).
        """
        repeats = max(1, int(repeats))
        if not qps:
            return
        try:
            worker = self._ensure_worker()
        except Exception as exc:  # noqa: BLE001
            yield [
                SolveOutcome.failure("error", f"cannot start worker: {exc}") for _ in range(repeats)
            ]
            return
        prev_enc = worker.encode(previous_qp)
        encs = [worker.encode(qp) for qp in qps]
        allowed = self.time_limit * repeats + self.margin_s
        done = 0
        failure: tuple[str, str] | None = None
        t_last = time.monotonic()
        try:
            worker.conn.send(("chain", encs, previous, prev_enc, repeats, budget))
        except (OSError, ValueError, BrokenPipeError) as exc:
            failure = ("crash", f"worker pipe broken: {exc}")
        try:
            while failure is None and done < len(qps):
                remaining = t_last + allowed - time.monotonic()
                if remaining <= 0 or not worker.conn.poll(max(0.0, remaining)):
                    failure = (
                        "timeout",
                        f"no answer within {allowed:.3g} s (time_limit={self.time_limit:g} s x "
                        f"{repeats} + margin {self.margin_s:g} s); worker killed",
                    )
                    break
                try:
                    msg = worker.conn.recv()
                except (EOFError, OSError):
                    failure = ("crash", f"worker died ({worker.exit_description()})")
                    break
                if msg[0] == "ack":  # a commit's, sent before this run
                    self._unacked = max(0, self._unacked - 1)
                    continue
                now = time.monotonic()
                outs = list(msg[2])
                for out in outs:
                    out.info["ipc_wall_s"] = now - t_last
                t_last = now
                self._note_restart(outs)
                done += 1
                yield outs
        finally:
            if failure is None and done < len(qps):
                self._drop_worker()  # the caller stopped early: the pipe holds stale outcomes
        if failure is not None:
            yield self._failed(failure, [], repeats, time.monotonic() - t_last)

    def _failed(
        self, failure: tuple[str, str], outcomes: list[SolveOutcome], repeats: int, elapsed: float
    ) -> list[SolveOutcome]:
        """``outcomes`` padded to ``repeats`` with the failure; the worker dropped."""
        status, reason = failure
        self._drop_worker()
        outcomes = list(outcomes)
        while len(outcomes) < repeats:
            out = SolveOutcome.failure(status, reason, solve_s=elapsed, wall_s=elapsed)
            out.harness_s = elapsed  # the parent's clock: the worker never answered
            out.info["persistent_state_lost"] = True
            outcomes.append(out)
        self._note_restart(outcomes)
        return outcomes

    def _note_restart(self, outcomes: list[SolveOutcome]) -> None:
        """Note on the first outcome after a worker restart that the solver's state was lost."""
        if self._pending_restart_note and outcomes:
            outcomes[0].info["worker_restarted"] = True
            outcomes[0].info["note"] = (
                "fresh worker after a timeout/crash: persistent solver state was lost"
            )
            self._pending_restart_note = False

    def solve(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome:
        """One solve (``solve_many`` with one repeat)."""
        return self.solve_many(qp, previous, previous_qp, 1)[0]

    def _request(self, msg: tuple) -> str | None:
        """Send a commit/reset and wait for its ack; a dead worker is dropped."""
        worker = self._worker
        if worker is None or not worker.alive():
            return "no live worker"
        try:
            while self._unacked:  # the acknowledgements of earlier commits come first
                if not worker.conn.poll(self.time_limit + self.margin_s):
                    self._drop_worker()
                    return "worker did not acknowledge; killed"
                if worker.conn.recv()[0] == "ack":
                    self._unacked -= 1
            worker.conn.send(msg)
            if not worker.conn.poll(self.time_limit + self.margin_s):
                self._drop_worker()
                return "worker did not acknowledge; killed"
            reply = worker.conn.recv()
        except (EOFError, OSError, ValueError, BrokenPipeError) as exc:
            self._drop_worker()
            return f"worker died: {exc}"
        return reply[1]

    def commit(self, qp: WindowQP, outcome: SolveOutcome) -> None:
        """Forward the committed outcome to the worker's adapter, without waiting for it.

        The worker handles messages in order, so the next solve finds the
        commit done; its acknowledgement is read with the next solve's
        outcomes (or before the next reset).  Not waiting saves a pipe round
        trip per window: 2.7 ms measured here (two wake-ups of a sleeping
        process), a fifth of a timed round.  A worker that died on the commit
        is found by the next solve (``status="crash"``), as before.
        """
        worker = self._worker
        if worker is None or not worker.alive():
            return  # the next solve starts a fresh worker (state lost, noted there)
        try:
            worker.conn.send(("commit", worker.encode(qp), outcome))
            self._unacked += 1
        except (OSError, ValueError, BrokenPipeError):
            self._drop_worker()

    def reset(self) -> None:
        """Start of a new sequence: reset the worker's adapter."""
        worker = self._worker
        if worker is None or not worker.alive():
            self._pending_restart_note = False
            return
        self._request(("reset",))
        self._pending_restart_note = False

    def close(self) -> None:
        """Stop the worker (idempotent)."""
        self._finalizer()

    def __enter__(self) -> IsolatedAdapter:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        return (
            f"IsolatedAdapter({self.factory_spec!r}, variant={self.variant!r}, "
            f"settings_profile={self.settings_profile!r}, time_limit={self.time_limit:g})"
        )
