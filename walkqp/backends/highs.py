"""HiGHS ``hot`` adapter: one persistent ``highspy.Highs`` per sequence, QP hot start.

HiGHS solves convex QPs with QUASS, a primal active-set method (Feldmeier):
the nearest relative, among the backends, of the paper's solver.  Its
``cold`` variant (qpsolvers) builds a new ``Highs`` per window, and QUASS then
starts with a phase 1: an LP (dual simplex) for a feasible vertex, whose
basis gives QUASS its first working set (150 of the 316 rows and columns of
a nominal window), and the method then frees them one by one: 40-250 QP
iterations per nominal window.

What ``hot`` means here
-----------------------
One ``highspy.Highs`` object per sampling sequence (a new one when
``sampling_id``/``P`` changes): the 2N free columns and the Hessian
(``passHessian``, upper triangle) are passed once.  Per window the rows are
replaced (``deleteRows`` of all, ``addRows`` of ``[G; A]``: every row's
coefficients change between windows, since a constraint one sample later
has a shifted ``Pu`` row), the costs are changed (``changeColsCost``), and
then, in this order (``setSolution`` invalidates the basis, and any model
change invalidates the solution), a starting point and a working set are
handed over:

* ``setSolution`` with a feasible ``x0``: the previous solution shifted by
  one sample (:func:`walkqp.backends.shift_primal`) when it is feasible for
  the new window (within :data:`FEAS_TOL`); otherwise the paper's feasible
  point of eq. (14) (:func:`walkqp.solver.hotstart.feasible_point`) built on the
  shifted previous working set, which puts the ZMP on those edges;
* ``setBasis``: the rows of the shifted previous working set
  (:func:`walkqp.backends.row_shift_map`) that are active at ``x0``, plus
  the equality rows, at their bound (``kUpper``; every other row ``kBasic``),
  and the columns completing them to a basis of R^n (QUASS needs exactly n
  active-or-inactive entries) marked ``kZero``: the columns left out by a
  column-pivoted QR of the active rows, so that the active rows and those
  unit vectors span R^n.

With ``qp_allow_hot_start = true`` (HiGHS >= 1.15; off by default) QUASS then
skips phase 1 and starts from ``(x0, working set)`` -- the paper's hot start
(III-C, III-D) handed to HiGHS.  QUASS requires the start to be primal
feasible; the adapter guarantees that before handing it over.  Without a
usable previous outcome (first window, failed previous, other ``n``) the
window starts from the eq. (14) point with every ZMP sample at its polygon's
centroid and an empty working set (``info["start"] = "eq14_empty"``): still
no phase 1, a few iterations per active row.  This matters under a time
limit: a window that fails (times out) leaves the next one without a
previous outcome, and a phase-1 start (slower than the 20 ms limit of ``make
bench`` on a loaded machine) would then fail it too, and every window after
it.  With the adapter option ``no_previous = "phase1"`` such windows run from
HiGHS' own phase 1 instead (``clearSolver`` first, so that a repeat never
starts from the previous repeat's answer; ``info["start"] = "cold"``).  If a
hot-started run does not end optimal, the window is solved again from phase 1
(``info["fallback"]``, both runs in ``solve_s`` and ``iterations``).

Repeatability: every call rebuilds the rows and sets solution and basis from
``previous`` (or clears them), so the repeats of a window start from the same
data; ``commit`` keeps nothing.

Timings mirror the qpsolvers split of the cold variant: ``solve_s`` is
``perf_counter_ns`` around ``run()`` only; ``build_s`` holds the Python-side
assembly, the model updates and ``setSolution``/``setBasis`` (``info``:
``update_s``, ``start`` = ``"shifted"``, ``"eq14"`` or ``"cold"``).

Evidence, measured with::

    walkqp-bench --scenario all --solvers hotcold --settings high_accuracy \
        --repeat 3 --windows 100:200 --no-progress

``solvers/hotcold.toml`` holds highs, piqp and gurobi, each
``[cold, hot]`` (one run, the variants side by side, windows 100-199 of every
built-in scenario).  Ratio of the median ``solve_s`` hot / cold:
nominal 0.17, perturbed 0.12, variable 0.068,
variable-perturbed 0.075, fast 0.16 (medians of the per-window ratios:
0.19, 0.16, 0.073, 0.076, 0.18).  ``build_s`` also drops (nominal median 2.1 ms
against 7.7 ms for qpsolvers' ``passModel`` of a new model), and hot solved
every window within the 1e-9 checks (cold: 70-93 %; cold's phase-1 start
leaves objective errors up to 1e-7).  Hot helps because it removes the
phase-1 LP and the 40-250 working-set changes that follow it: from the
shifted working set QUASS needs a median of 1 (constant sampling) to 8-11
(variable, fast) iterations per window, more around support changes.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from walkqp.backends.base import BaseAdapter
from walkqp.backends.contract import SolveOutcome
from walkqp.backends.hessian import _HessianCache
from walkqp.backends.qpsolvers import classify_status
from walkqp.backends.warmstart import _ShiftCache, _warm_working_set, shift_primal
from walkqp.mpc.qp import WindowQP

__all__ = ["HighsHotAdapter", "FEAS_TOL", "make_adapter"]

#: Largest constraint violation of the shifted previous solution accepted as
#: a feasible start, and the slack under which a shifted working-set row
#: counts as active at ``x0``.
FEAS_TOL = 1e-10


def _independent_rows(M: np.ndarray, tol: float = 1e-10) -> np.ndarray:
    """Indices of a maximal linearly independent subset of the rows of ``M``."""
    import scipy.linalg as sla

    if M.shape[0] == 0:
        return np.zeros(0, dtype=int)
    _q, r, piv = sla.qr(M.T, mode="economic", pivoting=True)
    d = np.abs(np.diag(r))
    rank = int(np.count_nonzero(d > tol * max(1.0, d[0])))
    return np.sort(piv[:rank])


def _complement_columns(MW: np.ndarray) -> np.ndarray:
    """Boolean mask of the columns left out by a pivoted QR of ``MW`` (k x n, rank k).

    The rows of ``MW`` and the unit vectors of the masked columns span R^n.
    """
    import scipy.linalg as sla

    n = MW.shape[1]
    out = np.ones(n, dtype=bool)
    if MW.shape[0]:
        _q, _r, piv = sla.qr(MW, mode="economic", pivoting=True)
        out[piv[: MW.shape[0]]] = False
    return out


def _point14(
    qp: WindowQP, rows: np.ndarray, previous_qp: WindowQP | None, prev_x: np.ndarray | None
) -> np.ndarray:
    """The paper's feasible point (III-D) on ``rows``: eq. (14) on a predefined plan; on a
    free-footstep window (``layout.n_steps > 0``) its extension to the step variables
    (:func:`walkqp.solver.hotstart.free_feasible_point`: the previous plan, shifted)."""
    from walkqp.solver.hotstart import feasible_point, free_feasible_point

    if qp.layout.n_steps:
        return free_feasible_point(qp, rows, previous_qp, prev_x)[0]
    return feasible_point(qp, rows, qp.geometry)[0]


class HighsHotAdapter(BaseAdapter):
    """Persistent ``highspy.Highs``: rows replaced per window, QUASS hot start."""

    adapter_keys = ("no_previous",)

    def __init__(self, variant: str = "hot", settings: dict[str, Any] | None = None) -> None:
        super().__init__("highs", variant, settings)
        import highspy

        self._no_previous = str(self.adapter_options.get("no_previous", "eq14"))
        if self._no_previous not in ("eq14", "phase1"):
            raise ValueError(f"no_previous must be 'eq14' or 'phase1', got {self._no_previous!r}")

        self._hs = highspy
        self._cache = _ShiftCache()
        self.reset()

    def reset(self) -> None:
        self._h: Any = None
        self._hess = _HessianCache()
        self._n = 0
        self._cache.clear()

    def _new_model(self, qp: WindowQP) -> Any:
        import scipy.sparse as spa

        hs = self._hs
        h = hs.Highs()
        h.setOptionValue("output_flag", False)
        for key, val in self.solver_kwargs.items():
            if key == "verbose":
                continue
            status = h.setOptionValue(key, val)
            if status != hs.HighsStatus.kOk:
                raise ValueError(f"HiGHS refused option {key}={val!r}")
        h.setOptionValue("qp_allow_hot_start", True)
        n = qp.n_vars
        inf = hs.kHighsInf
        h.addVars(n, np.full(n, -inf), np.full(n, inf))
        P = spa.triu(spa.csc_matrix(qp.P), format="csc")
        h.passHessian(n, P.nnz, 1, P.indptr.astype(np.int32), P.indices.astype(np.int32), P.data)
        return h

    def _arm_time_limit(self, h: Any) -> None:
        """Set ``time_limit`` for the next ``run()`` only.

        HiGHS compares ``time_limit`` with the run clock of the ``Highs``
        object, which accumulates over every ``run()`` of a persistent object
        (measured: after ~1 s of runs every later run stopped at once with
        ``kTimeLimit``).  The option is therefore re-set before each run to
        the clock's current reading plus the per-solve limit.
        """
        limit = self.solver_kwargs.get("time_limit")
        if limit is not None and math.isfinite(float(limit)):
            h.setOptionValue("time_limit", float(h.getRunTime()) + float(limit))

    def _start(
        self,
        qp: WindowQP,
        M: np.ndarray,
        previous: SolveOutcome | None,
        previous_qp: WindowQP | None,
    ) -> tuple[np.ndarray, np.ndarray, str] | None:
        """Feasible x0 and its active rows of ``M = [G; A]``, or None (phase 1)."""
        m, meq = qp.n_ineq, qp.n_eq
        if previous is None or not previous.found or previous_qp is None:
            if self._no_previous != "eq14" or qp.geometry is None or qp.precomputed is None:
                return None
            x0 = _point14(qp, np.zeros(0, dtype=int), None, None)
            if m and float(np.max(qp.G @ x0 - qp.h)) > FEAS_TOL:
                return None
            rows = np.arange(m, m + meq)
            rows = rows[_independent_rows(M[rows])] if rows.size else rows
            return x0, rows, "eq14_empty"
        shifted = _warm_working_set(qp, previous, previous_qp, self._cache)
        xs = shift_primal(qp, previous, previous_qp)
        x0, kind = None, ""
        if xs is not None:
            viol = qp.G @ xs - qp.h
            worst = float(np.max(viol)) if m else 0.0
            if meq:
                worst = max(worst, float(np.max(np.abs(qp.A @ xs - qp.b))))
            if worst <= FEAS_TOL:
                x0, kind = xs, "shifted"
        if x0 is None:
            if qp.geometry is None or qp.precomputed is None:
                return None
            x0 = _point14(qp, np.flatnonzero(shifted), previous_qp, previous.x)
            kind = "eq14"
            viol = qp.G @ x0 - qp.h
            if m and float(np.max(viol)) > FEAS_TOL:
                return None
        slack = qp.h - qp.G @ x0
        act = np.flatnonzero(shifted & (np.abs(slack) <= FEAS_TOL))
        rows = np.concatenate([act, np.arange(m, m + meq)]).astype(int)
        rows = rows[_independent_rows(M[rows])] if rows.size else rows
        return x0, rows, kind

    def _solve(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome:
        import scipy.sparse as spa

        hs = self._hs
        BS = hs.HighsBasisStatus
        tb = time.perf_counter_ns()
        n, m, meq = qp.n_vars, qp.n_ineq, qp.n_eq
        setup = self._h is None or not self._hess.matches(qp) or n != self._n
        M = qp.G if meq == 0 else np.vstack([qp.G, qp.A])
        rows = m + meq
        inf = hs.kHighsInf
        lo = np.full(rows, -inf)
        up = np.empty(rows)
        up[:m] = qp.h
        if meq:
            lo[m:] = qp.b
            up[m:] = qp.b
        Ms = spa.csr_matrix(M)
        start = self._start(qp, M, previous, previous_qp)
        basis = solution = None
        if start is not None:
            x0, act, _kind = start
            row_status = [BS.kBasic] * rows
            for r in act:
                row_status[int(r)] = BS.kUpper
            free_cols = _complement_columns(M[act])
            col_status = [BS.kZero if f else BS.kBasic for f in free_cols]
            basis = hs.HighsBasis()
            basis.col_status = col_status
            basis.row_status = row_status
            basis.valid = True
            solution = hs.HighsSolution()
            solution.col_value = x0.tolist()
            solution.row_value = (M @ x0).tolist()
            solution.value_valid = True
        info: dict[str, Any] = {"setup": setup, "start": "cold" if start is None else start[2]}
        if start is not None:
            info["warm_active"] = int(start[1].size)
        t_upd = time.perf_counter_ns()
        if setup:
            self._h = self._new_model(qp)
            self._hess.store(qp, None)
            self._n = n
        h = self._h
        nrow = h.getNumRow()
        if nrow:
            h.deleteRows(nrow, np.arange(nrow, dtype=np.int32))
        h.addRows(
            rows, lo, up, Ms.nnz, Ms.indptr.astype(np.int32), Ms.indices.astype(np.int32), Ms.data
        )
        h.changeColsCost(n, np.arange(n, dtype=np.int32), np.asarray(qp.q, dtype=float))
        if start is None:
            h.clearSolver()
        else:
            h.setSolution(solution)  # before setBasis: setSolution invalidates the basis
            h.setBasis(basis)
        self._arm_time_limit(h)
        t0 = time.perf_counter_ns()
        h.run()
        t1 = time.perf_counter_ns()
        solve_ns = t1 - t0
        build_s = (t0 - tb) * 1e-9
        info["update_s"] = (t0 - t_upd) * 1e-9
        iters = int(h.getInfo().qp_iteration_count)
        status = h.getModelStatus()
        if status != hs.HighsModelStatus.kOptimal and start is not None:
            info["fallback"] = True
            info["hot_status"] = str(status)
            h.clearSolver()
            self._arm_time_limit(h)
            t0 = time.perf_counter_ns()
            h.run()
            t1 = time.perf_counter_ns()
            solve_ns += t1 - t0
            iters += int(h.getInfo().qp_iteration_count)
            status = h.getModelStatus()
        raw = str(status)
        info["raw_status"] = raw
        found = status == hs.HighsModelStatus.kOptimal
        sol = h.getSolution()
        x = np.array(sol.col_value, dtype=float)
        if not found:
            out = SolveOutcome.failure(_highs_status(raw), raw, solve_s=solve_ns * 1e-9)
            out.build_s, out.iterations, out.info = build_s, iters, info
            return out
        dual = -np.array(sol.row_dual, dtype=float)
        # read the row statuses once: each ``bas.row_status`` access converts the
        # whole list (pybind11), which indexed per row cost ~20 ms per window at m = 316
        row_status = h.getBasis().row_status
        active = (BS.kUpper, BS.kLower)
        ws = np.array([i for i in range(m) if row_status[i] in active], dtype=int)
        return SolveOutcome(
            x=x,
            y=dual[m:rows].copy(),
            z=dual[:m].copy(),
            status="optimal",
            found=True,
            solve_s=solve_ns * 1e-9,
            build_s=build_s,
            wall_s=math.nan,
            iterations=iters,
            active_set_changes=None,
            n_active=int(ws.size),
            working_set=ws,
            info=info,
        )


def _highs_status(raw: str) -> str:
    s = raw.lower()
    if "timelimit" in s:
        return "timeout"
    if "iterationlimit" in s:
        return "iteration_limit"
    if "infeasible" in s:
        return "infeasible"
    return classify_status(raw)


def make_adapter(variant: str, settings: dict[str, Any] | None = None) -> HighsHotAdapter:
    """Factory for the registry: ``HighsHotAdapter(variant, settings)``."""
    if variant != "hot":
        raise ValueError(f"walkqp.backends.highs provides the 'hot' variant only, got {variant!r}")
    return HighsHotAdapter(variant, settings)
