"""DAQP (dual active set): the ``hot`` adapter.

``cold``/``warm``: through qpsolvers; ``warm`` is real (``primal_start``: the
initial active set from the nearly active rows at x).

``hot``: ``daqp.Model`` set up once per sequence/capacity (keeps ``R^-1`` of
``P``: ``update`` without ``H`` only recomputes ``M = A R^-1``), then
``update(f, A, bupper, blower, sense)`` per window with the previous working
set, shifted by one sample, marked active in ``sense``: the working-set hot
start of the paper (III-C) in a dual method.  ``solve_s`` = ``update()`` +
``solve()``.  Row space: :mod:`walkqp.backends.padding`.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from walkqp.backends.base import BaseAdapter
from walkqp.backends.contract import SolveOutcome
from walkqp.backends.hessian import _HessianCache
from walkqp.backends.padding import _capacity
from walkqp.backends.warmstart import _ShiftCache, _warm_working_set
from walkqp.mpc.qp import WindowQP

_DAQP_INF = 1e30


_DAQP_EXIT = {
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration_limit",
    -5: "nonconvex",
    -6: "overdetermined_initial_active_set",
    -7: "timeout",
}


class DaqpHotAdapter(BaseAdapter):
    """Persistent ``daqp.Model``: H factor kept, previous working set via ``sense``."""

    adapter_keys = ("row_margin",)

    def __init__(self, variant: str = "hot", settings: dict[str, Any] | None = None) -> None:
        super().__init__("daqp", variant, settings)
        import daqp

        self._daqp = daqp
        self._cache = _ShiftCache()
        self.reset()

    def reset(self) -> None:
        self._model: Any = None
        self._hess = _HessianCache()
        self._cap = 0
        self._cache.clear()

    def _solve(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome:
        from ctypes import c_int

        tb = time.perf_counter_ns()
        n, m, meq = qp.n_vars, qp.n_ineq, qp.n_eq
        rows = m + meq
        setup = self._model is None or not self._hess.matches(qp) or rows > self._cap
        cap = _capacity(rows, self.adapter_options.get("row_margin")) if setup else self._cap
        A = np.zeros((cap, n))
        A[:m] = qp.G
        bu = np.full(cap, _DAQP_INF)
        bl = np.full(cap, -_DAQP_INF)
        bu[:m] = qp.h
        sense = np.zeros(cap, dtype=c_int)
        if meq:
            A[m:rows] = qp.A
            bu[m:rows] = qp.b
            bl[m:rows] = qp.b
            sense[m:rows] = 5
        active = _warm_working_set(qp, previous, previous_qp, self._cache)
        sense[:m][active] = 1
        f = np.array(qp.q, dtype=float, copy=True)
        info: dict[str, Any] = {"setup": setup, "capacity": cap, "warm_active": int(active.sum())}
        build_s = (time.perf_counter_ns() - tb) * 1e-9
        t_upd = time.perf_counter_ns()
        if setup:
            model = self._daqp.Model()
            flag = model.setup(np.array(qp.P, dtype=float, copy=True), f, A, bu, bl, sense)
            flag = flag[0] if isinstance(flag, tuple) else flag
            if flag < 0:
                raise RuntimeError(f"daqp.Model.setup failed with exit flag {flag}")
            settings = {k: v for k, v in self.solver_kwargs.items() if k != "verbose"}
            if settings:
                model.settings = settings
            self._model, self._cap = model, cap
            self._hess.store(qp, None)
        else:
            flag = self._model.update(f=f, A=A, bupper=bu, blower=bl, sense=sense)
            if isinstance(flag, tuple):
                flag = flag[0]
            if flag is not None and flag < 0:
                raise RuntimeError(f"daqp.Model.update failed with exit flag {flag}")
        t0 = time.perf_counter_ns()
        x, _fval, exitflag, dinfo = self._model.solve()
        t1 = time.perf_counter_ns()
        info["update_s"] = (t0 - t_upd) * 1e-9
        info["solve_only_s"] = (t1 - t0) * 1e-9
        found = exitflag > 0
        iters = int(dinfo["iterations"])
        if not found:
            status = _DAQP_EXIT.get(int(exitflag), "failed")
            out = SolveOutcome.failure(
                status, f"daqp exit flag {exitflag}", solve_s=(t1 - t_upd) * 1e-9
            )
            out.build_s, out.iterations, out.info = build_s, iters, info
            return out
        lam = np.array(dinfo["lam"], dtype=float, copy=True)
        z = lam[:m].copy()
        ws = np.flatnonzero(z != 0.0)
        return SolveOutcome(
            x=np.array(x, dtype=float, copy=True),
            y=lam[m:rows].copy(),
            z=z,
            status="optimal",
            found=True,
            solve_s=(t1 - t_upd) * 1e-9,
            build_s=build_s,
            wall_s=math.nan,
            iterations=iters,
            active_set_changes=iters,
            n_active=int(ws.size),
            working_set=ws,
            info=info,
        )
