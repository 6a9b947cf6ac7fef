"""OSQP (ADMM): the ``hot`` adapter.

``cold``/``warm``: through qpsolvers; ``warm`` is real (``warm_start(x=...)``,
duals left at 0).

``hot``: ``setup`` once per sequence/capacity (scaling, symbolic and numeric KKT
factorization), then ``update(q, l, u, Ax)`` per window (numeric
refactorization only) and ``warm_start(x, y)`` from the shifted previous
solution and duals at every call.  OSQP adapts ``rho`` during a solve and
keeps it; the adapter restores the ``rho`` of the committed state before every
call (repeatability) and takes the adapted one at ``commit``.  ``solve_s`` is
``solve()`` only; ``update()`` + ``warm_start()`` go to ``build_s``.  Row space:
:mod:`walkqp.backends.padding`.  On a formed window (``sparse``,
``partial:M``) the hot variant keeps its meaning with a row space per sample
instead: :mod:`walkqp.backends.osqp_formed`.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from walkqp.backends.base import BaseAdapter
from walkqp.backends.contract import SolveOutcome
from walkqp.backends.hessian import _HessianCache
from walkqp.backends.padding import _capacity, _pattern_csc, _prefix_pattern
from walkqp.backends.qpsolvers import classify_status
from walkqp.backends.warmstart import _ShiftCache, _warm_duals, shift_primal
from walkqp.mpc.qp import WindowQP


class OsqpHotAdapter(BaseAdapter):
    """Persistent ``osqp.OSQP``: setup once, ``update`` + ``warm_start`` per window."""

    adapter_keys = ("row_margin", "osqp_pattern", "pattern_margin")

    def __init__(self, variant: str = "hot", settings: dict[str, Any] | None = None) -> None:
        super().__init__("osqp", variant, settings)
        import osqp

        self._osqp = osqp
        self._cache = _ShiftCache()
        self._pattern_kind = str(self.adapter_options.get("osqp_pattern", "prefix"))
        if self._pattern_kind not in ("prefix", "dense"):
            raise ValueError(
                f"osqp_pattern must be 'prefix' or 'dense', got {self._pattern_kind!r}"
            )
        self._pattern_margin = int(self.adapter_options.get("pattern_margin", 2))
        self.reset()

    def reset(self) -> None:
        self._formed: Any = None
        self._solver: Any = None
        self._hess = _HessianCache()
        self._cap = 0
        self._n = 0
        self._rho: float | None = None
        self._mask: np.ndarray | None = None
        self._rows_idx: np.ndarray | None = None
        self._cols_idx: np.ndarray | None = None
        self._cache.clear()

    def _pattern(self, Afull: np.ndarray, m: int, old: np.ndarray | None) -> np.ndarray:
        """Pattern of ``Afull``: prefix closure of the ``G`` rows, widest elsewhere."""
        nz = Afull != 0.0
        nz[m:] = False  # equality and padding rows get the widest pattern
        if old is not None:
            nz |= old
        mask = _prefix_pattern(nz, self._pattern_margin) if self._pattern_kind == "prefix" else None
        if mask is None:
            mask = np.ones_like(nz)
        return mask if old is None else (mask | old)

    def _current_rho(self) -> float | None:
        try:
            return float(self._solver._solver.get_settings().rho)
        except Exception:  # noqa: BLE001 - private API of osqp 1.x
            return None

    def _solve(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome:
        import scipy.sparse as spa

        if getattr(qp, "formulation", "condensed") != "condensed":
            if self._formed is None:
                from walkqp.backends.osqp_formed import FormedOsqp

                kwargs = dict(self.solver_kwargs)
                kwargs.setdefault("verbose", False)
                self._formed = FormedOsqp(self._osqp, kwargs)
            return self._formed.solve(qp, previous, previous_qp)
        tb = time.perf_counter_ns()
        n, m, meq = qp.n_vars, qp.n_ineq, qp.n_eq
        rows = m + meq
        setup = self._solver is None or not self._hess.matches(qp) or rows > self._cap
        cap = _capacity(rows, self.adapter_options.get("row_margin")) if setup else self._cap
        Afull = np.zeros((cap, n))
        Afull[:m] = qp.G
        l = np.full(cap, -np.inf)
        u = np.full(cap, np.inf)
        u[:m] = qp.h
        eq = slice(cap - meq, cap)  # equality rows at the bottom: G rows keep their positions
        if meq:
            Afull[eq] = qp.A
            l[eq] = qp.b
            u[eq] = qp.b
        setup_reason = "new" if setup else ""
        old_mask = None
        if not setup and self._mask is not None and np.any((Afull != 0.0) & ~self._mask):
            setup, setup_reason, old_mask = True, "pattern", self._mask  # nonzero off the pattern
        q = np.array(qp.q, dtype=float, copy=True)
        x0 = shift_primal(qp, previous, previous_qp)
        z0, y0 = _warm_duals(qp, previous, previous_qp, self._cache)
        yfull = np.zeros(cap)
        yfull[:m] = z0
        yfull[eq] = y0
        if x0 is None:
            x0 = np.zeros(n)
            yfull[:] = 0.0
        kwargs = dict(self.solver_kwargs)
        kwargs.setdefault("verbose", False)
        info: dict[str, Any] = {"setup": setup, "capacity": cap}
        if setup:
            info["setup_reason"] = setup_reason
        restore_ns = 0
        if setup:
            mask = self._pattern(Afull, m, old_mask)
            A_csc, self._rows_idx, self._cols_idx = _pattern_csc(Afull, mask)
            self._mask = mask
            info["pattern_nnz"] = int(A_csc.nnz)
            t_setup = time.perf_counter_ns()
            solver = self._osqp.OSQP()
            solver.setup(
                P=spa.triu(spa.csc_matrix(qp.P), format="csc"),
                q=q,
                A=A_csc,
                l=l,
                u=u,
                **kwargs,
            )
            self._solver, self._cap, self._n = solver, cap, n
            self._hess.store(qp, None)
            self._rho = self._current_rho()
            info["setup_s"] = (time.perf_counter_ns() - t_setup) * 1e-9
            t_upd = time.perf_counter_ns()
            self._solver.warm_start(x=x0, y=yfull)
        else:
            # Restore the committed rho (OSQP adapts it during solve()); this
            # re-factorization only restores state, it is kept out of build_s.
            if self._rho is not None and self._current_rho() != self._rho:
                t_rho = time.perf_counter_ns()
                self._solver.update_settings(rho=self._rho)
                restore_ns = time.perf_counter_ns() - t_rho
                info["rho_restore_s"] = restore_ns * 1e-9
            Ax = Afull[self._rows_idx, self._cols_idx]
            t_upd = time.perf_counter_ns()
            self._solver.update(q=q, l=l, u=u, Ax=Ax)
            self._solver.warm_start(x=x0, y=yfull)
        t0 = time.perf_counter_ns()
        res = self._solver.solve(raise_error=False)
        t1 = time.perf_counter_ns()
        update_s = (t0 - t_upd) * 1e-9
        info["update_s"] = update_s
        info["solve_only_s"] = (t1 - t0) * 1e-9
        info["warm_started"] = bool(np.any(x0) or np.any(yfull))
        build_s = (t0 - tb - restore_ns) * 1e-9
        status_val = res.info.status_val
        found = status_val == self._osqp.SolverStatus.OSQP_SOLVED
        raw = str(res.info.status)
        info["raw_status"] = raw
        x = np.array(res.x, dtype=float, copy=True)
        y = np.array(res.y, dtype=float, copy=True)
        return SolveOutcome(
            x=x if found else (x if np.all(np.isfinite(x)) else None),
            y=y[eq].copy(),
            z=y[:m].copy(),
            status="optimal" if found else classify_status(raw),
            found=found,
            solve_s=(t1 - t0) * 1e-9,
            build_s=build_s,
            wall_s=math.nan,
            iterations=int(res.info.iter),
            active_set_changes=None,
            n_active=None,
            working_set=None,
            reason="" if found else raw,
            info=info,
        )

    def commit(self, qp: WindowQP, outcome: SolveOutcome) -> None:
        if getattr(qp, "formulation", "condensed") != "condensed":
            if self._formed is not None:
                self._formed.commit()
        elif self._solver is not None:
            self._rho = self._current_rho()
