"""Closed loop per backend: each combination drives its own rollout.

Closed-loop mode: each combination drives its own rollout (its solution is
applied, the state it produces is the next window's state, pushes happen as
the scenario says); rows are as in replay, with the objective error measured
against an exact solve of that same window, plus one rollout summary per
combination (see :func:`closed_loop`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from walkqp.bench.journal import Journal
from walkqp.bench.plan import Combination, RunConfig
from walkqp.bench.progress import _progress
from walkqp.bench.rows import make_row
from walkqp.bench.solving import open_adapter
from walkqp.mpc.closedloop import Rollout, StepResult, quadprog_solver, rollout
from walkqp.mpc.qp import WindowQP
from walkqp.mpc.scenario import Scenario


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
