"""Gurobi ``hot`` adapter: one ``gurobipy.Model`` per sequence, simplex from the shifted basis.

``gurobipy`` ships a size-limited license (2000 variables and constraints,
no network needed) that covers these window QPs (150 variables, ~330 rows).
:func:`gurobi_unavailable` checks it once per process (starting an ``Env``);
when the package is missing or the license is refused, the registry skips
both Gurobi variants with that note instead of failing.

``cold`` (qpsolvers) builds a new model per window and lets Gurobi choose its
QP algorithm: the barrier method (11-22 barrier iterations per nominal
window at 1e-9 tolerances), which cannot be warm started.

What ``hot`` means here
-----------------------
One ``gurobipy.Model`` per sampling sequence, created in one ``Env`` per
adapter (the license check happens once, outside any timing): the 2N free
variables and the quadratic objective ``1/2 x' P x`` are set once.  Per
window the linear constraints are replaced (``remove`` the previous
``MConstr``, ``addMConstr`` ``G x <= h`` and ``A x = b``: every row changes
between windows), the linear objective is set (``x.Obj = q``), the model is
``reset`` (so that nothing left from a previous call or repeat is reused
implicitly) and a start basis is set:

* ``CBasis`` of each row: the status (0 basic / -1 nonbasic, i.e. active) of
  the row of the previous window it continues
  (:func:`walkqp.backends.row_shift_map`), 0 for rows without predecessor;
  equality rows -1;
* ``VBasis`` of the variables: the previous window's (basic / superbasic).

and the QP is solved by Gurobi's QP simplex, ``Method = 1`` (dual simplex;
override with the ``Method`` extra setting), which starts from that basis.
``PStart``/``DStart`` are not used: Gurobi ignores them for QP models.
Without a usable previous outcome (first window, failed previous) the basis
is "every variable and every row basic" (``info["basis_start"] =
"unconstrained"``): the unconstrained minimum, dual feasible, from which the
dual simplex adds the violated rows one by one as Goldfarb-Idnani does (5-14
pivots on nominal windows against ~575 from Gurobi's crash basis, measured).
That keeps one timed-out window from making every later window time out.
With the adapter option ``no_previous = "crash"`` such windows start from
Gurobi's own crash basis (``reset`` only; ``basis_start = "crash"``).

Repeatability: every call replaces the constraints, resets the model and sets
the basis from the committed data (``commit`` keeps the basis of the
committed outcome), so the repeats of one window start from the same data.

Timings mirror qpsolvers' split of the cold variant: ``solve_s`` is
``perf_counter_ns`` around ``optimize()`` only; ``build_s`` holds the model
changes, ``update()`` and setting the basis (``info["update_s"]``).
``iterations`` is ``IterCount`` (simplex) + ``BarIterCount``.

Evidence, measured with::

    walkqp-bench --scenario all --solvers hotcold --settings high_accuracy \
        --repeat 3 --windows 100:200 --no-progress

``solvers/hotcold.toml`` holds highs, piqp and gurobi, each
``[cold, hot]`` (one run, variants side by side, windows 100-199 of every
built-in scenario, ``Threads = 1``).  Ratio of the median ``solve_s`` hot /
cold: nominal 0.078, perturbed 0.061, variable 0.054,
variable-perturbed 0.045, fast 0.13 (medians of the per-window ratios:
0.072, 0.046, 0.051, 0.048, 0.14).  Hot helps because the shifted basis is
optimal or a few dual simplex pivots away (median 0 pivots per constant-
sampling window, 11-21 for variable and fast), against a full barrier solve.
It is also exact: hot passed the 1e-9 checks on every window, while the
barrier (cold) stopped with duality gaps ~1e-6 and dual residuals ~1e-8 and
passed on 0-2 % of the windows (``BarConvTol`` is a relative measure).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from walkqp.backends.base import BaseAdapter
from walkqp.backends.contract import SolveOutcome
from walkqp.backends.hessian import _HessianCache
from walkqp.backends.warmstart import _ShiftCache
from walkqp.mpc.qp import WindowQP

__all__ = ["GurobiHotAdapter", "gurobi_unavailable", "make_adapter"]


_CHECKED: list[str | None] = []


def gurobi_unavailable() -> str | None:
    """None when gurobipy imports and its license starts an Env, else the reason.

    The check runs once per process (about a second: the license check).
    """
    if not _CHECKED:
        reason: str | None
        try:
            import gurobipy as gp

            env = gp.Env(empty=True)
            env.setParam("OutputFlag", 0)
            env.start()
            env.dispose()
            reason = None
        except ImportError:
            reason = "module 'gurobipy' not importable"
        except Exception as exc:  # noqa: BLE001 - gurobipy.GurobiError: license refused
            reason = f"Gurobi license refused: {exc}"
        _CHECKED.append(reason)
    return _CHECKED[0]


_GRB_STATUS = {
    3: "infeasible",
    4: "infeasible",
    5: "unbounded",
    7: "iteration_limit",
    9: "timeout",
    12: "numerical_error",
    13: "inaccurate",
}


class GurobiHotAdapter(BaseAdapter):
    """Persistent ``gurobipy.Model``: constraints replaced, basis shifted, QP simplex."""

    adapter_keys = ("no_previous",)

    def __init__(self, variant: str = "hot", settings: dict[str, Any] | None = None) -> None:
        super().__init__("gurobi", variant, settings)
        import gurobipy as gp

        self._no_previous = str(self.adapter_options.get("no_previous", "unconstrained"))
        if self._no_previous not in ("unconstrained", "crash"):
            raise ValueError(
                f"no_previous must be 'unconstrained' or 'crash', got {self._no_previous!r}"
            )

        self._gp = gp
        self._env: Any = None
        self._cache = _ShiftCache()
        self.reset()

    def reset(self) -> None:
        self._model: Any = None
        self._x: Any = None
        self._cons: list[Any] = []
        self._hess = _HessianCache()
        self._n = 0
        self._last: tuple[Any, np.ndarray, np.ndarray] | None = None
        self._committed: tuple[np.ndarray, np.ndarray] | None = None
        self._cache.clear()

    def _new_model(self, qp: WindowQP) -> None:
        gp = self._gp
        if self._env is None:
            env = gp.Env(empty=True)
            env.setParam("OutputFlag", 0)
            env.start()
            self._env = env
        model = gp.Model(env=self._env)
        params = dict(self.solver_kwargs)
        params.pop("verbose", None)
        params.setdefault("Method", 1)
        for key, val in params.items():
            model.setParam(key, val)
        n = qp.n_vars
        x = model.addMVar(n, lb=-gp.GRB.INFINITY, ub=gp.GRB.INFINITY)
        model.setMObjective(0.5 * np.asarray(qp.P, dtype=float), np.asarray(qp.q), 0.0)
        self._model, self._x, self._cons, self._n = model, x, [], n
        self._hess.store(qp, None)

    def _start_basis(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> tuple[np.ndarray, np.ndarray] | None:
        if (
            previous is None
            or not previous.found
            or previous_qp is None
            or self._committed is None
            or previous.x is None
            or previous.x.shape != (qp.n_vars,)
        ):
            return None
        vbasis, cbasis_prev = self._committed
        if cbasis_prev.shape[0] != previous_qp.n_ineq:
            return None
        row_map = self._cache.get(previous_qp, qp)
        m = qp.n_ineq
        if row_map is None:
            if previous_qp.n_ineq != m:
                return None
            c = cbasis_prev.copy()
        else:
            c = np.zeros(m, dtype=int)
            ok = row_map >= 0
            c[ok] = cbasis_prev[row_map[ok]]
        return vbasis.copy(), c

    def _solve(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome:
        GRB = self._gp.GRB
        tb = time.perf_counter_ns()
        n, meq = qp.n_vars, qp.n_eq
        setup = self._model is None or not self._hess.matches(qp) or n != self._n
        start = self._start_basis(qp, previous, previous_qp)
        kind = "shifted" if start is not None else self._no_previous
        if start is None and self._no_previous == "unconstrained":
            start = (np.zeros(n, dtype=int), np.zeros(qp.n_ineq, dtype=int))
        info: dict[str, Any] = {"setup": setup, "basis_start": kind}
        t_upd = time.perf_counter_ns()
        if setup:
            self._new_model(qp)
        model, x = self._model, self._x
        for c in self._cons:
            model.remove(c)
        cons = [model.addMConstr(np.asarray(qp.G, dtype=float), x, GRB.LESS_EQUAL, qp.h)]
        if meq:
            cons.append(model.addMConstr(np.asarray(qp.A, dtype=float), x, GRB.EQUAL, qp.b))
        self._cons = cons
        x.Obj = np.asarray(qp.q, dtype=float)
        model.update()
        model.reset(0)
        if start is not None:
            vb, cb = start
            x.VBasis = vb
            cons[0].CBasis = cb
            if meq:
                cons[1].CBasis = np.full(meq, -1, dtype=int)
        t0 = time.perf_counter_ns()
        model.optimize()
        t1 = time.perf_counter_ns()
        info["update_s"] = (t0 - t_upd) * 1e-9
        status = int(model.Status)
        info["raw_status"] = str(status)
        iters = int(model.IterCount) + int(model.BarIterCount)
        build_s = (t0 - tb) * 1e-9
        found = status == GRB.OPTIMAL
        if not found:
            out = SolveOutcome.failure(
                _GRB_STATUS.get(status, "failed"),
                f"gurobi status {status}",
                solve_s=(t1 - t0) * 1e-9,
            )
            out.build_s, out.iterations, out.info = build_s, iters, info
            self._last = None
            return out
        # Gurobi's Pi is dL/db for min problems: <= rows have Pi <= 0.
        z = -np.array(cons[0].Pi, dtype=float)
        y = -np.array(cons[1].Pi, dtype=float) if meq else np.zeros(0)
        try:
            vbasis = np.array(x.VBasis, dtype=int)
            cbasis = np.array(cons[0].CBasis, dtype=int)
            ws = np.flatnonzero(cbasis != 0)
        except self._gp.GurobiError:  # no basis (barrier without crossover)
            vbasis = cbasis = None
            ws = None
        self._last = (qp, vbasis, cbasis) if vbasis is not None else None
        return SolveOutcome(
            x=np.array(x.X, dtype=float),
            y=y,
            z=z,
            status="optimal",
            found=True,
            solve_s=(t1 - t0) * 1e-9,
            build_s=build_s,
            wall_s=math.nan,
            iterations=iters,
            active_set_changes=None,
            n_active=None if ws is None else int(ws.size),
            working_set=ws,
            info=info,
        )

    def commit(self, qp: WindowQP, outcome: SolveOutcome) -> None:
        last = self._last
        if outcome.found and last is not None and _same_window(last[0], qp):
            self._committed = (last[1], last[2])
        else:
            self._committed = None


def _same_window(a: WindowQP, b: WindowQP) -> bool:
    """The same window by content (the adapter may run behind a process boundary)."""
    if a is b:
        return True
    return (
        a.index == b.index
        and a.G.shape == b.G.shape
        and np.array_equal(a.h, b.h)
        and np.array_equal(a.q, b.q)
    )


def make_adapter(variant: str, settings: dict[str, Any] | None = None) -> GurobiHotAdapter:
    """Factory for the registry: ``GurobiHotAdapter(variant, settings)``."""
    if variant != "hot":
        raise ValueError(f"walkqp.backends.gurobi provides the 'hot' variant only, got {variant!r}")
    return GurobiHotAdapter(variant, settings)
