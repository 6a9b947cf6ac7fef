"""Replay: the reference rollout's windows fed in order to every combination.

Replay mode (default): the reference rollout's windows (quadprog, exact) are
fed, identical and in window order, to every (backend, variant, settings)
combination, so warm and hot starts see a real MPC sequence.  The variants
and settings of one backend go through the windows together (piece by piece of
10 windows), so their times are taken side by side; backends one after another.  Each window is
solved ``repeat`` times with the same starting state (adapters are repeatable,
see :mod:`walkqp.backends`); the rows keep the median and the minimum.  A
repeat budget (``--repeat-budget``, 2 ms of solve time per window by default,
:mod:`walkqp.bench.defaults`) stops repeating a slow backend early: a 0.3 ms
solve gets its 5 repeats, a 1.2 ms solve 2, a 3 ms solve one (the row says how
many repeats it got).  A solve slower than the time limit is a
failure even when it found the solution (qpbenchmark's runtime rule).
With ``give_up_after = K`` (``--give-up-after``) a combination over the time
limit on each of its first K windows is not solved on the others: their rows
are recorded, failed, with status ``skipped`` and the reason (a controller
could not use that backend at this period; solving 300 windows to learn it
again costs minutes of a full run).

The first replayed window is preceded by an untimed, unrecorded solve of the
window before it (for window 0, the last settling window), so warm and hot
starts of the first window have a previous window as every later one does.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

from walkqp.backends.contract import SolveOutcome
from walkqp.bench.buildtime import build_path, time_builds
from walkqp.bench.journal import Journal
from walkqp.bench.plan import Combination, RunConfig
from walkqp.bench.progress import _progress
from walkqp.bench.rows import make_row
from walkqp.bench.solving import fresh_fork_server, open_adapter
from walkqp.mpc.closedloop import Rollout
from walkqp.mpc.qp import WindowQP
from walkqp.mpc.scenario import Scenario

#: windows a chain solves at once (:meth:`_Chain.run`): a worker is sent that many
#: windows in one message and solves them back to back, so a window costs no pipe
#: round trip (0.4-0.7 ms a window less beyond the solves, tests/chain_cost_probe.py,
#: more than a hot solve); a backend's variants are so side by side 10 windows at a time
#: (the 0.2 s of a walk they cover, well under the seconds over which the machine's
#: speed drifts), and the untimed pool parks for a timed round within one piece
RUN_WINDOWS = 10

#: statuses of a window that went over the time limit: by the harness's rule, or
#: stopped by the backend's own limit
OVER_TIME = frozenset({"time_limit", "timeout"})


def _window_before(ro: Rollout, index: int) -> Any:
    """The window before recorded window ``index`` (the last settling one for 0)."""
    w = (
        ro.prime
        if index == 0
        else (ro.windows[index - 1] if 0 < index <= len(ro.windows) else None)
    )
    return w if w is not None and w.x is not None and w.qp is not None else None


def replay(
    sc: Scenario, ro: Rollout, combos: Sequence[Combination], cfg: RunConfig, journal: Journal
) -> None:
    """Feed the reference windows to every combination (replay mode).

    Combinations are grouped by backend.  Within a group (a backend's
    variants and settings profiles) the order is piece-major: every member
    solves a piece of :data:`RUN_WINDOWS` consecutive windows (each window's
    repeats back to back, the piece in one message to its worker,
    :meth:`_Chain.run`) before any solves the next piece, each with its own
    warm/hot chain, so the times of a backend's variants are taken side by
    side: on a shared machine whose speed drifts over seconds, guess / oracle
    / floor or hot / cold are paired per 0.2 s of walk.

    The groups run in this order:

    * the *timed* backends (``cfg.timed``, the ones whose times reports
      compare as ratios), under the run's leading settings profile
      (``high_accuracy``; their other profiles are untimed groups), run
      ``cfg.rounds`` rounds, one group at a time, every member in a worker
      process pinned to a core of its own (``os.sched_setaffinity``) while
      this process keeps to another, in a new backend order each round (a
      permutation seeded by the round number).  Nothing else runs
      meanwhile: with ``--jobs 2`` two workers and this process shared two
      cores, and the same comparison moved 2x between a one-job and a
      two-job run.
    * Every round gets *fresh* worker processes and closes them when it
      ends, and the fork server they are forked from is a new process image
      where it can be (:func:`walkqp.bench.solving.fresh_fork_server`):
      round 0, the untimed pool and the last round each start a new one;
      the middle rounds, which run while the pool's workers are parked,
      fork from the pool's (a fork server is not stopped under live
      workers).  So with three rounds each round has its own image, with
      five the middle three share one.  Process-level state (memory layout,
      allocator, cache alignment) is so drawn anew between rounds, and the
      spread over rounds covers what differs between two runs, not only
      what differs between passes of the same processes.
    * The *untimed* groups run once (round 0), ``cfg.jobs`` at a time, each
      worker free to use every core the run was given, *between* the
      rounds: round 0 runs before them, the last round after them, and
      round k once k / (rounds - 1) of their rows are done
      (:func:`round_marks`), the pool parked meanwhile (:class:`_Gate`).
      The rounds are spread over the scenario's run, so the machine's slow
      drift shows up in the spread over rounds instead of biasing all of
      them alike, and no core idles at a batch boundary.

    Each row carries the window's build time (:mod:`walkqp.bench.buildtime`),
    timed in this process before the solves of its round (once for the
    untimed groups), so ``step_s`` = build + solve.  Rows are journaled as
    they come.
    """
    records = [w for w in ro.windows if w.x is not None]
    if cfg.windows is not None:
        wanted = set(cfg.windows)
        records = [w for w in records if w.qp.index in wanted]
    # the timed phase covers the timed backends under the run's leading settings profile
    # (high_accuracy, the one the targets compare); their other profiles run untimed
    lead = cfg.settings[0] if cfg.settings else None
    groups: dict[str, list[Combination]] = {}
    for c in combos:
        other = c.backend in set(cfg.timed) and c.settings != lead
        groups.setdefault(f"{c.backend} ({c.settings})" if other else c.backend, []).append(c)
    timed = [b for b in groups if b in set(cfg.timed)]
    untimed = [b for b in groups if b not in set(cfg.timed)]
    rounds = max(1, int(cfg.rounds)) if timed else 1
    total = len(records) * (
        rounds * sum(len(groups[b]) for b in timed) + sum(len(groups[b]) for b in untimed)
    )
    bar = _progress(total, sc.name, cfg.progress)
    lock = threading.Lock()

    def add(row: dict[str, Any]) -> None:
        with lock:
            journal.add(row)
            if bar is not None:
                bar.update(1)

    def skip() -> None:
        if bar is not None:
            with lock:
                bar.update(1)

    def forms_of(names: Sequence[str]) -> list[str]:
        return list(dict.fromkeys(c.formulation for b in names for c in groups[b]))

    before = _window_before(ro, records[0].qp.index) if records else None
    indices = [w.qp.index for w in records]
    getter = getattr(os, "sched_getaffinity", None)
    every_core = set(getter(0)) if getter else None

    def run(
        group: list[Combination],
        round_: int,
        build: dict[str, dict[int, float]],
        cpus: Any,
        gate: _Gate | None = None,
    ) -> None:
        # an untimed group passes the gate before each piece of work (opening its
        # workers, priming, each window), so a timed round finds the pool parked
        chains: list[_Chain] = []
        held = gate.hold if gate is not None else _ungated
        try:
            with held():
                for combo in group:
                    chains.append(
                        _Chain(
                            ro,
                            combo,
                            cfg,
                            sc.name,
                            journal.done,
                            add,
                            skip,
                            round_,
                            build,
                            cpus,
                            open_adapter(
                                combo, cfg, cpus, None if cpus else every_core, ro.builder
                            ),
                        )  # fmt: skip
                    )
                for ch in chains:
                    ch.prime(before)
            i = 0
            while i < len(records):
                with held() as piece:
                    # a piece of RUN_WINDOWS windows, cut at the gate's next mark, so a
                    # timed round runs where round_marks puts it
                    size = RUN_WINDOWS
                    left = gate.rows_to_mark() if gate is not None and chains else math.inf
                    if math.isfinite(left):
                        size = min(size, max(1, math.ceil(left / len(chains))))
                    batch = records[i : i + size]
                    for ch in chains:
                        ch.run(batch)
                    i += len(batch)
                    piece.rows = len(chains) * len(batch)
        finally:
            for ch in chains:
                ch.close()

    def timed_round(r: int) -> None:
        fresh_fork_server()  # a new process image, unless untimed workers are alive (parked)
        with _pinned_parent() as worker_cpus:
            build = time_builds(ro, indices, cfg.repeat, forms_of(timed))
            for b in round_order(timed, r):
                run(groups[b], r, build, worker_cpus)

    middle = (
        round_marks(rounds, len(records) * sum(len(groups[b]) for b in untimed)) if timed else []
    )
    try:
        if timed:
            timed_round(0)
        if untimed:
            from concurrent.futures import ThreadPoolExecutor

            build = time_builds(ro, indices, cfg.repeat, forms_of(untimed))
            fresh_fork_server()  # the pool's own image, which the middle rounds fork from
            gate = _Gate([rows for _, rows in middle])
            with ThreadPoolExecutor(max_workers=max(1, cfg.jobs)) as pool:
                futures = [pool.submit(run, groups[b], 0, build, None, gate) for b in untimed]
                try:
                    for r, _ in middle:
                        gate.wait_parked(futures)  # at its mark, or the pool has ended
                        try:
                            timed_round(r)
                        finally:
                            gate.reopen()
                finally:
                    gate.reopen(final=True)
                    for f in futures:
                        f.result()
        for r in range(1 + (len(middle) if untimed else 0), rounds):
            timed_round(r)
    finally:
        if bar is not None:
            bar.close()


class _Piece:
    """A piece of work inside :meth:`_Gate.hold`: the rows it made (counted on exit)."""

    def __init__(self, rows: int = 0) -> None:
        self.rows = rows


@contextlib.contextmanager
def _ungated(rows: int = 0) -> Iterator[_Piece]:
    """:meth:`_Gate.hold` for work no gate parks (a timed round's)."""
    yield _Piece(rows)


def round_marks(rounds: int, untimed_rows: int) -> list[tuple[int, int]]:
    """When the middle timed rounds run: ``(round, untimed rows done before it)``.

    Round 0 runs before the untimed pool starts and round ``rounds - 1`` after
    it ends; round k in between runs once ``k / (rounds - 1)`` of the untimed
    rows are done, so the rounds are spread evenly over the scenario's run.
    Empty for fewer than three rounds.
    """
    rounds = max(1, int(rounds))
    return [(k, math.ceil(k * untimed_rows / (rounds - 1))) for k in range(1, rounds - 1)]


class _Gate:
    """Parks the untimed pool while a timed round runs.

    Untimed work runs inside :meth:`hold`; once ``marks[0]`` untimed rows are
    done the gate closes itself, so no untimed work starts after the mark;
    :meth:`wait_parked` waits until the work in progress has ended (the
    pool's worker processes stay up, idle), and :meth:`reopen` lets the pool
    go on towards the next mark.  A timed round so never shares the machine
    with an untimed solve, a worker start or a priming solve.
    """

    def __init__(self, marks: Sequence[int]) -> None:
        self._cond = threading.Condition()
        self._marks = sorted(marks)
        self._open = not (self._marks and self._marks[0] <= 0)
        self._busy = 0
        self.done = 0

    @contextlib.contextmanager
    def hold(self, rows: int = 0) -> Iterator[_Piece]:
        """Wait until the gate is open, then run the work: ``rows`` (or what the
        yielded piece's ``rows`` is set to) count as done when it ends."""
        with self._cond:
            while not self._open:
                self._cond.wait()
            self._busy += 1
        piece = _Piece(rows)
        try:
            yield piece
        finally:
            with self._cond:
                self._busy -= 1
                self.done += piece.rows
                if self._marks and self.done >= self._marks[0]:
                    self._open = False
                self._cond.notify_all()

    def rows_to_mark(self) -> float:
        """Untimed rows still to be done before the next mark (inf when none is left)."""
        with self._cond:
            return self._marks[0] - self.done if self._marks else math.inf

    def wait_parked(self, futures: Sequence[Any]) -> bool:
        """Wait until the next mark closed the gate and nothing holds it; False if the pool ended first."""
        with self._cond:
            while self._open or self._busy:
                if self._open and all(f.done() for f in futures):
                    return False
                self._cond.wait(timeout=0.2)
            return True

    def reopen(self, final: bool = False) -> None:
        """Pass the current mark (all marks with ``final``) and let the pool go on."""
        with self._cond:
            if self._marks:
                self._marks.pop(0)
            if final:
                self._marks = []
            self._open = not (self._marks and self.done >= self._marks[0])
            self._cond.notify_all()


def round_order(backends: Sequence[str], round_: int) -> list[str]:
    """The order the timed backends run in round ``round_``: a permutation seeded by the round."""
    return [backends[i] for i in np.random.default_rng(round_).permutation(len(backends))]


@contextlib.contextmanager
def _pinned_parent() -> Iterator[set[int] | None]:
    """Keep this process on the first allowed core; yield the cores left for a timed worker.

    On a machine with one core (or without ``sched_setaffinity``) nothing is
    pinned and None is yielded.
    """
    getter = getattr(os, "sched_getaffinity", None)
    setter = getattr(os, "sched_setaffinity", None)
    cpus = sorted(getter(0)) if getter else []
    if setter is None or len(cpus) < 2:
        yield None
        return
    setter(0, {cpus[0]})
    try:
        yield {cpus[-1]}
    finally:
        setter(0, set(cpus))


class _Chain:
    """One combination's pass through the replayed windows, a piece of them per :meth:`run`."""

    def __init__(
        self,
        ro: Rollout,
        combo: Combination,
        cfg: RunConfig,
        sc_name: str,
        done: set[tuple[str, str, str, int, int, str]],
        add: Callable[[dict[str, Any]], None],
        skip: Callable[[], None],
        round_: int = 0,
        build: dict[str, dict[int, float]] | None = None,
        cpus: set[int] | None = None,
        runner: Any = None,
    ) -> None:
        self.combo, self.cfg, self.sc_name = combo, cfg, sc_name
        self.done, self.add, self.skip = done, add, skip
        self.round = round_
        path = build_path(combo.backend, combo.formulation, combo.variant)
        self.build = (build or {}).get(path, {})
        # a runner handed in (opened for this round) is reset here and closed with the chain
        self.runner = (
            runner if runner is not None else open_adapter(combo, cfg, cpus, None, ro.builder)
        )
        self.runner.reset()
        self.prev: Any = None
        self.prev_qp: WindowQP | None = None
        self.chain_broken = False
        #: windows solved so far, all of them over the time limit (None once one was not)
        self.over: int | None = 0

    def prime(self, before: Any) -> None:
        """An untimed, unrecorded solve of the window before the first one.

        Warm and hot starts of the first window then have a previous window,
        like every other.  It is the worker's first solve, allowed its start-up
        time (``first=True``): kernels compiled on first use compile here.
        """
        if before is None:
            return
        first = self.runner.solve_many(before.qp, None, None, 1, 0.0, first=True)[-1]
        self.runner.commit(before.qp, first)
        self.prev, self.prev_qp = (first, before.qp) if first.found else (None, None)

    def run(self, ws: Sequence[Any]) -> None:
        """Solve the windows ``ws`` (consecutive replayed windows) and record their rows.

        A window already in the journal (``--resume``) is skipped and breaks the
        chain; a combination given up on (``give_up_after``) gets a recorded,
        unsolved row.  The others are solved in *runs*
        (:meth:`walkqp.bench.solving._Isolated.solve_run`): consecutive windows
        with no window between them, handed to the runner at once, each
        solved from the one before it; a run never crosses the window where the
        give-up rule could stop the combination, so the rule acts on the same
        window as with one window at a time.  Rows are made as each window's
        outcomes arrive.
        """
        combo, cfg = self.combo, self.cfg
        k = cfg.give_up_after
        i = 0
        while i < len(ws):
            w = ws[i]
            if self._done(w):
                self.chain_broken = True
                self.prev = self.prev_qp = None
                self.skip()
                i += 1
                continue
            if k and self.over is not None and self.over >= k:
                # too slow for this controller on every window so far: recorded, not solved
                why = (
                    f"not solved: over the {cfg.time_limit:g} s time limit on each of its first "
                    f"{k} window{'s' if k > 1 else ''} (--give-up-after {k})"
                )
                self.add(self._row(w, [SolveOutcome.failure("skipped", why)], ""))
                i += 1
                continue
            longest = k - self.over if k and self.over is not None else len(ws)
            run = [w]
            while (
                i + len(run) < len(ws)
                and len(run) < longest
                and ws[i + len(run)].qp.index == run[-1].qp.index + 1
                and not self._done(ws[i + len(run)])
            ):
                run.append(ws[i + len(run)])
            note = (
                "resumed: warm/hot chain restarted here"
                if self.chain_broken and combo.variant != "cold"
                else ""
            )
            self.chain_broken = False
            if self.prev_qp is not None and self.prev_qp.index != w.qp.index - 1:
                self.prev = self.prev_qp = None  # a subset with a gap: no previous window
            solved = 0
            outcomes = self.runner.solve_run(
                [x.qp for x in run], self.prev, self.prev_qp, cfg.repeat, cfg.repeat_budget_s
            )
            for r, outs in zip(run, outcomes, strict=False):  # a failure may cut the run short
                out = outs[-1]
                row = self._row(r, outs, note if solved == 0 else "")
                self.add(row)
                solved += 1
                if self.over is not None:
                    self.over = self.over + 1 if row["status"] in OVER_TIME else None
                self.prev, self.prev_qp = (out, r.qp) if out.found else (None, None)
            # a run cut short (a timeout or crash ended it: the worker was dropped) goes
            # on from the next window, from a fresh worker
            i += max(1, solved)

    def _done(self, w: Any) -> bool:
        """Whether window ``w``'s row of this combination and round is in the journal already."""
        combo = self.combo
        key = (combo.backend, combo.variant, combo.settings, w.qp.index, self.round)
        return (*key, combo.formulation) in self.done

    def _row(self, w: Any, outs: list[Any], note: str) -> dict[str, Any]:
        """The table row of window ``w`` from its outcomes."""
        return make_row(
            self.sc_name, w.qp, self.combo, outs, w.x, "replay", note, self.cfg.time_limit,
            self.round, self.build.get(w.qp.index, math.nan),
        )  # fmt: skip

    def close(self) -> None:
        self.runner.close()
