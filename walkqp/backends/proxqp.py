"""ProxQP (proximal augmented Lagrangian, dense): the ``hot`` adapter.

``cold``/``warm``: through qpsolvers; ``warm`` passes ``x`` (WARM_START, y = z = 0).

``hot``: ``dense.QP`` built and ``init`` once per sequence/capacity (the
preconditioner is computed once and kept: ``update(..., update_preconditioner
=False)``), ``update`` per window and ``solve(x, y, z)`` with
``InitialGuess.WARM_START`` from the shifted previous primal/dual solution.
``solve_s`` = ``update()`` + ``solve()``.  Row space: :mod:`walkqp.backends.padding`.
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
from walkqp.backends.qpsolvers import classify_status
from walkqp.backends.warmstart import _ShiftCache, _warm_duals, shift_primal
from walkqp.mpc.qp import WindowQP


class ProxqpHotAdapter(BaseAdapter):
    """Persistent ``proxsuite.proxqp.dense.QP``: init once, update + WARM_START."""

    adapter_keys = ("row_margin", "eq_capacity")

    def __init__(self, variant: str = "hot", settings: dict[str, Any] | None = None) -> None:
        super().__init__("proxqp", variant, settings)
        from proxsuite import proxqp

        self._proxqp = proxqp
        self._cache = _ShiftCache()
        self.reset()

    def reset(self) -> None:
        self._qp: Any = None
        self._hess = _HessianCache()
        self._cap = 0
        self._eq_cap = 0
        self._cache.clear()

    def _apply_settings(self, Q: Any) -> None:
        for key, val in self.solver_kwargs.items():
            if key == "verbose":
                continue
            if not hasattr(Q.settings, key):
                raise ValueError(f"unknown ProxQP setting {key!r}")
            setattr(Q.settings, key, val)
        Q.settings.verbose = False

    def _solve(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome:
        px = self._proxqp
        tb = time.perf_counter_ns()
        n, m, meq = qp.n_vars, qp.n_ineq, qp.n_eq
        setup = (
            self._qp is None or not self._hess.matches(qp) or m > self._cap or meq > self._eq_cap
        )
        if setup:
            cap = _capacity(m, self.adapter_options.get("row_margin"))
            eq_default = 6 if meq > 0 else 0
            eq_cap = max(meq, int(self.adapter_options.get("eq_capacity", eq_default)))
        else:
            cap, eq_cap = self._cap, self._eq_cap
        C = np.zeros((cap, n))
        C[:m] = qp.G
        l = np.full(cap, -np.inf)
        u = np.full(cap, np.inf)
        u[:m] = qp.h
        A = np.zeros((eq_cap, n))
        b = np.zeros(eq_cap)
        if meq:
            A[:meq] = qp.A
            b[:meq] = qp.b
        g = np.array(qp.q, dtype=float, copy=True)
        H = np.array(qp.P, dtype=float, copy=True)
        x0 = shift_primal(qp, previous, previous_qp)
        z0, y0 = _warm_duals(qp, previous, previous_qp, self._cache)
        info: dict[str, Any] = {"setup": setup, "capacity": cap, "eq_capacity": eq_cap}
        Aarg = A if eq_cap else None
        barg = b if eq_cap else None
        build_s = (time.perf_counter_ns() - tb) * 1e-9
        t_upd = time.perf_counter_ns()
        if setup:
            Q = px.dense.QP(n, eq_cap, cap)
            self._apply_settings(Q)
            Q.init(H, g, Aarg, barg, C, l, u)
            self._qp, self._cap, self._eq_cap = Q, cap, eq_cap
            self._hess.store(qp, None)
        else:
            Q = self._qp
            Q.update(g=g, A=Aarg, b=barg, C=C, l=l, u=u, update_preconditioner=False)
        if x0 is not None:
            yf = np.zeros(eq_cap)
            yf[:meq] = y0
            zf = np.zeros(cap)
            zf[:m] = z0
            Q.settings.initial_guess = px.InitialGuess.WARM_START
            t0 = time.perf_counter_ns()
            Q.solve(x0, yf, zf)
        else:
            Q.settings.initial_guess = px.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
            t0 = time.perf_counter_ns()
            Q.solve()
        t1 = time.perf_counter_ns()
        info["update_s"] = (t0 - t_upd) * 1e-9
        info["solve_only_s"] = (t1 - t0) * 1e-9
        info["warm_started"] = x0 is not None
        res = Q.results
        found = res.info.status == px.QPSolverOutput.PROXQP_SOLVED
        raw = str(res.info.status)
        info["raw_status"] = raw
        return SolveOutcome(
            x=np.array(res.x, dtype=float, copy=True),
            y=np.array(res.y, dtype=float, copy=True)[:meq],
            z=np.array(res.z, dtype=float, copy=True)[:m],
            status="optimal" if found else classify_status(raw),
            found=found,
            solve_s=(t1 - t_upd) * 1e-9,
            build_s=build_s,
            wall_s=math.nan,
            iterations=int(res.info.iter),
            active_set_changes=None,
            n_active=None,
            working_set=None,
            reason="" if found else raw,
            info=info,
        )
