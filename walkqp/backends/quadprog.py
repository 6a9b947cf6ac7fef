"""quadprog (Goldfarb-Idnani dual active set): the ``hot`` adapter.

``cold``/``warm``: through qpsolvers (:mod:`walkqp.backends.qpsolvers`); quadprog
ignores ``initvals``, so there is no ``warm``.

``hot``: ``factorized=True`` with ``R^-1`` (``P = R' R``) computed once per
sampling sequence, so a window costs no Cholesky factorization.
Goldfarb-Idnani always starts from the unconstrained minimum: no working-set
reuse is possible through quadprog's API.  ``solve_s`` is the ``solve_qp``
call.  Evidence: ``results/*/summary.csv`` (quadprog hot against cold, the
same run).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from walkqp.backends.base import BaseAdapter
from walkqp.backends.contract import SolveOutcome
from walkqp.backends.hessian import _HessianCache, _inverse_upper_factor
from walkqp.mpc.qp import WindowQP


class QuadprogHotAdapter(BaseAdapter):
    """quadprog with ``factorized=True``: ``R^{-1}`` computed once per sequence."""

    def __init__(self, variant: str = "hot", settings: dict[str, Any] | None = None) -> None:
        super().__init__("quadprog", variant, settings)
        import quadprog  # noqa: F401

        self._factor = _HessianCache()

    def reset(self) -> None:
        self._factor.clear()

    def _solve(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome:
        import quadprog

        tb = time.perf_counter_ns()
        setup = not self._factor.matches(qp)
        if setup:
            self._factor.store(qp, _inverse_upper_factor(qp))
        Rinv = np.array(self._factor.value, order="C", copy=True)
        meq = qp.n_eq
        if meq:
            C = -np.vstack([qp.A, qp.G]).T
            b = -np.concatenate([qp.b, qp.h])
        else:
            C = -qp.G.T
            b = -qp.h
        C = np.array(C, dtype=float, order="C", copy=True)
        b = np.array(b, dtype=float, copy=True)
        a = -np.array(qp.q, dtype=float, copy=True)
        build_s = (time.perf_counter_ns() - tb) * 1e-9
        t0 = time.perf_counter_ns()
        try:
            x, _f, _xu, iters, lag, iact = quadprog.solve_qp(Rinv, a, C, b, meq, True)
        except ValueError as exc:
            solve_s = (time.perf_counter_ns() - t0) * 1e-9
            msg = str(exc)
            status = "infeasible" if "no solution" in msg or "inconsistent" in msg else "failed"
            out = SolveOutcome.failure(status, msg, solve_s=solve_s)
            out.build_s = build_s
            return out
        solve_s = (time.perf_counter_ns() - t0) * 1e-9
        iact = np.asarray(iact)
        act = iact[iact > 0] - 1
        ws = np.sort(act[act >= meq] - meq)
        lag = np.asarray(lag, dtype=float)
        return SolveOutcome(
            x=np.array(x),
            y=lag[:meq].copy(),
            z=lag[meq:].copy(),
            status="optimal",
            found=True,
            solve_s=solve_s,
            build_s=build_s,
            wall_s=math.nan,
            iterations=int(iters[0]),
            active_set_changes=int(act.size) + 2 * int(iters[1]),
            n_active=int(ws.size),
            working_set=ws,
            info={"setup": setup},
        )
