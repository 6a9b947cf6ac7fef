"""OSQP ``hot`` on a formed window (sparse or partially condensed, :mod:`walkqp.mpc.forms`).

A persistent ``osqp.OSQP`` whose constraint matrix has a fixed row space per
sampling sequence, so one setup serves every window of the sequence:

* ``slots``: ``p_max`` rows per sample k (the most edges a support polygon of
  the run has), each with the columns of the ZMP z_{k+1} in w on both axes
  (``StageLift.row_pattern``, 4 columns in the sparse form).  Polygon row r
  of a window (sample k_r, edge e_r) sits in slot ``k_r p_max + e_r`` with
  ``u = h_r``; the slots no row uses have ``l = -inf, u = inf``.
* ``fixed``: 2 F rows selecting u^x_j and u^y_j (j < F, fast sampling's
  fixed jerks, eq. 16c), ``l = u`` = the jerk where the window fixes it,
  free otherwise.
* the dynamics rows of the form (its A without the fixed-jerk rows), the
  same for every window of the sequence, ``l = u = b``.

Per window: ``update(q, l, u, Ax)`` with the polygon rows' values scattered
into the slots (numeric refactorisation only) and ``warm_start(x, y)`` from
the previous solution shifted one sample and lifted into the form
(:func:`walkqp.backends.warmstart.shift_primal`) and the shifted polygon
multipliers.  A new sampling sequence (its P and dynamics), a polygon with
more edges or more fixed jerks set up again (``info["setup"]``).  Timing
split as the condensed hot adapter: ``solve_s`` is ``solve()``, the update
and warm start go to ``build_s``.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import scipy.sparse as spa

from walkqp.backends.contract import SolveOutcome
from walkqp.backends.qpsolvers import classify_status
from walkqp.backends.warmstart import _ShiftCache, _warm_duals, shift_primal


class _Space:
    """The row space of one setup: slots, fixed-jerk rows, dynamics rows, and the data map."""

    def __init__(self, qp: Any, p_max: int, f_cap: int, equalities: bool = True) -> None:
        st = qp.precomputed
        pat = st.row_pattern
        N, n = st.N, qp.n_vars
        nf = int(qp.layout.n_fixed)
        A = qp.A if equalities else None
        meq = 0 if A is None else A.shape[0]
        dyn = None if A is None or meq == 2 * nf else spa.csr_matrix(A[: meq - 2 * nf])
        self.key = (qp.sampling_id, qp.formulation, n, p_max, f_cap, qp.P.nnz, self._dyn_nnz(qp))
        self.p_max, self.f_cap, self.N, self.n = p_max, f_cap, N, n
        self.n_slots = N * p_max
        self.n_dyn = 0 if dyn is None else dyn.shape[0]
        self.rows = self.n_slots + 2 * f_cap + self.n_dyn
        # CSR of the whole row space: slot rows (the sample's pattern), fixed rows, dynamics
        counts = np.diff(pat.indptr)
        slot_k = np.repeat(np.arange(N), p_max)
        slot_len = counts[slot_k]
        self.slot_ptr = np.concatenate(([0], np.cumsum(slot_len)))
        self.slot_of_pos = np.repeat(np.arange(self.n_slots), slot_len)
        cols = [pat.indices[pat.indptr[k] : pat.indptr[k + 1]] for k in slot_k]
        vals = [pat.data[pat.indptr[k] : pat.indptr[k + 1]] for k in slot_k]
        u_index = qp.u_index
        j = np.arange(f_cap)
        cols += [u_index[j], u_index[N + j]]
        vals += [np.ones(f_cap), np.ones(f_cap)]
        indptr = [self.slot_ptr, self.slot_ptr[-1] + 1 + np.arange(2 * f_cap)]
        if dyn is not None:
            cols.append(dyn.indices)
            vals.append(dyn.data)
            indptr.append(self.slot_ptr[-1] + 2 * f_cap + dyn.indptr[1:])
        data = np.concatenate(vals)
        csr = spa.csr_matrix(
            (np.arange(data.shape[0], dtype=float), np.concatenate(cols), np.concatenate(indptr)),
            shape=(self.rows, n),
        )
        csc = csr.tocsc()
        self.perm = csc.data.astype(np.intp)  # CSC position -> CSR flat position
        self.flat = data  # the values in CSR order (unused slots keep their last values)
        self.A = spa.csc_matrix((data[self.perm], csc.indices, csc.indptr), shape=csc.shape)
        # rank of column c in the pattern of sample k
        self.rank = np.full((N, n), -1, dtype=np.intp)
        for k in range(N):
            c = pat.indices[pat.indptr[k] : pat.indptr[k + 1]]
            self.rank[k, c] = np.arange(c.shape[0])
        self.dyn_b = slice(meq - 2 * nf - self.n_dyn, meq - 2 * nf) if dyn is not None else None

    @staticmethod
    def _dyn_nnz(qp: Any) -> int:
        """Nonzeros of the dynamics rows (A less its 2 n_fixed fixed-jerk rows, one entry each)."""
        return 0 if qp.A is None else int(qp.A.nnz) - 2 * int(qp.layout.n_fixed)

    def matches(self, qp: Any, p_max: int, f_cap: int) -> bool:
        """The same sequence and form (P and dynamics: every window of a sequence shares them)."""
        key = (qp.sampling_id, qp.formulation, qp.n_vars, p_max, f_cap, qp.P.nnz)
        return self.key == (*key, self._dyn_nnz(qp))

    def vectors(self, qp: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(l, u, Ax, slot of each polygon row) of window ``qp`` (the slots' unused values zero)."""
        lay = qp.layout
        slot = np.asarray(lay.row_sample) * self.p_max + np.asarray(lay.row_edge)
        G = spa.csr_matrix(qp.G)
        entry_row = np.repeat(np.arange(G.shape[0]), np.diff(G.indptr))
        k = np.asarray(lay.row_sample)[entry_row]
        pos = self.slot_ptr[slot[entry_row]] + self.rank[k, G.indices]
        if np.any(self.rank[k, G.indices] < 0):
            raise ValueError("a polygon row has an entry outside its sample's pattern")
        used = np.zeros(self.n_slots, dtype=bool)
        used[slot] = True
        head = self.flat[: self.slot_ptr[-1]]  # a view: the slot rows' values
        head[used[self.slot_of_pos]] = 0.0  # a row's zeros (a normal along an axis) are not in G
        self.flat[pos] = G.data
        l = np.full(self.rows, -np.inf)
        u = np.full(self.rows, np.inf)
        u[slot] = qp.h
        nf = int(lay.n_fixed) if self.f_cap else 0  # no fixed-jerk rows in a slots-only space
        if nf:
            f0 = self.n_slots
            vals = qp.b[qp.n_eq - 2 * nf :]
            for a in range(2):
                rows = f0 + a * self.f_cap + np.arange(nf)
                l[rows] = u[rows] = vals[a * nf : (a + 1) * nf]
        if self.n_dyn:
            d0 = self.n_slots + 2 * self.f_cap
            l[d0:] = u[d0:] = qp.b[self.dyn_b]
        return l, u, self.flat[self.perm], slot


class FormedOsqp:
    """The persistent solver of :class:`walkqp.backends.osqp.OsqpHotAdapter` on formed windows."""

    def __init__(self, osqp: Any, kwargs: dict[str, Any]) -> None:
        self._osqp = osqp
        self.kwargs = kwargs
        self._cache = _ShiftCache()
        self.reset()

    def reset(self) -> None:
        self.solver: Any = None
        self.space: _Space | None = None
        self.rho: float | None = None
        self._cache.clear()

    def current_rho(self) -> float | None:
        try:
            return float(self.solver._solver.get_settings().rho)
        except Exception:  # noqa: BLE001 - private API of osqp 1.x
            return None

    def solve(self, qp: Any, previous: Any, previous_qp: Any) -> SolveOutcome:
        tb = time.perf_counter_ns()
        lay = qp.layout
        rps = np.asarray(lay.rows_per_sample)
        p_max = max(int(rps.max(initial=0)), self.space.p_max if self.space else 0)
        f_cap = max(int(lay.n_fixed), self.space.f_cap if self.space else 0)
        setup = (
            self.solver is None or self.space is None or not self.space.matches(qp, p_max, f_cap)
        )
        info: dict[str, Any] = {"setup": setup, "formulation": qp.formulation}
        if setup:
            self.space = _Space(qp, p_max, f_cap)
        sp = self.space
        l, u, Ax, slot = sp.vectors(qp)
        q = np.array(qp.q, dtype=float, copy=True)
        x0 = shift_primal(qp, previous, previous_qp)
        z0, y0 = _warm_duals(qp, previous, previous_qp, self._cache)
        y = np.zeros(sp.rows)
        y[slot] = z0
        if y0.shape[0] == qp.n_eq and sp.n_dyn:
            y[sp.n_slots + 2 * sp.f_cap :] = y0[sp.dyn_b]
        if x0 is None:
            x0 = np.zeros(qp.n_vars)
            y[:] = 0.0
        restore_ns = 0
        if setup:
            t_setup = time.perf_counter_ns()
            solver = self._osqp.OSQP()
            A = sp.A.copy()
            A.data = Ax
            solver.setup(P=spa.triu(qp.P, format="csc"), q=q, A=A, l=l, u=u, **self.kwargs)
            self.solver = solver
            self.rho = self.current_rho()
            info["setup_s"] = (time.perf_counter_ns() - t_setup) * 1e-9
            info["rows"] = sp.rows
            t_upd = time.perf_counter_ns()
            self.solver.warm_start(x=x0, y=y)
        else:
            if self.rho is not None and self.current_rho() != self.rho:
                t_rho = time.perf_counter_ns()
                self.solver.update_settings(rho=self.rho)
                restore_ns = time.perf_counter_ns() - t_rho
                info["rho_restore_s"] = restore_ns * 1e-9
            t_upd = time.perf_counter_ns()
            self.solver.update(q=q, l=l, u=u, Ax=Ax)
            self.solver.warm_start(x=x0, y=y)
        t0 = time.perf_counter_ns()
        res = self.solver.solve(raise_error=False)
        t1 = time.perf_counter_ns()
        info["update_s"] = (t0 - t_upd) * 1e-9
        info["solve_only_s"] = (t1 - t0) * 1e-9
        info["warm_started"] = bool(np.any(x0) or np.any(y))
        found = res.info.status_val == self._osqp.SolverStatus.OSQP_SOLVED
        raw = str(res.info.status)
        info["raw_status"] = raw
        x = np.array(res.x, dtype=float, copy=True)
        yy = np.array(res.y, dtype=float, copy=True)
        y_eq = np.zeros(qp.n_eq)
        if sp.n_dyn:
            y_eq[sp.dyn_b] = yy[sp.n_slots + 2 * sp.f_cap :]
        nf = int(lay.n_fixed)
        for a in range(2):
            rows = sp.n_slots + a * sp.f_cap + np.arange(nf)
            y_eq[qp.n_eq - 2 * nf + a * nf : qp.n_eq - 2 * nf + (a + 1) * nf] = yy[rows]
        return SolveOutcome(
            x=x if found else (x if np.all(np.isfinite(x)) else None),
            y=y_eq,
            z=yy[slot].copy(),
            status="optimal" if found else classify_status(raw),
            found=found,
            solve_s=(t1 - t0) * 1e-9,
            build_s=(t0 - tb - restore_ns) * 1e-9,
            wall_s=math.nan,
            iterations=int(res.info.iter),
            active_set_changes=None,
            n_active=None,
            working_set=None,
            reason="" if found else raw,
            info=info,
        )

    def commit(self) -> None:
        if self.solver is not None:
            self.rho = self.current_rho()
