"""The machine a run ran on (``environment.json``) and the one-thread BLAS discipline.

Timing discipline: BLAS/OpenMP pinned to one thread (threadpoolctl and the
``*_NUM_THREADS`` variables inherited by worker processes), the garbage
collector off around each solve, ``perf_counter_ns`` around the solver call
only (inside the adapter).  Backends other than the home-grown one run in a
worker process (:mod:`walkqp.backends.isolation`) so that one that hangs or crashes
costs one failed row, not the run.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from walkqp.bench.files import write_text
from walkqp.bench.plan import RunConfig
from walkqp.bench.solversets import SolverSet

THREAD_VARS = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
)


# ------------------------------------------------------------------ environment


def _git_commit() -> str:
    try:
        root = Path(__file__).resolve().parents[2]
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10
        )
        dirty = subprocess.run(
            # the code's state: results/ (what make bench writes) does not make it dirty
            [
                "git",
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                ".",
                ":(exclude)results",
            ],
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
    from walkqp.backends.info import backend_table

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


def write_environment(out: Path, cfg: RunConfig, solver_set: SolverSet) -> Path:
    return write_text(
        out / "environment.json", json.dumps(environment(cfg, solver_set), indent=2) + "\n"
    )
