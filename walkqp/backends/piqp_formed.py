"""PIQP ``hot`` on a formed window (sparse or partially condensed): ``piqp.SparseSolver`` reused.

PIQP's sparse solver factors the KKT system with a sparse LDL' whose
ordering and symbolic analysis ``setup`` computes; ``update`` keeps them
when the sparsity pattern is unchanged.  A formed window's pattern changes
with its rows, so the polygon rows go to a fixed row space per sequence
(:mod:`walkqp.backends.osqp_formed`'s slots: ``p_max`` rows per sample with
the columns of z_{k+1}; an unused slot is a zero row with ``h_u = 1``, never
active, as the dense hot adapter pads), and the equality rows (the form's
dynamics and fixed jerks) are the form's A, whose pattern depends on the
sequence and the number of fixed jerks only.  One solver is kept per
(sequence, n_fixed): fast sampling's four sub-steps each reuse their own.
As in the dense hot adapter (:mod:`walkqp.backends.piqp`), PIQP 0.7 takes no
starting point: hot is the reuse of the setup (ordering, symbolic factor,
workspace), not a warm start.  ``solve_s`` is ``solve()``; the update (or
setup) and the slot scatter go to ``build_s``.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import scipy.sparse as spa

from walkqp.backends.contract import SolveOutcome
from walkqp.backends.osqp_formed import _Space
from walkqp.backends.qpsolvers import classify_status

#: Upper bound of an unused slot (a zero row: ``0 <= 1`` never binds).
PAD_BOUND = 1.0


class FormedPiqp:
    """The persistent solvers of :class:`walkqp.backends.piqp.PiqpHotAdapter` on formed windows."""

    #: solvers kept (one per sequence and number of fixed jerks)
    KEEP = 8

    def __init__(self, piqp: Any, configure: Any) -> None:
        self._piqp = piqp
        self._configure = configure  # sets the adapter's settings on a new solver
        self.reset()

    def reset(self) -> None:
        self._solvers: dict[tuple, tuple[Any, _Space]] = {}

    def solve(self, qp: Any) -> SolveOutcome:
        tb = time.perf_counter_ns()
        lay = qp.layout
        p_max = int(np.asarray(lay.rows_per_sample).max(initial=0))
        key = (qp.sampling_id, qp.formulation, qp.n_vars, qp.n_eq, int(lay.n_fixed))
        hit = self._solvers.get(key)
        setup = hit is None or not hit[1].matches(qp, max(p_max, hit[1].p_max), 0)
        info: dict[str, Any] = {"setup": setup, "formulation": qp.formulation}
        if setup:
            p_max = max(p_max, hit[1].p_max) if hit is not None else p_max
            space = _Space(qp, p_max, 0, equalities=False)
        else:
            space = hit[1]
        _, u, Ax, slot = space.vectors(qp)
        G = space.A.copy()
        G.data = Ax
        hu = np.minimum(u, PAD_BOUND)
        hu[slot] = qp.h
        c = np.array(qp.q, dtype=float, copy=True)
        A = None if qp.A is None else spa.csc_matrix(qp.A)
        b = None if qp.b is None else np.array(qp.b, dtype=float, copy=True)
        t_upd = time.perf_counter_ns()
        if setup:
            s = self._configure(self._piqp.SparseSolver())
            s.setup(spa.csc_matrix(qp.P), c, A, b, G, None, hu)
            if len(self._solvers) >= self.KEEP:
                del self._solvers[next(iter(self._solvers))]
            self._solvers[key] = (s, space)
        else:
            s = hit[0]
            if A is not None:
                s.update(c=c, b=b, G=G, h_u=hu)
            else:
                s.update(c=c, G=G, h_u=hu)
        t0 = time.perf_counter_ns()
        status = s.solve()
        t1 = time.perf_counter_ns()
        info["update_s"] = (t0 - t_upd) * 1e-9
        info["solve_only_s"] = (t1 - t0) * 1e-9
        res = s.result
        raw = str(status)
        info["raw_status"] = raw
        found = status == self._piqp.PIQP_SOLVED
        iters = int(res.info.iter)
        build_s = (t0 - tb) * 1e-9
        if not found:
            out = SolveOutcome.failure(classify_status(raw), raw, solve_s=(t1 - t0) * 1e-9)
            out.build_s, out.iterations, out.info = build_s, iters, info
            return out
        return SolveOutcome(
            x=np.array(res.x, dtype=float, copy=True),
            y=np.array(res.y, dtype=float, copy=True) if A is not None else np.zeros(0),
            z=np.array(res.z_u, dtype=float, copy=True)[slot],
            status="optimal",
            found=True,
            solve_s=(t1 - t0) * 1e-9,
            build_s=build_s,
            wall_s=math.nan,
            iterations=iters,
            active_set_changes=None,
            n_active=None,
            working_set=None,
            info=info,
        )
