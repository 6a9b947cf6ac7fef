"""Running a sweep on Dask: one task per (cell, backend group), one Parquet file per task.

Execution (:func:`run_sweep`): by default a ``distributed.LocalCluster`` with
one single-threaded worker *process* per core (``n_workers = N,
threads_per_worker = 1, processes = True``), so a task's timings are taken on
one thread as in ``walkqp-bench``; ``scheduler=ADDRESS`` connects to an
existing cluster (``dask scheduler`` / ``dask worker``, dask-jobqueue) instead.
Tasks go through ``Client.map(..., retries=R)`` and ``as_completed``: a task
that raises runs again (``R`` times), and a task whose worker process dies is
rescheduled elsewhere by the scheduler (up to ``distributed.scheduler.
allowed-failures`` times).

Results: the client writes each finished task's rows to
``OUT/sweep/NAME/tasks/<task_id>.parquet`` atomically (a temporary file
beside it, then ``os.replace``; pyarrow ignores the dot-prefixed temporary), so
the folder is always a valid Parquet dataset that ``pandas.read_parquet`` and
``pyarrow.dataset`` read as one table.  ``task_id`` is a stable hash of the
task (:func:`walkqp.studies.sweep.make_tasks`); ``resume=True`` skips tasks whose file
exists, so an interrupted sweep (Ctrl-C, killed scheduler, lost machine)
continues without duplicating or losing a cell.  Without ``resume`` the task
files of an earlier run in that folder are removed first.

Rows: one per (cell, backend, variant, settings, budget), see
:data:`ROW_COLUMNS`; the cell's axis values are columns named by their keys.
Each row records the worker's host and environment (``host``, ``cpu``,
``env_id``...): times compare only between rows with the same ``env_id``.

Exit status (:func:`main`): 0 every task finished and no backend failed; 1
every task that could run finished but some task failed after its retries
(its cell is missing: run again with ``--resume``) or a backend failed (closed
loop: a rollout ended with ``solver_error``; replay: a window was not solved).
A rollout that ends with ``fall`` or ``infeasible`` after a push is *data* (the
push was not recovered), not a failure.  2: bad input, nothing started.
"""

from __future__ import annotations

import json
import math
import os
import platform
import socket
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from walkqp.bench.files import write_parquet, write_text
from walkqp.studies.sweep import (
    ROW_COLUMNS,
    Budget,
    SweepError,
    SweepSpec,
    Task,
    load_sweep,
    make_tasks,
    parse_budget,
)

EXIT_OK, EXIT_FAILURES, EXIT_BAD_INPUT = 0, 1, 2
DEFAULT_RETRIES = 2


class BudgetNotSupported(SweepError):
    """A budget other than ``none`` before the real-time budgets exist."""


# ------------------------------------------------------------------ budgets: the one forwarding point


def check_budget(budget: Budget, source: str = "<sweep>", mode: str = "closed-loop") -> None:
    """Refuse a budget the sweep cannot apply (before anything starts).

    Budgets are the closed loop's (:mod:`walkqp.backends.budget`): a replay
    sweep takes only ``none``.

    Raises
    ------
    BudgetNotSupported
        For ``iterations:K`` and ``time:S`` in a replay sweep.
    """
    if budget.kind != "none" and mode != "closed-loop":
        raise BudgetNotSupported(
            source,
            "budgets",
            f"{budget.text!r}: budgets apply to closed-loop sweeps (mode = 'closed-loop'); "
            "a replay sweep takes only 'none'",
        )


def run_rollouts(
    sc: Any, ro_ref: Any, combos: Sequence[Any], cfg: Any, journal: Any, budget: Budget
) -> list[Any] | None:
    """The one call that runs a scenario for a backend group under ``budget``.

    Closed loop (:func:`walkqp.bench.rollouts.closed_loop`) with the budget as
    the run's only one (``cfg.budgets``: each adapter gets it through its
    native option, and the controller applies the solution, the iterate or
    the fallback when it ends; ``none`` keeps the same rule with no limit)
    returns the rollout summaries; replay (:func:`walkqp.bench.replay.replay`)
    returns None.  Rows go to ``journal``.
    """
    import dataclasses

    from walkqp.backends.budget import parse_budgets
    from walkqp.bench.replay import replay
    from walkqp.bench.rollouts import closed_loop

    check_budget(budget, mode=cfg.mode)
    if cfg.mode == "closed-loop":
        cfg = dataclasses.replace(cfg, budgets=tuple(parse_budgets(budget.text)))
        return closed_loop(sc, ro_ref, combos, cfg, journal)
    replay(sc, ro_ref, combos, cfg, journal)
    return None


# ------------------------------------------------------------------ the worker side


def worker_environment() -> dict[str, Any]:
    """Host, process and software of the process running a task, and their hash ``env_id``."""
    from importlib import metadata

    from threadpoolctl import threadpool_info

    from walkqp.bench.environment import _cpu_model
    from walkqp.studies.sweep import task_hash

    blas = "; ".join(
        f"{i.get('internal_api')} {i.get('version')}"
        for i in threadpool_info()
        if i.get("user_api") == "blas"
    )
    env = {
        "host": socket.gethostname(),
        "cpu": _cpu_model(),
        "cores": int(os.cpu_count() or 0),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "blas": blas or "unknown",
    }
    versions = {}
    for p in ("scipy", "quadprog", "daqp", "osqp", "proxsuite", "qpsolvers", "walkqp"):
        try:
            versions[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            continue
    env["env_id"] = task_hash({**env, "versions": versions})[:12]
    env["worker_pid"] = os.getpid()
    return env


def _rate(mask: pd.Series, valid: pd.Series) -> float:
    return float(mask[valid].mean()) if valid.any() else math.nan


def _combo_stats(g: pd.DataFrame) -> dict[str, Any]:
    """Per-combination statistics of its window rows.

    ``guess_hit_rate``: share of windows solved with no active-set change (the
    starting working set was the optimal one; for ``walkqp/guess`` the
    paper's guess was right).  ``changes_equal_active_rate``: share of windows
    where the number of active-set changes equals the number of active
    constraints m^a (Fig. 4 states this for the start without guess).
    """
    if not len(g):
        nan = math.nan
        return dict.fromkeys(
            (
                "success_rate",
                "time_median_s",
                "time_p95_s",
                "iterations_mean",
                "n_active_mean",
                "n_active_max",
                "active_set_changes_mean",
                "guess_hit_rate",
                "changes_equal_active_rate",
            ),
            nan,
        ) | {"n_windows": 0}
    ok = g["success"].astype(bool)
    t = pd.to_numeric(g.loc[ok, "time_median_s"], errors="coerce").dropna()
    ch = pd.to_numeric(g["active_set_changes"], errors="coerce")
    na = pd.to_numeric(g["n_active"], errors="coerce")
    it = pd.to_numeric(g["iterations"], errors="coerce")
    valid = ok & ch.notna()
    return {
        "n_windows": int(len(g)),
        "success_rate": float(ok.mean()),
        "time_median_s": float(t.median()) if len(t) else math.nan,
        "time_p95_s": float(np.percentile(t, 95)) if len(t) else math.nan,
        "iterations_mean": float(it[ok].mean()) if it[ok].notna().any() else math.nan,
        "n_active_mean": float(na[ok].mean()) if na[ok].notna().any() else math.nan,
        "n_active_max": float(na[ok].max()) if na[ok].notna().any() else math.nan,
        "active_set_changes_mean": float(ch[valid].mean()) if valid.any() else math.nan,
        "guess_hit_rate": _rate(ch == 0, valid),
        "changes_equal_active_rate": _rate(ch == na, valid & na.notna()),
    }


def run_task(task: Task) -> pd.DataFrame:
    """Run one (cell, backend group) and return its rows (:data:`ROW_COLUMNS`).

    The exact reference rollout (quadprog) of the cell's scenario is computed,
    then :func:`run_rollouts` runs the group's combinations in closed loop (each
    drives its own rollout) or replays the reference windows to them, with
    the runner's timing discipline (BLAS on one thread, GC off around solves,
    backends other than ``walkqp`` in a worker process with the time limit).
    ``recovered`` is True when the rollout ran all its windows (closed loop:
    the combination's own; replay: the reference's).
    """
    from walkqp.bench.environment import pin_threads
    from walkqp.bench.journal import Journal
    from walkqp.bench.plan import Combination, RunConfig
    from walkqp.bench.rows import COLUMNS
    from walkqp.bench.runner import reference_rollout

    t0 = time.perf_counter()
    pins = pin_threads()
    try:
        combos = []
        for b, v, s, extra in task.combos:
            extra = dict(extra)
            form = str(extra.pop("formulation", "condensed"))  # sweep._task_extra
            combos.append(Combination(b, v, s, extra, formulation=form))
        cfg = RunConfig(
            settings=tuple(dict.fromkeys(c.settings for c in combos)),
            repeat=task.repeat,
            mode=task.mode,
            time_limit=task.time_limit,
            progress=False,
            jobs=1,
        )
        sc = task.scenario
        ro_ref = reference_rollout(sc)
        with tempfile.TemporaryDirectory(prefix="walkqp-sweep-") as tmp:
            journal = Journal(Path(tmp) / "rows.csv", resume=False)
            try:
                summaries = run_rollouts(
                    sc, ro_ref, combos, cfg, journal, parse_budget(task.budget)
                )
            finally:
                journal.close()
            rows = pd.DataFrame(journal.rows, columns=COLUMNS)
    finally:
        pins.unregister() if hasattr(pins, "unregister") else None
    env = worker_environment()
    first_qp = next((w.qp for w in ro_ref.windows if w.qp is not None), None)
    by_key = {
        (s.backend, s.variant, s.settings, getattr(s, "formulation", "condensed")): s
        for s in summaries or []
    }
    out = []
    for c in combos:
        sel = (
            (rows["backend"] == c.backend)
            & (rows["variant"] == c.variant)
            & (rows["settings"] == c.settings)
        )
        if "formulation" in rows:
            sel &= rows["formulation"] == c.formulation
        g = rows[sel]
        stats = _combo_stats(g)
        s = by_key.get(c.key)
        if s is not None:
            status, completed = s.status, int(s.windows_completed)
            first_fail, reason = float(s.first_failure), str(s.failure_reason)
            zmp, dev = float(s.max_zmp_violation_m), float(s.max_com_deviation_m)
            failed = status == "solver_error"
        else:
            status, completed = ro_ref.status, int(stats["n_windows"])
            ff = next(
                (w.qp.index for w in ro_ref.windows if w.status != "optimal" and w.qp is not None),
                math.nan,
            )
            first_fail, reason, zmp, dev = float(ff), str(ro_ref.message), math.nan, math.nan
            failed = bool(stats["n_windows"]) and stats["success_rate"] < 1.0
        row: dict[str, Any] = dict(task.values)
        row.update(
            budget=task.budget,
            backend=c.backend,
            variant=c.variant,
            settings=c.settings,
            mode=task.mode,
            status=status,
            recovered=status == "complete",
            backend_failed=bool(failed),
            windows_completed=completed,
            first_failure=first_fail,
            failure_reason=reason,
            max_zmp_violation_m=zmp,
            max_com_deviation_m=dev,
            reference_status=ro_ref.status,
            **stats,
            N=int(first_qp.layout.n_samples) if first_qp is not None else -1,
            n_vars=int(first_qp.n_vars) if first_qp is not None else -1,
            sweep=task.sweep,
            cell=int(task.cell_index),
            task_id=task.task_id,
            **env,
            task_wall_s=time.perf_counter() - t0,
            formulation=c.formulation,
        )
        out.append(row)
    return _typed(pd.DataFrame(out), [k for k, _ in task.values])


_FLOATS = {
    "first_failure",
    "max_zmp_violation_m",
    "max_com_deviation_m",
    "success_rate",
    "time_median_s",
    "time_p95_s",
    "iterations_mean",
    "n_active_mean",
    "n_active_max",
    "active_set_changes_mean",
    "guess_hit_rate",
    "changes_equal_active_rate",
    "task_wall_s",
}
_INTS = {"windows_completed", "n_windows", "N", "n_vars", "cell", "cores", "worker_pid"}
_BOOLS = {"recovered", "backend_failed"}


def _typed(df: pd.DataFrame, axis_keys: Sequence[str]) -> pd.DataFrame:
    """Fixed column order and dtypes, so every task file has the same Parquet schema."""
    for c in ROW_COLUMNS:
        if c in _FLOATS:
            df[c] = df[c].astype("float64")
        elif c in _INTS:
            df[c] = df[c].astype("int64")
        elif c in _BOOLS:
            df[c] = df[c].astype(bool)
        else:
            df[c] = df[c].astype(str)
    for k in axis_keys:
        if df[k].map(lambda v: isinstance(v, float)).any():
            df[k] = df[k].astype("float64")
    return df[[*axis_keys, *ROW_COLUMNS]]


# ------------------------------------------------------------------ the client side


def sweep_folder(out: Path, spec: SweepSpec, quick: bool) -> Path:
    """``OUT/sweep/NAME`` (``NAME-quick`` for ``--quick``)."""
    return Path(out) / "sweep" / (spec.name + ("-quick" if quick else ""))


def task_path(folder: Path, task: Task) -> Path:
    return folder / "tasks" / f"{task.task_id}.parquet"


def make_client(workers: int | None, scheduler: str | None) -> tuple[Any, Any]:
    """A Dask client on a new LocalCluster (one single-threaded process per worker) or on ``scheduler``.

    Worker processes are made non-daemonic (``distributed.worker.daemon =
    False``) because each runs non-``walkqp`` backends in a child process.  On an
    existing cluster, start the workers with ``DASK_DISTRIBUTED__WORKER__DAEMON=False``
    and ``--nthreads 1``.
    """
    import logging

    import dask
    from distributed import Client, LocalCluster

    dask.config.set({"distributed.worker.daemon": False})
    if scheduler:
        return Client(scheduler), None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    return Client(cluster), cluster


def run_sweep(
    spec: SweepSpec,
    out: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    quick: bool = False,
    progress: bool = True,
    retries: int = DEFAULT_RETRIES,
    task_fn: Callable[[Task], pd.DataFrame] = run_task,
    max_tasks: int | None = None,
) -> tuple[pd.DataFrame, list[str], int]:
    """Run a validated sweep; return (table of every finished task, notes, number of failed tasks).

    ``max_tasks`` stops after that many tasks are written (the rest stay
    pending, as after an interruption; for tests and staged runs).
    ``task_fn`` runs one task on a worker (default :func:`run_task`).

    Raises
    ------
    SweepError
        Bad input (an unsupported budget, a bad solver set); nothing started.
    """
    from walkqp.bench.environment import environment
    from walkqp.bench.plan import RunConfig

    if quick:
        spec = spec.quick()
    for b in spec.budgets:
        check_budget(b, spec.source, spec.mode)
    tasks, notes = make_tasks(spec)
    folder = sweep_folder(out, spec, quick)
    tdir = folder / "tasks"
    tdir.mkdir(parents=True, exist_ok=True)
    ids = {t.task_id for t in tasks}
    if not resume:
        for p in tdir.glob("*.parquet"):
            p.unlink()
    else:
        foreign = [p for p in tdir.glob("*.parquet") if p.stem not in ids]
        if foreign:
            notes.append(
                f"info: {len(foreign)} task files in {tdir} belong to no task of this sweep "
                "(an edited sweep file?); they are left in place and not reported"
            )
    todo = [t for t in tasks if not task_path(folder, t).exists()]
    skipped = len(tasks) - len(todo)
    if max_tasks is not None:
        todo = todo[:max_tasks]
    write_text(
        folder / "sweep.json",
        json.dumps(
            {
                "sweep": spec.name,
                "source": spec.source,
                "mode": spec.mode,
                "solvers": spec.solvers,
                "budgets": [b.text for b in spec.budgets],
                "axes": {a.key: list(a.values) for a in spec.axes},
                "set": spec.set,
                "quick": quick,
                "tasks": len(tasks),
                "cells": len({t.cell_index for t in tasks}),
                "client": environment(RunConfig(mode=spec.mode), _solver_set(spec)),
            },
            indent=2,
            default=repr,
        )
        + "\n",
    )
    failed: list[str] = []
    if todo:
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(
                total=len(tasks), initial=skipped, desc=spec.name, unit="task", file=sys.stderr
            )
        client, cluster = make_client(workers, scheduler)
        try:
            from distributed import as_completed

            futures = client.map(
                task_fn, todo, key=[f"walkqp-sweep-{t.task_id}" for t in todo], retries=retries
            )
            by_key = {f.key: t for f, t in zip(futures, todo, strict=True)}
            for fut in as_completed(futures):
                task = by_key[fut.key]
                try:
                    df = fut.result()
                except Exception as exc:  # noqa: BLE001 - a failed task is reported, the rest go on
                    failed.append(f"task {task.task_id} {task.label}: {type(exc).__name__}: {exc}")
                else:
                    write_parquet(task_path(folder, task), df)
                if bar is not None:
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()
            client.close()
            if cluster is not None:
                cluster.close()
    notes += [f"failed after {retries} retries: {f}" for f in failed]
    table = read_table(folder, [t.task_id for t in tasks])
    return table, notes, len(failed)


def _solver_set(spec: SweepSpec) -> Any:
    from walkqp.bench.solversets import load_solver_set

    return load_solver_set(spec.solvers)


def read_table(folder: Path, task_ids: Sequence[str] | None = None) -> pd.DataFrame:
    """Every finished task's rows as one table (only ``task_ids`` when given), in task order."""
    tdir = Path(folder) / "tasks"
    files = sorted(tdir.glob("*.parquet"))
    if task_ids is not None:
        order = {t: i for i, t in enumerate(task_ids)}
        files = sorted((p for p in files if p.stem in order), key=lambda p: order[p.stem])
    if not files:
        return pd.DataFrame()
    df = pd.concat([pd.read_parquet(p) for p in files], ignore_index=True)
    return df


def main(
    sweep: str,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    out: str = "results",
    resume: bool = False,
    quick: bool = False,
    progress: bool = True,
) -> int:
    """``walkqp-bench sweep``: validate, run, write the report; the exit status (module docstring)."""

    def err(msg: str) -> None:
        print(f"walkqp-bench: {msg}", file=sys.stderr)

    if workers is not None and workers < 1:
        err("--workers: must be at least 1")
        return EXIT_BAD_INPUT
    if workers is not None and scheduler:
        err("--workers and --scheduler exclude each other (the cluster has its own workers)")
        return EXIT_BAD_INPUT
    try:
        spec = load_sweep(sweep)
        for b in spec.budgets:
            check_budget(b, spec.source, spec.mode)
        make_tasks(spec.quick() if quick else spec)
    except SweepError as exc:
        err(str(exc))
        return EXIT_BAD_INPUT
    t0 = time.perf_counter()
    try:
        table, notes, n_failed = run_sweep(
            spec,
            Path(out),
            workers=workers,
            scheduler=scheduler,
            resume=resume,
            quick=quick,
            progress=progress,
        )
    except KeyboardInterrupt:
        err(
            "interrupted: the finished tasks are written; run the same command with --resume to continue"
        )
        return 130
    folder = sweep_folder(Path(out), spec, quick)
    from walkqp.studies.sweep_report import write_report

    paths = write_report(folder, table, spec)
    for n in notes:
        print(n if n.startswith("info: ") else f"note: {n}", file=sys.stderr)
    n_bad = int(table["backend_failed"].sum()) if len(table) else 0
    if n_bad:
        print(f"note: {n_bad} rows with a backend failure (see report.md)", file=sys.stderr)
    print(
        f"{spec.name}: {len(table)} rows from {table['task_id'].nunique() if len(table) else 0} tasks "
        f"in {time.perf_counter() - t0:.1f} s -> {folder} ({len(paths)} report files)"
    )
    return EXIT_FAILURES if (n_failed or n_bad) else EXIT_OK
