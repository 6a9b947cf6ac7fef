"""qpmad (Goldfarb-Idnani with inverted Cholesky factor): the ``hot`` adapter.

``cold``: through qpsolvers (``pyqpmad``); no ``warm``: ``initvals`` only fills
the output buffer.

``hot``: one persistent ``Solver`` (workspace reserved once) with
``hessian_type = HESSIAN_INVERTED_CHOLESKY_FACTOR`` and ``L^-T`` computed once
per sequence.  No working-set reuse (qpmad has no such input).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from walkqp.backends.base import BaseAdapter
from walkqp.backends.contract import SolveOutcome, equality_multipliers
from walkqp.backends.hessian import _HessianCache, _inverse_upper_factor
from walkqp.backends.qpsolvers import classify_status
from walkqp.mpc.qp import WindowQP


class QpmadHotAdapter(BaseAdapter):
    """pyqpmad with a persistent Solver and the inverted Cholesky factor of P."""

    def __init__(self, variant: str = "hot", settings: dict[str, Any] | None = None) -> None:
        super().__init__("pyqpmad", variant, settings)
        import pyqpmad

        self._pyqpmad = pyqpmad
        self._solver: Any = None
        self._reserved: tuple[int, int] | None = None
        self._factor = _HessianCache()

    def reset(self) -> None:
        self._solver = None
        self._reserved = None
        self._factor.clear()

    def _solve(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome:
        pq = self._pyqpmad
        tb = time.perf_counter_ns()
        n, m, meq = qp.n_vars, qp.n_ineq, qp.n_eq
        setup = not self._factor.matches(qp)
        if setup:
            self._factor.store(qp, np.asfortranarray(_inverse_upper_factor(qp)))
        rows = m + meq
        if self._solver is None or self._reserved is None or self._reserved[0] != n:
            self._solver = pq.Solver()
            self._reserved = None
        if self._reserved is None or self._reserved[1] < rows:
            cap = rows + max(16, rows // 10)
            self._solver.reserve(n, 0, cap)
            self._reserved = (n, cap)
            setup = True
        params = pq.SolverParameters()
        params.hessian_type = pq.HessianType.HESSIAN_INVERTED_CHOLESKY_FACTOR
        for key, val in self.solver_kwargs.items():
            if hasattr(params, key):
                setattr(params, key, val)
        H = np.array(self._factor.value, order="F", copy=True)
        if meq:
            A = np.asfortranarray(np.vstack([qp.A, qp.G]), dtype=float)
            lo = np.concatenate([qp.b, np.full(m, -np.inf)])
            up = np.concatenate([qp.b, qp.h])
        else:
            A = np.array(qp.G, dtype=float, order="F", copy=True)
            lo = np.full(m, -np.inf)
            up = np.array(qp.h, dtype=float, copy=True)
        g = np.array(qp.q, dtype=float, copy=True)
        x = np.zeros(n)
        build_s = (time.perf_counter_ns() - tb) * 1e-9
        t0 = time.perf_counter_ns()
        status = self._solver.solve(x, H, g, None, None, A, lo, up, params)
        solve_s = (time.perf_counter_ns() - t0) * 1e-9
        iters = int(self._solver.get_num_iterations())
        if status != pq.ReturnStatus.OK:
            raw = str(status)
            out = SolveOutcome.failure(classify_status(raw), raw, solve_s=solve_s)
            out.build_s, out.iterations = build_s, iters
            out.info["raw_status"] = raw
            if status == pq.ReturnStatus.MAXIMAL_NUMBER_OF_ITERATIONS:
                # stopped by max_iter: x holds the dual method's last iterate, the
                # minimum on the constraints added so far (it may violate the others)
                out.x = x
            return out
        dual = self._solver.get_inequality_dual()
        idx = np.asarray(dual.indices, dtype=int)
        val = np.asarray(dual.dual, dtype=float)
        lower = np.asarray(dual.is_lower, dtype=bool)
        signed = np.where(lower, -val, val)
        z = np.zeros(m)
        ineq = idx >= meq  # equality rows are not reported by get_inequality_dual
        z[idx[ineq] - meq] = signed[ineq]
        ws = np.sort(idx[ineq] - meq)
        return SolveOutcome(
            x=x,
            y=equality_multipliers(qp, x, z),
            z=z,
            status="optimal",
            found=True,
            solve_s=solve_s,
            build_s=build_s,
            wall_s=math.nan,
            iterations=iters,
            active_set_changes=iters,
            n_active=int(ws.size),
            working_set=ws,
            info={"setup": setup},
        )
