"""The benchmark runner: scenario windows x backends -> one row per solve.

Replay mode (default): the reference rollout's windows (quadprog, exact) are
fed, identical and in window order, to every (backend, variant, settings)
combination, so warm and hot starts see a real MPC sequence.  The variants
and settings of one backend go through the windows together (window-major),
so their times are taken side by side; backends one after another.  Each window is
solved ``repeat`` times with the same starting state (adapters are repeatable,
see :mod:`walkqp.backends`); the rows keep the median and the minimum.  A
repeat budget (10 ms of solve time per window by default) stops repeating a
slow backend early: a 1 ms solve gets its 5 repeats, a 20 ms solve one (the
row says how many repeats it got).  A solve slower than the time limit is a
failure even when it found the solution (qpbenchmark's runtime rule).

Closed-loop mode: each combination drives its own rollout (its solution is
applied, the state it produces is the next window's state, pushes happen as
the scenario says); rows are as in replay, with the objective error measured
against an exact solve of that same window, plus one rollout summary per
combination (see :func:`closed_loop`).

Timing discipline: BLAS/OpenMP pinned to one thread (threadpoolctl and the
``*_NUM_THREADS`` variables inherited by worker processes), the garbage
collector off around each solve, ``perf_counter_ns`` around the solver call
only (inside the adapter).  Backends other than the home-grown one run in a
worker process (:mod:`walkqp.isolation`) so that one that hangs or crashes
costs one failed row, not the run.

The first replayed window is preceded by an untimed, unrecorded solve of the
window before it (for window 0, the last settling window), so warm and hot
starts of the first window have a previous window as every later one does.

Output (atomic, incremental): rows are appended to
``<out>/<scenario>/windows.partial.csv`` as they come (an interrupted run
loses at most the window in flight); at the end the full table
``windows.csv`` and ``summary.csv`` are written atomically and the journal is
removed.  ``resume=True`` skips the rows the journal already has; a warm or
hot chain interrupted mid-sequence restarts cold at the first missing window
(and the row says so).
"""

from __future__ import annotations

import csv
import gc
import json
import math
import os
import platform
import subprocess
import sys
import threading
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from walkqp import backends
from walkqp.closedloop import Rollout, StepResult, quadprog_solver, rollout
from walkqp.export import footsteps_table, windows_table
from walkqp.files import write_csv, write_text
from walkqp.metrics import evaluate
from walkqp.qp import WindowQP
from walkqp.scenario import Scenario, to_toml
from walkqp.solversets import SolverSet

COLUMNS = [
    "scenario",
    "window",
    "backend",
    "variant",
    "settings",
    "status",
    "found",
    "success",
    "time_median_s",
    "time_min_s",
    "wall_s",
    "build_s",
    "iterations",
    "active_set_changes",
    "n_active",
    "objective",
    "objective_error",
    "primal_residual",
    "dual_residual",
    "duality_gap",
    "zmp_violation_m",
    "mode",
    "repeats",
    "reason",
]
SUMMARY_COLUMNS = [
    "backend",
    "variant",
    "settings",
    "n_windows",
    "success_rate",
    "time_median_s",
    "time_p95_s",
    "time_max_s",
    "time_shgeom_s",
    "iterations_mean",
    "iterations_max",
    "objective_error_max",
]
#: Shift of the shifted geometric mean of solve times, in seconds.  qpbenchmark
#: uses 10 s for problems that take seconds; here solves take 10 us to 10 ms, and
#: a 10 s shift would turn the mean into an arithmetic one.  10 us is the order of
#: the fastest solves: ratios above it count geometrically, noise below it does not.
SHGEOM_SHIFT_S = 1e-5
THREAD_VARS = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
)


@dataclass(frozen=True)
class Combination:
    """One (backend, variant, settings profile) to run, with extra settings."""

    backend: str
    variant: str
    settings: str
    extra: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)

    @property
    def key(self) -> tuple[str, str, str]:
        return (self.backend, self.variant, self.settings)


@dataclass
class RunConfig:
    """What a run does besides the scenario and solver set."""

    settings: Sequence[str] = ("high_accuracy", "default")
    repeat: int = 5
    repeat_budget_s: float = 0.01
    windows: Sequence[int] | None = None
    mode: str = "replay"
    time_limit: float = 1.0
    resume: bool = False
    progress: bool = True
    isolate: bool = True
    jobs: int = 1


def expand(solver_set: SolverSet, settings: Iterable[str]) -> tuple[list[Combination], list[str]]:
    """The combinations a solver set asks for, and a note per skipped one.

    ``backend = "*"`` means every installed qpsolvers backend; a variant the
    backend does not have is skipped silently for ``*`` and with a note
    otherwise; a backend that is not installed is skipped with a note.
    """
    available = set(backends.available())
    _, skipped = backends.list_backends()
    why = {(b, v): r for b, v, r in skipped}
    combos: list[Combination] = []
    notes: list[str] = []
    seen: set[tuple[str, str, str]] = set()
    for entry in solver_set.entries:
        if entry.callable:
            names = [entry.callable]
        elif entry.backend == "*":
            names = [b for b in backends.QPSOLVERS_BACKENDS]
        else:
            names = [backends._ALIASES.get(entry.backend, entry.backend)]
            known = {b for b, _ in backends._REGISTRY}
            if names[0] not in known:
                raise KeyError(
                    f"{solver_set.source}: unknown backend {entry.backend!r}; valid backends: {', '.join(sorted(known))}"
                )
        for name in names:
            for v in entry.variants:
                if entry.callable:
                    pairs_ok = True
                else:
                    if (name, v) not in backends._REGISTRY:
                        if entry.backend != "*":
                            raise ValueError(
                                f"{solver_set.source}: backend {name!r} has no variant {v!r}; valid variants: {', '.join(backends.variants(name))}"
                            )
                        continue
                    pairs_ok = (name, v) in available
                if not pairs_ok:
                    notes.append(f"skipped {name} ({v}): {why.get((name, v), 'not installed')}")
                    continue
                for s in settings:
                    c = Combination(
                        name if not entry.callable else entry.backend,
                        v,
                        s,
                        {
                            **entry.settings,
                            **({"callable": entry.callable} if entry.callable else {}),
                        },
                    )
                    if c.key not in seen:
                        seen.add(c.key)
                        combos.append(c)
    return combos, list(dict.fromkeys(notes))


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


def open_adapter(combo: Combination, cfg: RunConfig) -> Any:
    """In-process for the home-grown solver (when running one job), else in a worker process."""
    if cfg.jobs <= 1 and (not cfg.isolate or combo.backend == "walkqp"):
        return _InProcess(combo, cfg.time_limit)
    return _Isolated(combo, cfg.time_limit)


class _Isolated:
    """Runs an adapter in a worker process (:class:`walkqp.isolation.IsolatedAdapter`).

    The window is sent once; the worker stops repeating when the solve
    times exceed the repeat budget or a solve fails.
    """

    def __init__(self, combo: Combination, time_limit: float) -> None:
        from walkqp.isolation import IsolatedAdapter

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


# ------------------------------------------------------------------ rows


def _median(values: list[float]) -> float:
    vals = [v for v in values if math.isfinite(v)]
    return float(np.median(vals)) if vals else math.nan


def make_row(
    sc_name: str,
    qp: WindowQP,
    combo: Combination,
    outs: list[Any],
    ref_x: np.ndarray | None,
    mode: str,
    note: str = "",
    time_limit: float = math.inf,
) -> dict[str, Any]:
    """One table row from the repeated outcomes of a window (the last is kept).

    A solve whose median time exceeds ``time_limit`` is not a success
    (qpbenchmark's runtime rule), even if the backend found the solution: its
    status becomes ``time_limit`` and the reason says how long it took.
    """
    out = outs[-1]
    m = evaluate(qp, out, ref_x, settings_profile=combo.settings) if out.x is not None else None
    reason = "; ".join(r for r in (out.reason, note) if r)
    times = [o.solve_s for o in outs]
    status, success = out.status, bool(m.success) if m is not None else False
    t_med = _median(times)
    if out.found and math.isfinite(t_med) and t_med > time_limit:
        reason = "; ".join(
            r
            for r in (
                f"solved in {t_med:.3g} s, over the {time_limit:g} s time limit ({status})",
                reason,
            )
            if r
        )
        status, success = "time_limit", False
    return {
        "scenario": sc_name,
        "window": qp.index,
        "backend": combo.backend,
        "variant": combo.variant,
        "settings": combo.settings,
        "status": status,
        "found": bool(out.found and out.x is not None),
        "success": success,
        "time_median_s": t_med,
        "time_min_s": float(np.nanmin(times)) if any(math.isfinite(t) for t in times) else math.nan,
        "wall_s": _median([o.wall_s for o in outs]),
        "build_s": _median([o.build_s for o in outs if o.build_s is not None])
        if any(o.build_s is not None for o in outs)
        else math.nan,
        "iterations": out.iterations if out.iterations is not None else math.nan,
        "active_set_changes": out.active_set_changes
        if out.active_set_changes is not None
        else math.nan,
        "n_active": out.n_active if out.n_active is not None else math.nan,
        "objective": m.objective if m else math.nan,
        "objective_error": m.objective_error if m else math.nan,
        "primal_residual": m.primal_residual if m else math.nan,
        "dual_residual": m.dual_residual if m else math.nan,
        "duality_gap": m.duality_gap if m else math.nan,
        "zmp_violation_m": m.zmp_violation_m if m else math.nan,
        "mode": mode,
        "repeats": len(outs),
        "reason": reason,
    }


class Journal:
    """Append-only CSV of finished rows (the crash-safe part of a run)."""

    def __init__(self, path: Path, resume: bool) -> None:
        self.path = path
        self.done: set[tuple[str, str, str, int]] = set()
        self.rows: list[dict[str, Any]] = []
        if resume and path.exists() and path.stat().st_size > 0:
            try:
                old = pd.read_csv(path)
            except Exception:  # noqa: BLE001 - a torn last line: keep what parses
                old = pd.read_csv(path, on_bad_lines="skip", engine="python")
            old = old.dropna(subset=["window"])
            self.rows = old.to_dict("records")
            self.done = {
                (r["backend"], r["variant"], r["settings"], int(r["window"])) for r in self.rows
            }
        elif path.exists():
            path.unlink()
        path.parent.mkdir(parents=True, exist_ok=True)
        new = not path.exists() or path.stat().st_size == 0
        self._fh = open(path, "a", newline="")  # noqa: SIM115 - kept open for the run
        self._writer = csv.writer(self._fh)
        if new:
            self._writer.writerow(COLUMNS)
            self._fh.flush()

    def add(self, row: dict[str, Any]) -> None:
        self._writer.writerow(
            ["" if isinstance(v, float) and math.isnan(v) else v for v in (row[c] for c in COLUMNS)]
        )
        self._fh.flush()
        self.rows.append(row)

    def close(self) -> None:
        self._fh.close()


def summarize(df: pd.DataFrame, time_limit: float = 1.0) -> pd.DataFrame:
    """Per (backend, variant, settings): success, time statistics, iterations.

    Times are the per-window medians over repeats.  ``time_shgeom_s`` is the
    shifted geometric mean ``exp(mean(log(t + s))) - s`` with s =
    :data:`SHGEOM_SHIFT_S`, a failed window counting as ``time_limit`` (as
    qpbenchmark counts failures at its time limit).  Median, p95 and max are
    over the successful windows.
    """
    rows = []
    if df.empty:
        return pd.DataFrame(columns=SUMMARY_COLUMNS)
    for (b, v, s), g in df.groupby(["backend", "variant", "settings"], sort=False):
        ok = g[g["success"].astype(bool)]
        t_ok = ok["time_median_s"].astype(float)
        t_all = np.where(g["success"].astype(bool), g["time_median_s"].astype(float), time_limit)
        t_all = np.where(np.isfinite(t_all), t_all, time_limit)
        it = pd.to_numeric(g["iterations"], errors="coerce")
        err = pd.to_numeric(g["objective_error"], errors="coerce")
        rows.append(
            {
                "backend": b,
                "variant": v,
                "settings": s,
                "n_windows": len(g),
                "success_rate": float(g["success"].astype(bool).mean()),
                "time_median_s": float(t_ok.median()) if len(t_ok) else math.nan,
                "time_p95_s": float(t_ok.quantile(0.95)) if len(t_ok) else math.nan,
                "time_max_s": float(t_ok.max()) if len(t_ok) else math.nan,
                "time_shgeom_s": float(
                    np.exp(np.mean(np.log(t_all + SHGEOM_SHIFT_S))) - SHGEOM_SHIFT_S
                ),
                "iterations_mean": float(it.mean()) if it.notna().any() else math.nan,
                "iterations_max": float(it.max()) if it.notna().any() else math.nan,
                "objective_error_max": float(err.max()) if err.notna().any() else math.nan,
            }
        )
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS)


# ------------------------------------------------------------------ environment


def _git_commit() -> str:
    try:
        root = Path(__file__).resolve().parent.parent
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
        )
        if out.returncode == 0:
            return out.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return "unknown"


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def environment(cfg: RunConfig, solver_set: SolverSet) -> dict[str, Any]:
    """The machine and software a run used (``results/environment.json``)."""
    from importlib import metadata

    from threadpoolctl import threadpool_info

    pkgs = [
        "numpy",
        "scipy",
        "qpsolvers",
        "quadprog",
        "daqp",
        "osqp",
        "proxsuite",
        "clarabel",
        "piqp",
        "highspy",
        "cvxopt",
        "ecos",
        "scs",
        "qpalm",
        "pyqpmad",
        "gurobipy",
        "kvxopt",
        "qtqp",
        "sip-qp-python",
        "cmeel-qpoases",
        "walkqp-qpoases",
        "walkqp",
    ]
    versions = {}
    for p in pkgs:
        try:
            versions[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            continue
    blas = [
        f"{i.get('internal_api')} {i.get('version')} ({i.get('threading_layer', '')}, {i.get('num_threads')} threads)"
        for i in threadpool_info()
        if i.get("user_api") == "blas"
    ]
    return {
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "commit": _git_commit(),
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "blas": "; ".join(blas) or "unknown",
        "solvers": versions,
        "backends": _backend_rows(),
        "settings": list(cfg.settings),
        "repeat": cfg.repeat,
        "repeat_budget_s": cfg.repeat_budget_s,
        "mode": cfg.mode,
        "time_limit": cfg.time_limit,
        "jobs": cfg.jobs,
        "solver_set": solver_set.name,
        "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE", ""),
        "machine_note": "Shared 2-core machine: absolute times vary between runs; compare backends only as ratios within one run.",
    }


def _backend_rows() -> list[dict[str, str]]:
    """The backend table (version, variants, budgets, license) at run time."""
    from walkqp.backend_info import backend_table

    try:
        return backend_table()
    except Exception:  # noqa: BLE001 - the environment record must not fail a run
        return []


def pin_threads() -> Any:
    """One BLAS/OpenMP thread here and in the workers started after this call."""
    from threadpoolctl import threadpool_limits

    for var in THREAD_VARS:
        os.environ[var] = "1"
    return threadpool_limits(limits=1)


# ------------------------------------------------------------------ running


ProgressFactory = Callable[[int, str], Any]


def _progress(total: int, desc: str, enabled: bool) -> Any:
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, file=sys.stderr, leave=False, dynamic_ncols=True)


def reference_rollout(sc: Scenario) -> Rollout:
    """The exact reference rollout (quadprog) every replay is fed from."""
    return rollout(sc, quadprog_solver)


def write_reference(ro: Rollout, folder: Path) -> None:
    """The reference rollout's window table, trajectory, footsteps and scenario."""
    write_csv(folder / "reference.csv", windows_table(ro))
    write_csv(folder / "trajectory.csv", pd.DataFrame(ro.trajectory))
    write_csv(folder / "footsteps.csv", footsteps_table(ro))
    write_text(folder / "scenario.toml", to_toml(ro.scenario))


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
    variants and settings profiles) the order is window-major: every member
    solves window i (its repeats back to back) before any solves window
    i + 1, each with its own warm/hot chain, so the times of a backend's
    variants are taken side by side: on a shared machine whose speed drifts
    over seconds, guess / oracle / floor or hot / cold are paired per window.
    Groups run one after another, or ``cfg.jobs`` at a time, each member in
    its own worker process (the home-grown solver too when ``jobs`` > 1, so
    every entry is timed under the same conditions).  Between two windows a
    worker waits only for its few siblings; a backend with a large workspace
    still starts each window with colder caches than it would running alone.
    Rows are journaled as they come.
    """
    records = [w for w in ro.windows if w.x is not None]
    if cfg.windows is not None:
        wanted = set(cfg.windows)
        records = [w for w in records if w.qp.index in wanted]
    bar = _progress(len(records) * len(combos), sc.name, cfg.progress)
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

    groups: dict[str, list[Combination]] = {}
    for c in combos:
        groups.setdefault(c.backend, []).append(c)
    before = _window_before(ro, records[0].qp.index) if records else None

    def run(group: list[Combination]) -> None:
        chains: list[_Chain] = []
        try:
            for combo in group:
                chains.append(_Chain(ro, combo, cfg, sc.name, journal.done, add, skip))
            for ch in chains:
                ch.prime(before)
            for w in records:
                for ch in chains:
                    ch.step(w)
        finally:
            for ch in chains:
                ch.close()

    try:
        if cfg.jobs <= 1:
            for group in groups.values():
                run(group)
        else:
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(max_workers=cfg.jobs) as pool:
                for f in [pool.submit(run, g) for g in groups.values()]:
                    f.result()
    finally:
        if bar is not None:
            bar.close()


class _Chain:
    """One combination's pass through the replayed windows, one window per call."""

    def __init__(
        self,
        ro: Rollout,
        combo: Combination,
        cfg: RunConfig,
        sc_name: str,
        done: set[tuple[str, str, str, int]],
        add: Callable[[dict[str, Any]], None],
        skip: Callable[[], None],
    ) -> None:
        self.combo, self.cfg, self.sc_name = combo, cfg, sc_name
        self.done, self.add, self.skip = done, add, skip
        self.runner = open_adapter(combo, cfg)
        self.runner.reset()
        self.prev: Any = None
        self.prev_qp: WindowQP | None = None
        self.chain_broken = False

    def prime(self, before: Any) -> None:
        """An untimed, unrecorded solve of the window before the first one.

        Warm and hot starts of the first window then have a previous window,
        like every other.
        """
        if before is None:
            return
        first = self.runner.solve_many(before.qp, None, None, 1, 0.0)[-1]
        self.runner.commit(before.qp, first)
        self.prev, self.prev_qp = (first, before.qp) if first.found else (None, None)

    def step(self, w: Any) -> None:
        """Solve window ``w`` (``repeat`` times) and record its row."""
        combo, cfg = self.combo, self.cfg
        if (combo.backend, combo.variant, combo.settings, w.qp.index) in self.done:
            self.chain_broken = True
            self.prev = self.prev_qp = None
            self.skip()
            return
        note = (
            "resumed: warm/hot chain restarted here"
            if self.chain_broken and combo.variant != "cold"
            else ""
        )
        self.chain_broken = False
        if self.prev_qp is not None and self.prev_qp.index != w.qp.index - 1:
            self.prev = self.prev_qp = None  # a subset with a gap: no previous window
        outs = self.runner.solve_many(
            w.qp, self.prev, self.prev_qp, cfg.repeat, cfg.repeat_budget_s
        )
        out = outs[-1]
        self.runner.commit(w.qp, out)
        self.add(make_row(self.sc_name, w.qp, combo, outs, w.x, "replay", note, cfg.time_limit))
        self.prev, self.prev_qp = (out, w.qp) if out.found else (None, None)

    def close(self) -> None:
        self.runner.close()


@dataclass
class RolloutSummary:
    """One closed-loop rollout of one combination."""

    backend: str
    variant: str
    settings: str
    status: str
    windows_completed: int
    first_failure: float
    failure_reason: str
    max_zmp_violation_m: float
    max_com_deviation_m: float


def closed_loop(
    sc: Scenario, ro_ref: Rollout, combos: Sequence[Combination], cfg: RunConfig, journal: Journal
) -> list[RolloutSummary]:
    """Each combination drives its own rollout (``--mode closed-loop``).

    The violation is measured on the applied trajectory: the largest distance
    of the ZMP outside the support polygon at every control period, and on
    each window's predicted samples (the rows' zmp_violation_m).  The CoM
    deviation is against the reference rollout at the same times.
    """
    summaries = []
    ref_com = np.column_stack([ro_ref.trajectory["com_x"], ro_ref.trajectory["com_y"]])
    bar = _progress(sc.run.windows * len(combos), f"{sc.name} (closed loop)", cfg.progress)
    for combo in combos:
        runner = open_adapter(combo, cfg)
        state = {"prev": None, "prev_qp": None}

        def solve(
            qp: WindowQP, _combo: Combination = combo, _runner: Any = runner, _state: dict = state
        ) -> StepResult:
            outs = _runner.solve_many(
                qp, _state["prev"], _state["prev_qp"], cfg.repeat, cfg.repeat_budget_s
            )
            out = outs[-1]
            _runner.commit(qp, out)
            _state["prev"], _state["prev_qp"] = (out, qp) if out.found else (None, None)
            if qp.index >= 0:
                ref = quadprog_solver(qp)
                journal.add(
                    make_row(sc.name, qp, _combo, outs, ref.x, "closed-loop", "", cfg.time_limit)
                )
                if bar is not None:
                    bar.update(1)
            if not out.found or out.x is None:
                return StepResult(
                    None, "failed" if out.status == "optimal" else out.status, None, out.reason
                )
            return StepResult(np.asarray(out.x, float), "optimal", out.working_set)

        try:
            runner.reset()
            ro = rollout(sc, solve, keep_qps=False)
        finally:
            runner.close()
        tr = ro.trajectory
        t = np.array(tr["t"])
        z = np.column_stack([tr["zmp_x"], tr["zmp_y"]])
        viol = 0.0
        for k in range(1, len(t)):
            poly = ro.timeline.phases[int(ro.timeline.phase_index(t[k]))].polygon
            viol = max(viol, float(poly.distance_outside(z[k])))
        com = np.column_stack([tr["com_x"], tr["com_y"]])
        n = min(len(com), len(ref_com))
        dev = float(np.max(np.linalg.norm(com[:n] - ref_com[:n], axis=1))) if n else math.nan
        first_fail = next(
            (
                w.qp.index if w.qp is not None else i
                for i, w in enumerate(ro.windows)
                if w.status != "optimal"
            ),
            math.nan,
        )
        summaries.append(
            RolloutSummary(
                combo.backend,
                combo.variant,
                combo.settings,
                ro.status,
                sum(w.status == "optimal" for w in ro.windows),
                first_fail,
                ro.message,
                viol,
                dev,
            )
        )
    if bar is not None:
        bar.close()
    return summaries


def run_scenario(
    sc: Scenario, solver_set: SolverSet, cfg: RunConfig, out: Path, notes: list[str] | None = None
) -> tuple[pd.DataFrame, pd.DataFrame, list[str]]:
    """Run one scenario; write its tables.  Returns (windows, summary, messages)."""
    combos, skip_notes = expand(solver_set, cfg.settings)
    messages = list(notes or []) + skip_notes
    folder = out / sc.name
    folder.mkdir(parents=True, exist_ok=True)
    ro = reference_rollout(sc)
    write_reference(ro, folder)
    if not ro.ok:
        messages.append(
            f"{sc.name}: the reference rollout ended early ({ro.status}): {ro.message}; the windows before it are benchmarked"
        )
    if sc.baseline.preview_control:
        from walkqp.baseline import preview_baseline, write_baseline

        b = sc.baseline
        res = preview_baseline(sc, ro, dt=b.dt, preview=b.preview, Qe=b.Qe, R=b.R)
        write_baseline(res, folder)
        pv, lm = res.row("preview"), res.row("lmpc")
        messages.append(
            f"info: {sc.name}: baseline: preview control's ZMP leaves the support by up to {pv.max_zmp_violation_m:.3g} m, "
            f"LMPC's by {lm.max_zmp_violation_m:.3g} m"
        )
    journal = Journal(folder / "windows.partial.csv", cfg.resume)
    try:
        if cfg.mode == "closed-loop":
            summaries = closed_loop(sc, ro, combos, cfg, journal)
            write_csv(folder / "rollouts.csv", pd.DataFrame([s.__dict__ for s in summaries]))
            for s in summaries:
                if s.status != "complete":
                    messages.append(
                        f"{sc.name}: {s.backend} ({s.variant}, {s.settings}) closed loop ended: {s.status} at window {s.first_failure}: {s.failure_reason}"
                    )
        else:
            replay(sc, ro, combos, cfg, journal)
    finally:
        journal.close()
    df = pd.DataFrame(journal.rows, columns=COLUMNS)
    df = df.sort_values(["backend", "variant", "settings", "window"], kind="stable").reset_index(
        drop=True
    )
    summary = summarize(df, cfg.time_limit)
    write_csv(folder / "windows.csv", df)
    write_csv(folder / "summary.csv", summary)
    journal.path.unlink(missing_ok=True)
    for (b, v, s), g in df.groupby(["backend", "variant", "settings"], sort=False):
        bad = g[~g["success"].astype(bool)]
        if len(bad):
            first = bad.iloc[0]
            messages.append(
                f"{sc.name}: {b} ({v}, {s}) failed on {len(bad)} of {len(g)} windows, first window {int(first['window'])}: {first['status']} {first['reason']}".rstrip()
            )
    return df, summary, messages


def write_environment(out: Path, cfg: RunConfig, solver_set: SolverSet) -> Path:
    return write_text(
        out / "environment.json", json.dumps(environment(cfg, solver_set), indent=2) + "\n"
    )
