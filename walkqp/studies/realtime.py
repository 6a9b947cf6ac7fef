"""Real-time budgets in closed loop: what each solver hands the controller when its time runs out.

The paper picks a primal active-set method because a controller must act every
control period: stopped early, a primal method still holds a feasible point
(III-D) and the estimate is carried on to the next window (end of III-C),
while a dual or interior-point method stopped early holds a point that may
violate the ZMP constraints (5), or nothing at all.  This study makes the
budget the experiment: every budget-capable backend of the solver set
``realtime`` (each with its hot variant where it has one) drives its own
closed loop (:func:`walkqp.bench.rollouts.closed_loop`) under the iteration
budgets K in {1, 2, 3, 5, 10, unlimited}, on the scenarios ``perturbed``,
``push-strong`` (the largest lateral push the unbudgeted controller recovers
from, :func:`largest_recovered_push`) and ``variable-perturbed``.

Run time: the CPU time of the processes (``cpu_s`` in ``study.json``) is what
the 10-minute target on 2 cores is about; ``elapsed_s`` depends on what else
the machine runs.  The estimate made before the full run: one scenario x 3
budgets x every combination took 126 s of CPU at 200 windows, so 3 scenarios
x 6 budgets at 260 windows take about 6 x 126 x 340 / 280 = 920 s of CPU, 460 s
on two free cores (low budgets cost less per step, and a rollout that falls
ends early).

Iteration budgets are machine-independent: the study is reproducible bit for
bit, whatever the machine's speed; ``walkqp-bench --budget time:T`` runs time
budgets.  Each rollout records ``STUDY_WINDOWS`` = 260 windows after the
scenario's settling windows: the push is at window 132, and the exact
controller pushed 0.005 m/s beyond push-strong falls at window 220, so a
marginal fall shows within the rollout.

Outputs (``results/realtime/``):

- ``rollouts.csv``: one row per (scenario, backend, variant, budget): status,
  ``fell``, first failure, steps by what was applied (solution, iterate,
  fallback), budget hits and ignored budgets, the largest ZMP violation of
  the applied first sample and of the planned preview, the largest objective
  gap and CoM deviation from the unbudgeted reference;
- ``windows.csv``: the per-step rows (:data:`walkqp.bench.rows.COLUMNS`), not
  committed;
- ``com_paths.csv``: the CoM path of ``walkqp/guess`` at budget 1 and unbudgeted;
- ``report.md`` and the figures of :mod:`walkqp.report.realtime`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import resource
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from walkqp.backends.budget import Budget, parse_budgets
from walkqp.bench.environment import pin_threads
from walkqp.bench.files import write_csv
from walkqp.bench.plan import Combination, RunConfig, expand
from walkqp.bench.rollouts import closed_loop
from walkqp.bench.rows import COLUMNS
from walkqp.bench.solversets import load_solver_set
from walkqp.mpc.closedloop import rollout
from walkqp.mpc.scenario import Push, Scenario, load_scenario
from walkqp.report.realtime import write_realtime_report

STUDY_SCENARIOS = ("perturbed", "push-strong", "variable-perturbed")
STUDY_BUDGETS = "iterations:1,2,3,5,10,inf"
STUDY_WINDOWS = 260
STUDY_SOLVERS = "realtime"
#: CI: few windows, two budgets, a few backends
QUICK = {"windows": 10, "budgets": "iterations:1,inf", "solvers": "realtime-quick"}
#: the rollouts whose CoM paths are kept (backend, variant, budgets)
COM_PATH = ("walkqp", "guess", ("iterations:1", "none"))

ROLLOUT_COLUMNS = [
    "scenario", "backend", "variant", "settings", "budget", "budget_enforced", "status",
    "fell", "windows_completed", "first_failure", "steps_solution", "steps_iterate",
    "steps_fallback", "budget_hits", "budget_ignored", "max_zmp_violation_applied_m",
    "max_zmp_violation_plan_m", "max_zmp_violation_m", "max_objective_gap_applied",
    "max_com_deviation_m", "failure_reason", "elapsed_s",
]  # fmt: skip


def study_scenario(name: str, windows: int) -> Scenario:
    """A built-in scenario with ``windows`` recorded windows."""
    sc = load_scenario(name)
    return dataclasses.replace(sc, run=dataclasses.replace(sc.run, windows=int(windows)))


def with_lateral_push(sc: Scenario, vy: float) -> Scenario:
    """``sc`` with its first push's lateral velocity jump set to ``vy`` (m/s)."""
    p = sc.pushes[0]
    push = Push(p.window, (p.velocity[0], float(vy)), p.acceleration)
    return dataclasses.replace(sc, pushes=(push, *tuple(sc.pushes)[1:]))


def recovers(sc: Scenario) -> bool:
    """Whether the unbudgeted controller (exact quadprog solves) completes ``sc``."""
    return rollout(sc, keep_qps=False).status == "complete"


def largest_recovered_push(sc: Scenario, lo: float, hi: float, resolution: float = 0.005) -> float:
    """The largest lateral push (m/s, on a ``resolution`` grid) the exact controller survives.

    Bisection on the grid between ``lo`` (must recover) and ``hi`` (must fall):
    the result ``v`` recovers and ``v + resolution`` falls.  Used to choose the
    push of ``scenarios/push-strong.toml`` (perturbed's plan, push at window
    132): ``largest_recovered_push(load_scenario("perturbed"), 0.04, 0.6)``.
    """
    a, b = round(lo / resolution), round(hi / resolution)
    if not recovers(with_lateral_push(sc, a * resolution)):
        raise ValueError(f"the controller does not recover from the lower push {lo} m/s")
    if recovers(with_lateral_push(sc, b * resolution)):
        raise ValueError(f"the controller recovers from the upper push {hi} m/s")
    while b - a > 1:
        m = (a + b) // 2
        if recovers(with_lateral_push(sc, m * resolution)):
            a = m
        else:
            b = m
    return a * resolution


class _Rows:
    """A journal that keeps the rows in memory (the study writes them at the end)."""

    def __init__(self) -> None:
        self.rows: list[dict[str, Any]] = []

    def add(self, row: dict[str, Any]) -> None:
        self.rows.append(row)


@functools.lru_cache(maxsize=8)
def _reference(name: str, windows: int) -> tuple[Scenario, Any]:
    sc = study_scenario(name, windows)
    return sc, rollout(sc, keep_qps=False)


def _task(args: tuple[str, int, Combination, tuple[Budget, ...]]) -> dict[str, Any]:
    """One combination on one scenario under every budget (run in a worker)."""
    name, windows, combo, budgets = args
    t0 = time.perf_counter()
    sc, ro_ref = _reference(name, windows)
    cfg = RunConfig(
        settings=(combo.settings,), repeat=1, mode="closed-loop", progress=False,
        isolate=False, budgets=budgets,
    )  # fmt: skip
    rows = _Rows()
    keep: dict = {}
    summaries = closed_loop(sc, ro_ref, [combo], cfg, rows, keep=keep)
    elapsed = time.perf_counter() - t0
    out = [
        {"scenario": name, **s.__dict__, "elapsed_s": elapsed / len(summaries)} for s in summaries
    ]
    paths = []
    b, v, labels = COM_PATH
    if (combo.backend, combo.variant) == (b, v):
        for (_b, _v, _s, label), tr in keep.items():
            if label in labels:
                paths.append(
                    pd.DataFrame(
                        {
                            "scenario": name,
                            "label": f"{b}/{v} budget {label}",
                            "t": tr["t"],
                            "com_x": tr["com_x"],
                            "com_y": tr["com_y"],
                        }
                    )  # fmt: skip
                )
    return {"rows": rows.rows, "rollouts": out, "paths": paths}


#: rough cost rank per backend, to start the slow ones first (load balance only)
_SLOW_FIRST = ("cvxopt", "proxqp", "clarabel", "scs", "ecos", "qpalm", "piqp", "highs", "osqp")


def run_realtime(
    out: Path,
    scenarios: Sequence[str] = STUDY_SCENARIOS,
    budgets: Sequence[Budget] | None = None,
    windows: int = STUDY_WINDOWS,
    solvers: str = STUDY_SOLVERS,
    jobs: int = 2,
    scheduler: str | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame, list[str]]:
    """Run the study into ``out``; returns (rollouts, per-step rows, notes).

    The (scenario, combination) tasks run on a Dask ``LocalCluster`` of ``jobs``
    single-threaded worker processes (:func:`walkqp.studies.sweep_run.make_client`;
    ``scheduler`` connects to an existing cluster instead), with retries, so a
    lost worker's task runs again elsewhere; adapters run in the task's
    process (no worker isolation: iteration budgets keep every solve short);
    the rows are what ``walkqp-bench --mode closed-loop --budget ...`` writes.
    """
    budgets = list(budgets) if budgets is not None else parse_budgets(STUDY_BUDGETS)
    sset = load_solver_set(solvers)
    combos, notes = expand(sset, sset.settings)
    tasks = [(sc, windows, c, tuple(budgets)) for sc in scenarios for c in combos]
    rank = {b: i for i, b in enumerate(_SLOW_FIRST)}
    tasks.sort(key=lambda t: rank.get(t[2].backend, len(rank)))
    pins = pin_threads()
    results: list[dict[str, Any]] = []
    try:
        if jobs <= 1 and not scheduler:
            results = [_task(t) for t in tasks]
        else:
            from walkqp.studies.sweep_run import make_client

            client, cluster = make_client(jobs, scheduler)
            try:
                futures = client.map(_task, tasks, retries=2, pure=False)
                results = client.gather(futures)
            finally:
                client.close()
                if cluster is not None:
                    cluster.close()
    finally:
        pins.unregister() if hasattr(pins, "unregister") else None
    rollouts = pd.DataFrame([r for res in results for r in res["rollouts"]])
    rollouts = rollouts.reindex(columns=ROLLOUT_COLUMNS)
    steps = pd.DataFrame([r for res in results for r in res["rows"]], columns=COLUMNS)
    paths = [p for res in results for p in res["paths"]]
    com = pd.concat(paths, ignore_index=True) if paths else pd.DataFrame()
    for sc in scenarios:  # the exact reference's path next to the budgeted ones
        ref = _reference(sc, windows)[1].trajectory
        com = pd.concat(
            [
                com,
                pd.DataFrame(
                    {
                        "scenario": sc,
                        "label": "exact (quadprog) reference",
                        "t": ref["t"],
                        "com_x": ref["com_x"],
                        "com_y": ref["com_y"],
                    }
                ),
            ],  # fmt: skip
            ignore_index=True,
        )
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "rollouts.csv", rollouts)
    write_csv(out / "windows.csv", steps)
    write_csv(out / "com_paths.csv", com)
    return rollouts, steps, notes


def main_realtime(
    out: Path, quick: bool = False, jobs: int = 2, scheduler: str | None = None
) -> int:
    """``walkqp-bench realtime``: run the study, write its report and figures."""
    t0 = time.perf_counter()
    if quick:
        budgets = parse_budgets(QUICK["budgets"])
        windows, solvers = int(QUICK["windows"]), str(QUICK["solvers"])
    else:
        budgets, windows, solvers = parse_budgets(STUDY_BUDGETS), STUDY_WINDOWS, STUDY_SOLVERS
    jobs = max(1, min(jobs, os.cpu_count() or 1))
    rollouts, steps, notes = run_realtime(
        out, STUDY_SCENARIOS, budgets, windows, solvers, jobs, scheduler
    )
    for n in notes:
        print(f"note: {n}", file=sys.stderr)
    elapsed = time.perf_counter() - t0
    usage = (resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN))
    cpu = sum(u.ru_utime + u.ru_stime for u in usage)
    meta = {
        "windows": windows,
        "budgets": [b.label for b in budgets],
        "solvers": solvers,
        "jobs": jobs,
        "elapsed_s": round(elapsed, 1),
        "cpu_s": round(cpu, 1),
        "quick": quick,
    }
    paths = write_realtime_report(out, meta)
    print(
        f"realtime: {len(rollouts)} rollouts, {len(steps)} steps in {elapsed:.1f} s -> {out}"
        f" ({len(paths)} report files)"
    )
    walkqp = rollouts[rollouts["backend"] == "walkqp"]
    worst = float(walkqp["max_zmp_violation_applied_m"].max()) if len(walkqp) else math.nan
    if not worst <= 1e-9:
        print(
            f"walkqp applied a control violating the ZMP constraints by {worst:g} m",
            file=sys.stderr,
        )
        return 1
    return 0
