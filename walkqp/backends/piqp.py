"""PIQP ``hot`` adapter: one ``piqp.DenseSolver`` per sequence, ``update`` per window.

PIQP (Schwan, Jiang, Kuhn, Jones) is a proximal interior-point method.  Its
``cold`` variant (qpsolvers) builds a ``DenseSolver`` and calls ``setup``
(allocation of the dense KKT workspace, Ruiz preconditioning of the data) for
every window, then ``solve``.

What ``hot`` means here
-----------------------
An interior-point method has no working set to carry over and PIQP 0.7 takes
no primal or dual starting point: ``solve`` always starts from its own
initial point.  What *can* be reused across windows is the solver object:
``setup`` once per sampling sequence and row capacity, then ``update(c=...,
G=..., h_u=...[, A=..., b=...])`` per window, which keeps the allocated
workspace.  ``P`` is constant per sequence and is not passed again.  So
"hot" is setup reuse only, no warm start.  The adapter option
``preconditioner_reuse`` (PIQP setting ``preconditioner_reuse_on_update``)
would also keep the preconditioner; it is off by default because it breaks
repeatability: the kept preconditioner depends on the previous ``update``
call, and two repeats of one window then took 12 and 13 iterations (``fast``,
window 37).

Fixed dimensions: ``G`` has ``capacity`` rows (the first window's rows plus
``row_margin``, default ``max(16, 10%)``, as the other hot adapters), padding
rows are zero with ``h_u = +inf`` (PIQP drops infinite bounds); the equality
block has exactly ``n_eq`` rows, and a window with another ``n_eq``, more
rows than the capacity or a new ``P`` is set up again (``info["setup"]``).

Timings mirror the qpsolvers split of the cold variant (``setup`` in
``build_s``, ``solve`` in ``solve_s``): ``solve_s`` is ``perf_counter_ns``
around ``solve()`` only; ``update()`` (or ``setup()`` on setup windows) and
the padding go to ``build_s`` (``info``: ``update_s``, ``solve_only_s``).

On a formed window (``sparse``, ``partial:M``) hot reuses a
``piqp.SparseSolver`` per sequence instead (:mod:`walkqp.backends.piqp_formed`).

Repeatability: PIQP's ``solve`` starts from its own initial point whatever
the previous call did, and ``update`` overwrites every window-dependent
array, so repeats are independent.

Evidence, measured with::

    walkqp-bench --scenario all --solvers hotcold --settings high_accuracy \
        --repeat 3 --windows 100:200 --no-progress

``solvers/hotcold.toml`` holds highs, piqp and gurobi, each
``[cold, hot]`` (one run, variants side by side, windows 100-199 of every
built-in scenario).  Ratio of the median ``solve_s`` hot / cold:
nominal 0.97, perturbed 1.07, variable 1.10,
variable-perturbed 1.14, fast 1.01 (medians of the per-window ratios: 1.03,
1.05, 1.11, 1.12, 1.04; an earlier run of the same set gave 1.09-1.27); the
same iteration counts (median 11-12); ``build_s`` about equal (nominal
1.31 ms hot, 1.57 ms cold).  Hot does NOT help
PIQP: a solve is 11-12 dense KKT factorizations of the 150-variable system
from PIQP's own initial point, which setup reuse does not shorten; the
padding rows (~5 % more rows in ``G``) make each iteration slightly dearer,
and ``update`` redoes the preconditioning that ``setup`` would (without
``preconditioner_reuse``).  The variant is kept as the measured evidence.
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
from walkqp.mpc.qp import WindowQP

__all__ = ["PiqpHotAdapter", "PAD_BOUND", "make_adapter"]

#: Upper bound of the zero padding rows (``0 <= PAD_BOUND``: never active).
#: Not ``inf``: PIQP prints a warning on every setup/update with infinite
#: rows (it then zeroes them itself).
PAD_BOUND = 1.0


class PiqpHotAdapter(BaseAdapter):
    """Persistent ``piqp.DenseSolver``: setup once, ``update`` per window."""

    adapter_keys = ("row_margin", "preconditioner_reuse")

    def __init__(self, variant: str = "hot", settings: dict[str, Any] | None = None) -> None:
        super().__init__("piqp", variant, settings)
        import piqp

        self._piqp = piqp
        self._reuse = bool(self.adapter_options.get("preconditioner_reuse", False))
        self.reset()

    def reset(self) -> None:
        self._formed: Any = None
        self._solver: Any = None
        self._hess = _HessianCache()
        self._cap = 0
        self._meq = -1

    def _new_solver(self) -> Any:
        return self._configure(self._piqp.DenseSolver())

    def _configure(self, s: Any) -> Any:
        """``s`` (a dense or sparse PIQP solver) with this adapter's settings."""
        for key, val in self.solver_kwargs.items():
            if key == "verbose":
                continue
            if not hasattr(s.settings, key):
                raise ValueError(f"unknown PIQP setting {key!r}")
            setattr(s.settings, key, val)
        s.settings.verbose = False
        s.settings.preconditioner_reuse_on_update = self._reuse
        return s

    def _solve(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome:
        piqp = self._piqp
        if getattr(qp, "formulation", "condensed") != "condensed":
            if self._formed is None:
                from walkqp.backends.piqp_formed import FormedPiqp

                self._formed = FormedPiqp(piqp, self._configure)
            return self._formed.solve(qp)
        tb = time.perf_counter_ns()
        n, m, meq = qp.n_vars, qp.n_ineq, qp.n_eq
        setup = (
            self._solver is None or not self._hess.matches(qp) or m > self._cap or meq != self._meq
        )
        cap = _capacity(m, self.adapter_options.get("row_margin")) if setup else self._cap
        G = np.zeros((cap, n), order="F")
        G[:m] = qp.G
        hu = np.full(cap, PAD_BOUND)
        hu[:m] = qp.h
        c = np.array(qp.q, dtype=float, copy=True)
        A = np.asfortranarray(qp.A, dtype=float) if meq else None
        b = np.array(qp.b, dtype=float, copy=True) if meq else None
        info: dict[str, Any] = {"setup": setup, "capacity": cap}
        t_upd = time.perf_counter_ns()
        if setup:
            s = self._new_solver()
            s.setup(np.asfortranarray(qp.P, dtype=float), c, A, b, G, None, hu)
            self._solver, self._cap, self._meq = s, cap, meq
            self._hess.store(qp, None)
        elif meq:
            self._solver.update(c=c, A=A, b=b, G=G, h_u=hu)
        else:
            self._solver.update(c=c, G=G, h_u=hu)
        t0 = time.perf_counter_ns()
        status = self._solver.solve()
        t1 = time.perf_counter_ns()
        info["update_s"] = (t0 - t_upd) * 1e-9
        info["solve_only_s"] = (t1 - t0) * 1e-9
        res = self._solver.result
        raw = str(status)
        info["raw_status"] = raw
        found = status == piqp.PIQP_SOLVED
        iters = int(res.info.iter)
        build_s = (t0 - tb) * 1e-9
        if not found:
            out = SolveOutcome.failure(classify_status(raw), raw, solve_s=(t1 - t0) * 1e-9)
            out.build_s, out.iterations, out.info = build_s, iters, info
            return out
        return SolveOutcome(
            x=np.array(res.x, dtype=float, copy=True),
            y=np.array(res.y, dtype=float, copy=True) if meq else np.zeros(0),
            z=np.array(res.z_u, dtype=float, copy=True)[:m],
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


def make_adapter(variant: str, settings: dict[str, Any] | None = None) -> PiqpHotAdapter:
    """Factory for the registry: ``PiqpHotAdapter(variant, settings)``."""
    if variant != "hot":
        raise ValueError(f"walkqp.backends.piqp provides the 'hot' variant only, got {variant!r}")
    return PiqpHotAdapter(variant, settings)
