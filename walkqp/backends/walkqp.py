"""The home-grown solver as a benchmark backend: ``walkqp`` with four variants.

- ``cold``: W0 empty, U0 from the polygon midpoints (eq. 14 with no guess);
- ``guess``: the paper's hot start, W0 = the guess of Section III-C slid from
  the previous window's final working set, U0 placed on the guessed
  constraints (III-D); after a solve stopped by a limit, its working set (the
  estimate A_c-est of III-C) is what slides on;
- ``oracle``: W0 = the true optimal active set of the window (found by an
  untimed exact quadprog solve), U0 on it: the lower bound of any guess;
- ``floor``: not a QP solver but the floor of any primal method: one bare
  equality-constrained solve on the true active set with the precomputed
  inverse Hessian, ``x = xu - H^-1 C' (C H^-1 C')^-1 (C xu - d)`` with
  ``xu = -H^-1 g`` (what solving (12) s.t. (13) costs once the active set is
  known, Section III-C).  It is :func:`walkqp.solver.equality.solve_equality`, the
  very kernel the other variants' first iteration runs, so the ratio
  oracle / floor measures what the method adds to it (checking all rows and
  the multipliers), not a difference of implementation.

Every variant reuses what is precomputed once per sampling sequence
(``qp.precomputed``: the Cholesky factor L of the Hessian, L^-1, H^-1, and the
blocks ``Pzu H1^-1``, ``Pzu H1^-1 Pzu'`` of the structured solve).  On a
window with its row structure (``qp.structure``) the method runs compiled in
that structure (:mod:`walkqp.solver.compiled`, :mod:`walkqp.solver.structured`,
:mod:`walkqp.solver.feasible`; settings ``compiled`` / ``structured`` turn it
off), with the same statuses, iterations, working sets and iterates as the
Python method on the dense G.  The guess reads the tables of its pair of
layouts (:mod:`walkqp.solver.guessmap`, setting ``pair_maps``): found, or
built the first time a pair is met, before the clock (they depend on the
predefined plan only, as the frames do; a controller indexes them by its
window count, as the oracle variant's set is found before the clock too), and
applied to the working set inside it, in the same compiled call as the first
subproblem.
The timed region covers what an on-line controller would run: the guess, the
first subproblem on it and, only when that is not already optimal, the
feasible point and the rest of the primal method.  When the subproblem's
solution x_W is feasible and only a multiplier is negative, x_W is the
feasible point: every guessed row is active there, as III-D asks of U0, and
the method goes on from it (:func:`walkqp.solver.equality.first_iteration`);
eq. (14) builds U0 only when x_W violates a row.  The first step from any
feasible point on the guessed rows goes to the same subproblem solution, so
when that solution is optimal (feasible, multipliers >= 0) the point would
change nothing and is not built (:func:`walkqp.solver.equality.solve_working_set`).
If the initial point is infeasible (it cannot be for a well-formed window,
but a caller may pass anything) or the solver refuses it, the variant falls
back to a cold start and says so in the outcome's ``reason``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from walkqp.backends.budget import Budget, budget_settings
from walkqp.backends.contract import SolveOutcome
from walkqp.mpc.closedloop import quadprog_solver
from walkqp.mpc.qp import WindowQP
from walkqp.solver import (
    compiled,
    feasible,
    first_iteration,
    freestruct,
    guessmap,
    solve_active_set,
    solve_equality,
    structured,
)
from walkqp.solver.dependence import DEP_TOL
from walkqp.solver.hotstart import (
    feasible_point,
    free_feasible_point,
    guess_active_set,
    guess_free_steps,
)
from walkqp.solver.result import ActiveSetResult
from walkqp.solver.resume import resume, resume_scratch
from walkqp.solver.sampled import SampledRows

VARIANTS = ("cold", "guess", "oracle", "floor")
_PROFILES = {
    "high_accuracy": {"feas_tol": 1e-9, "dual_tol": 1e-10},
    "default": {"feas_tol": 1e-9, "dual_tol": 1e-10},
}


class HomegrownAdapter:
    """Adapter of :func:`walkqp.solver.activeset.solve_active_set` with the paper's hot start."""

    backend = "walkqp"

    def __init__(
        self,
        variant: str,
        settings: dict[str, Any] | None = None,
        settings_profile: str = "high_accuracy",
    ) -> None:
        if variant not in VARIANTS:
            raise ValueError(f"walkqp has no variant {variant!r} (valid: {', '.join(VARIANTS)})")
        self.variant = variant
        self.settings_profile = settings_profile
        opts = dict(_PROFILES.get(settings_profile, {}))
        opts.update(settings or {})
        self.max_iter = int(opts.pop("max_iter", 1000))
        #: read the constraints through qp.structure (G = E Pzu) instead of the dense G
        self.structured = bool(opts.pop("structured", True))
        self.time_limit = opts.pop("time_limit", None)
        self.options = opts
        self._feas_tol = float(opts.get("feas_tol", 1e-9))
        self._dual_tol = float(opts.get("dual_tol", 1e-10))
        # the relative distance under which a working row is dependent (walkqp.solver.dependence)
        self._dep_tol = float(opts.get("dep_tol", DEP_TOL))
        self._oracle: dict[int, np.ndarray] = {}
        #: the compiled first subproblem (:mod:`walkqp.solver.compiled`) on structured windows
        self.compiled = bool(opts.pop("compiled", True)) and self.structured
        self._fixed_ok: dict[int, tuple[np.ndarray, bool]] = {}
        #: the guess from per-pair tables (:mod:`walkqp.solver.guessmap`), else the rule loop
        self.pair_maps = bool(opts.pop("pair_maps", True))
        #: free-step windows: the first subproblem in their row structure (freestruct)
        self.free_structured = bool(opts.pop("free_structured", True))
        #: the fused guess's buffers (:func:`walkqp.solver.compiled.guess_scratch`)
        self._scratch = compiled.guess_scratch(0, 0)
        #: the resumed method's (:func:`walkqp.solver.resume.resume_scratch`), and their sizes
        self._resume_dims: tuple[int, int, int] | None = None
        self._resume_scratch: tuple[np.ndarray, ...] | None = None

    def _kernel_ok(self, qp: WindowQP) -> bool:
        """Whether the compiled kernel applies to ``qp``: structured rows, the block data,
        and equality rows (if any) that fix the leading jerks as (16c) does."""
        if not self.compiled or qp.structure is None or not compiled.supports(qp.precomputed):
            return False
        A = qp.A
        if A is None:
            return True
        hit = self._fixed_ok.get(id(A))
        if hit is None or hit[0] is not A:
            hit = (A, compiled.fixes_leading_jerks(A, qp.layout.n_fixed))
            if len(self._fixed_ok) > 64:
                self._fixed_ok.clear()
            self._fixed_ok[id(A)] = hit
        return hit[1]

    @staticmethod
    def _n_fixed(qp: WindowQP) -> int:
        return qp.layout.n_fixed if qp.A is not None else 0

    def _first(
        self, qp: WindowQP, rows: np.ndarray, check: bool
    ) -> tuple[ActiveSetResult | None, np.ndarray | None]:
        """The first subproblem on ``rows``, compiled, as :func:`first_iteration`: an optimal
        result or None, and x_W when it is a feasible start on ``rows`` (only a multiplier
        negative); with ``check=False`` the bare equality solve (None if singular)."""
        code, x, lam, z, obj = compiled.first_subproblem(
            qp.q, qp.h, qp.b, self._n_fixed(qp), qp.structure, qp.precomputed, rows,
            feas_tol=self._feas_tol, dual_tol=self._dual_tol, dep_tol=self._dep_tol, check=check,
        )  # fmt: skip
        return self._optimal(qp, code, x, lam, z, obj, rows), _start(code, x)

    @staticmethod
    def _optimal(
        qp: WindowQP, code: int, x, lam, z, obj: float, rows: np.ndarray, copy: bool = False
    ):  # noqa: ANN001
        """The kernel's answer as an optimal :class:`ActiveSetResult`, or None.

        ``copy``: ``lam`` is a scratch buffer, so y is copied out of it.
        """
        if code != compiled.OPTIMAL:
            if code == compiled.OUT_OF_RANGE:
                raise ValueError(f"working_set index out of range [0, {len(qp.h)})")
            return None
        p = 0 if qp.A is None else qp.A.shape[0]
        y = (lam[:p].copy() if copy else lam[:p]) if p else None
        return ActiveSetResult(x, y, z, obj, "optimal", rows, 1, 0, 0)

    def reset(self) -> None:
        self._oracle.clear()

    def _constraints(self, qp: WindowQP) -> Any:
        """G as the method reads it: :class:`SampledRows` over ``qp.structure``, or the dense G.

        The structured operator gives the same products and rows as the dense
        G (the same iterates), but ``G x`` is two triangular products
        ``Pzu [U^x, U^y]`` and a gather by the normals, and only the working
        rows are ever formed: the window's dense G is never read, so a window
        built with ``lazy_G`` never builds it.
        """
        st = qp.structure
        if not self.structured or st is None:
            return qp.G
        return SampledRows(st.Pzu, st.row_sample, st.normals)

    def prepare(self, qp: WindowQP) -> None:
        """What the reference variants know before they solve: ``oracle`` and ``floor``
        find the window's true active set (a quadprog solve, :meth:`_oracle_set`),
        which the harness runs outside the repeats' clock
        (:func:`walkqp.backends.harness.solve_repeats`).  Nothing for the other
        variants, which are controllers."""
        if self.variant in ("oracle", "floor"):
            self._oracle_set(qp)

    def _oracle_set(self, qp: WindowQP) -> np.ndarray:
        key = id(qp)
        if key not in self._oracle:
            ref = quadprog_solver(qp)
            self._oracle.clear()
            act = ref.active if ref.active is not None else ()
            self._oracle[key] = np.unique(np.asarray(act, dtype=np.intp))
        return self._oracle[key]

    def _floor(self, qp: WindowQP) -> SolveOutcome:
        """The bare equality-constrained solve on the true active set (eq. 13)."""
        wall0 = time.perf_counter_ns()
        act = self._oracle_set(qp)
        Hinv = _hess_inv(qp)
        kernel = self._kernel_ok(qp)
        t0 = time.perf_counter_ns()
        if kernel:
            res = self._first(qp, act, check=False)[0]
            sol = None if res is None else (res.x, None, None)
        else:
            sol = solve_equality(
                qp.q, self._constraints(qp), qp.h, qp.A, qp.b, act, Hinv, self._dep_tol
            )
        if sol is None:
            t1 = time.perf_counter_ns()
            return SolveOutcome.failure(
                "singular",
                "the reference active set has dependent rows: C H^-1 C' is not positive definite",
                solve_s=(t1 - t0) * 1e-9,
                wall_s=(t1 - wall0) * 1e-9,
            )
        if kernel:
            x, y, z = res.x, res.y, res.z
        else:
            x, lam, _ = sol
            p = qp.n_eq
            y = lam[:p] if p else None
            z = np.zeros(qp.n_ineq)
            z[act] = lam[p:]
        t1 = time.perf_counter_ns()
        return SolveOutcome(
            x=x, y=y, z=z, status="optimal", found=True,
            solve_s=(t1 - t0) * 1e-9, build_s=None, wall_s=(time.perf_counter_ns() - wall0) * 1e-9,
            iterations=1, active_set_changes=0, n_active=int(len(act)), working_set=np.asarray(act, dtype=int),
        )  # fmt: skip

    def solve(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome:
        if qp.layout.row_kind is not None:
            return self._solve_free(qp, previous, previous_qp)
        if self.variant == "floor":
            return self._floor(qp)
        wall0 = time.perf_counter_ns()
        geo = qp.geometry
        oracle = self._oracle_set(qp) if self.variant == "oracle" else None
        prev_ws = None
        if (
            self.variant == "guess"
            and previous is not None
            and previous_qp is not None
            and previous.working_set is not None
        ):
            prev_ws = np.ascontiguousarray(previous.working_set, dtype=np.intp)
        note = ""
        start = None  # x_W of the first subproblem, when it is a feasible start on the guess
        kernel = self._kernel_ok(qp)
        # the guess's tables depend on the two layouts only: a controller on a
        # predefined plan precomputes them (III-C) and indexes them by its window
        # count, so they are found (or, for a pair met the first time, built) before
        # the clock, as the oracle's set is; applying them to the working set is timed
        pm = (
            guessmap.pair_map(previous_qp, qp, geo)
            if prev_ws is not None and self.pair_maps
            else None
        )
        fused = prev_ws is not None and pm is not None and kernel and pm.kernel is not None
        if fused:
            # buffers of the window's size, kept from window to window (sized before the clock)
            n_fixed = self._n_fixed(qp)
            scratch = self._scratch
            if scratch[0].shape[0] < len(qp.h) or scratch[1].shape[0] < 2 * n_fixed + len(qp.h):
                scratch = self._scratch = compiled.guess_scratch(len(qp.h), n_fixed)
        resumable = kernel and structured.supports(qp.precomputed)
        if resumable:
            # the resumed method's work arrays, of this window's sizes (sized before the clock)
            dims = (qp.precomputed.Hinv_block.shape[0], len(qp.h), self._n_fixed(qp))
            if self._resume_dims != dims:
                self._resume_dims, self._resume_scratch = dims, resume_scratch(*dims)
        t0 = time.perf_counter_ns()
        res = None
        if prev_ws is not None:
            if fused:
                # the guess and its first subproblem in one compiled call
                code, x, lam, z, obj, rows = compiled.guess_first(
                    prev_ws, pm.kernel, qp.q, qp.h, qp.b, n_fixed, qp.structure, qp.precomputed,
                    feas_tol=self._feas_tol, dual_tol=self._dual_tol, dep_tol=self._dep_tol, scratch=scratch,
                )  # fmt: skip
                if code == compiled.OUT_OF_RANGE:
                    rows = guess_active_set(previous_qp, prev_ws, qp, geo)  # raises, as it says
                res = self._optimal(qp, code, x, lam, z, obj, rows, copy=True)
                if res is None:
                    start = _start(code, x)
                first_done = True
            else:
                rows = (
                    pm.guess(prev_ws)
                    if pm is not None
                    else guess_active_set(previous_qp, prev_ws, qp, geo)
                )
                first_done = False
        elif self.variant == "oracle":
            rows, first_done = oracle, False
        else:
            rows, first_done = np.zeros(0, dtype=np.intp), False
        kept = rows
        # the first subproblem on the guess: when it is optimal the feasible point
        # (III-D) would change nothing (see :func:`first_iteration`) and is not built
        G = None
        if first_done:
            pass
        elif kernel:
            res, start = self._first(qp, rows, check=True)
        else:
            G = self._constraints(qp)
            res, start = first_iteration(
                qp.q, G, qp.h, qp.A, qp.b, working_set=rows, hess_inv=_hess_inv(qp),
                feas_tol=self._feas_tol, dual_tol=self._dual_tol, dep_tol=self._dep_tol,
            )  # fmt: skip
        if res is None:
            # U0 on the guess: x_W when it is feasible with every guessed row active
            # (III-D asks no more of U0; the method's next step drops a row), else eq.
            # (14); with the kernel, U0 and the method in one compiled call
            done = (
                resume(
                    qp,
                    rows,
                    geo,
                    start,
                    max_iter=self.max_iter,
                    time_limit=self.time_limit,
                    scratch=self._resume_scratch,
                    **self.options,
                )  # fmt: skip
                if resumable
                else None
            )
            if done is not None:
                res, kept = done
            else:
                if start is not None:
                    x0, kept = start, rows
                else:
                    fp = feasible.feasible_point(qp, rows, geo) if kernel else None
                    x0, kept = feasible_point(qp, rows, geo) if fp is None else fp
                res = self._run(qp, x0, kept, G)
        if res.status == "infeasible_start" and len(kept):
            note = "fallback: the guessed initial point was infeasible, cold start"
            x0, kept = feasible_point(qp, np.zeros(0, dtype=np.intp), geo)
            res = self._run(qp, x0, kept, G)
        t1 = time.perf_counter_ns()
        if self.variant == "guess" and prev_ws is None:
            note = note or "no previous working set: cold start"
        if len(kept) < len(rows):
            note = (
                (note + "; " if note else "")
                + f"{len(rows) - len(kept)} guessed rows could not be active together at U0 and were dropped"
            )
        found = res.status == "optimal"
        return SolveOutcome(
            x=res.x,
            y=res.y,
            z=res.z,
            status=res.status,
            found=found,
            solve_s=(t1 - t0) * 1e-9,
            build_s=None,
            wall_s=(time.perf_counter_ns() - wall0) * 1e-9,
            iterations=res.iterations,
            active_set_changes=res.added + res.removed,
            n_active=int(len(res.working_set)),
            working_set=np.asarray(res.working_set, dtype=int),
            reason=note,
        )

    def _solve_free(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome:
        """A free-footstep window (:mod:`walkqp.mpc.freesteps`): structured first subproblem,
        the dense Python method only when the guessed set is not optimal.

        The guess is :func:`walkqp.solver.hotstart.guess_free_steps` (the sliding
        guess with the step rows).  Its first subproblem runs in the window's row
        structure (:func:`walkqp.solver.freestruct.solve_free_working_set`: the
        Schur complement ``C P^-1 C'`` and ``P^-1 C'`` from per-sequence tables of
        one axis, O(1) an entry and O(N) a row, every row checked through ``Pzu``;
        the dense G is never read, so a window built with ``lazy_G`` never forms
        it), with the tolerances of :func:`first_iteration`;
        when it is optimal the answer is final (one iteration, no change), refined
        once on the same factor.  Otherwise the dense method runs from the guess
        (:meth:`_free_dense`: :func:`first_iteration` on the dense G with the
        window's H^-1, x_W or :func:`walkqp.solver.hotstart.free_feasible_point`
        as the start, the primal method, :func:`_refine`), so statuses, working
        sets and results are those of the dense method.  Setting
        ``free_structured = False`` runs the dense method on every window.
        Timed as the other variants: the guess, the first subproblem and, when
        it is not optimal, the rest.  ``oracle``: the same on the true active set;
        ``floor``: the bare equality solve on it (the kernel without its tests),
        refined.  The refinement keeps the active rows to rounding: the
        multipliers of these windows reach 1e4, so they must hold to ~1e-14 for
        the duality gap to meet 1e-9.
        """
        wall0 = time.perf_counter_ns()
        oracle = self._oracle_set(qp) if self.variant in ("oracle", "floor") else None
        fast = self.free_structured and getattr(qp.precomputed, "ZD", None) is not None
        if self.variant == "floor":
            t0 = time.perf_counter_ns()
            if fast:
                fs = freestruct.solve_free_working_set(
                    qp, oracle, dep_tol=self._dep_tol, check=False
                )
                sol = None if fs.code != freestruct.OPTIMAL else (fs.x, fs.lam)
                refined = True
            else:
                sol = solve_equality(
                    qp.q, qp.G, qp.h, qp.A, qp.b, oracle, qp.precomputed.Hinv, self._dep_tol
                )
                refined = False
            if sol is None:
                t1 = time.perf_counter_ns()
                return SolveOutcome.failure(
                    "singular", "the reference active set has dependent rows",
                    solve_s=(t1 - t0) * 1e-9, wall_s=(t1 - wall0) * 1e-9,
                )  # fmt: skip
            x, zw = (sol[0], sol[1]) if refined else _refine(qp, sol[0], oracle)
            z = np.zeros(qp.n_ineq)
            z[oracle] = sol[1] if zw is None else zw
            t1 = time.perf_counter_ns()
            return SolveOutcome(
                x=x, y=None, z=z, status="optimal", found=True, solve_s=(t1 - t0) * 1e-9,
                build_s=None, wall_s=(time.perf_counter_ns() - wall0) * 1e-9, iterations=1,
                active_set_changes=0, n_active=int(len(oracle)),
                working_set=np.asarray(oracle, dtype=int),
            )  # fmt: skip
        prev_ws = prev_x = None
        if (
            self.variant == "guess"
            and previous is not None
            and previous_qp is not None
            and previous.working_set is not None
            and previous_qp.layout.row_kind is not None
        ):
            prev_ws = np.ascontiguousarray(previous.working_set, dtype=np.intp)
            prev_x = previous.x
        Hinv = qp.precomputed.Hinv
        t0 = time.perf_counter_ns()
        if prev_ws is not None:
            rows = guess_free_steps(previous_qp, prev_ws, qp)
        elif oracle is not None:
            rows = oracle
        else:
            rows = np.zeros(0, dtype=np.intp)
        res = None
        if fast:
            # the first subproblem in the row structure; when its set is optimal the
            # answer is final (refined in the kernel), else the dense method below
            fs = freestruct.solve_free_working_set(
                qp, rows, feas_tol=self._feas_tol, dual_tol=self._dual_tol, dep_tol=self._dep_tol
            )
            if fs.code == freestruct.OPTIMAL:
                res = ActiveSetResult(fs.x, None, fs.z, fs.obj, "optimal", rows, 1, 0, 0)
        kept = rows
        note = ""
        if res is None:
            res, x, z, kept, note = self._free_dense(qp, rows, Hinv, previous_qp, prev_x)
        else:
            x, z = res.x, res.z
        t1 = time.perf_counter_ns()
        if self.variant == "guess" and prev_ws is None:
            note = note or "no previous working set: cold start"
        if len(kept) < len(rows):
            note = (note + "; " if note else "") + (
                f"{len(rows) - len(kept)} guessed rows were not active at U0 and were dropped"
            )
        return SolveOutcome(
            x=x, y=res.y, z=z, status=res.status, found=res.status == "optimal",
            solve_s=(t1 - t0) * 1e-9, build_s=None, wall_s=(time.perf_counter_ns() - wall0) * 1e-9,
            iterations=res.iterations, active_set_changes=res.added + res.removed,
            n_active=int(len(res.working_set)), working_set=np.asarray(res.working_set, dtype=int),
            reason=note,
        )  # fmt: skip

    def _free_dense(
        self,
        qp: WindowQP,
        rows: np.ndarray,
        Hinv: np.ndarray,
        previous_qp: WindowQP | None,
        prev_x: np.ndarray | None,
    ) -> tuple[ActiveSetResult, np.ndarray, np.ndarray | None, np.ndarray, str]:
        """The dense Python method of a free-step window from the guess ``rows``: the first
        subproblem (:func:`first_iteration`), the feasible point when it is not optimal
        (:func:`free_feasible_point`, or x_W), the primal method and :func:`_refine`.

        Returns (result, x, z, kept rows, note)."""
        G = qp.G
        res, start = first_iteration(
            qp.q, G, qp.h, qp.A, qp.b, working_set=rows, hess_inv=Hinv,
            feas_tol=self._feas_tol, dual_tol=self._dual_tol, dep_tol=self._dep_tol,
        )  # fmt: skip
        kept = rows
        if res is None:
            if start is not None:
                x0 = start
            else:
                x0, kept = free_feasible_point(qp, rows, previous_qp, prev_x)
            res = self._run(qp, x0, kept, G)
        note = ""
        if res.status == "infeasible_start" and len(kept):
            note = "fallback: the guessed initial point was infeasible, cold start"
            x0, kept = free_feasible_point(qp, np.zeros(0, dtype=np.intp))
            res = self._run(qp, x0, kept, G)
        x, z = res.x, res.z
        if res.status == "optimal" and z is not None:
            ws = np.asarray(res.working_set, dtype=np.intp)
            x, zw = _refine(qp, x, ws)
            if zw is not None:
                z = np.zeros(qp.n_ineq)
                z[ws] = zw
        return res, x, z, kept, note

    def _run(self, qp: WindowQP, x0: np.ndarray, kept: np.ndarray, G: Any):
        """The primal active-set solve from ``x0`` and ``kept``, with the precomputed factors.

        Compiled in the window's structure (:func:`walkqp.solver.structured.solve_structured`)
        when the kernel applies, else :func:`solve_active_set` on G (dense or sampled).
        """
        if G is None or (self._kernel_ok(qp) and structured.supports(qp.precomputed)):
            return structured.solve_structured(
                qp.q, qp.h, qp.b, qp.layout.n_fixed if qp.A is not None else 0, qp.structure,
                qp.precomputed, x0=x0, working_set=kept, max_iter=self.max_iter,
                time_limit=self.time_limit, G=G, chol=qp.chol, chol_inv=qp.precomputed.chol_inv,
                A=qp.A, **self.options,
            )  # fmt: skip
        return solve_active_set(
            None, qp.q, G, qp.h, qp.A, qp.b, x0=x0, working_set=kept, chol=qp.chol,
            chol_inv=qp.precomputed.chol_inv, max_iter=self.max_iter, time_limit=self.time_limit, **self.options,
        )  # fmt: skip

    def commit(self, qp: WindowQP, outcome: SolveOutcome) -> None:
        """Nothing to keep: the guess reads the previous outcome's working set."""


def _refine(qp: WindowQP, x: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """One step of iterative refinement of (x, z) on the active ``rows`` (C x = d).

    ``x + H^-1 C' (C H^-1 C')^-1 (d - C x)`` (the closest point, in the H norm, on
    the active rows), then the multipliers of the rows that fit stationarity best,
    ``z_W = argmin |P x + q + C' z_W|`` (least squares).  Returns x and z_W (None
    when the rows are dependent: then x and the solver's z are kept).
    """
    if len(rows) == 0:
        return x, np.zeros(0)
    C = qp.G[rows]
    r = qp.h[rows] - C @ x
    HC = qp.precomputed.Hinv @ C.T
    try:
        x = x + HC @ np.linalg.solve(C @ HC, r)
    except np.linalg.LinAlgError:
        return x, None
    # least squares by QR/SVD, not the normal equations: the ZMP rows (norm ~1e-3 in U)
    # and the step rows (norm 1) make C C' too ill-conditioned to square
    zw = np.linalg.lstsq(C.T, -(qp.P @ x + qp.q), rcond=None)[0]
    return x, zw


def _start(code: int, x: np.ndarray) -> np.ndarray | None:
    """x_W as a start when the kernel's only objection was a negative multiplier."""
    return x if code == compiled.NEGATIVE else None


def _hess_inv(qp: WindowQP) -> np.ndarray:
    """H^-1 as the equality kernel takes it: the (N, N) block of blockdiag(H1^-1, H1^-1).

    Falls back to the dense (2N, 2N) inverse for data without the block.
    """
    pre = qp.precomputed
    block = getattr(pre, "Hinv_block", None)
    return block if block is not None else pre.Hinv


def make_adapter(variant: str, settings: dict[str, Any] | None = None) -> HomegrownAdapter:
    """Factory registered as backend ``walkqp`` (see :mod:`walkqp.backends`).

    ``settings`` may hold ``settings_profile``, ``time_limit`` and ``budget``
    (the registry's reserved keys), ``max_iter`` and the solver tolerances
    ``feas_tol``, ``dual_tol``, ``dep_tol``.  A budget sets ``max_iter`` = K
    (iterations) or lowers ``time_limit`` to T (time): stopped by it, the
    solver returns its current iterate, feasible by construction (III-D), with
    status ``iteration_limit`` / ``time_limit`` and its working set, the
    estimate the ``guess`` variant slides on to the next window (III-C).
    """
    opts = dict(settings or {})
    profile = opts.pop("settings_profile", None) or "high_accuracy"
    budget = opts.pop("budget", None)
    native = budget_settings("walkqp", budget) if isinstance(budget, Budget) else {}
    if "time_limit" in native:
        t = native.pop("time_limit")
        opts["time_limit"] = t if opts.get("time_limit") is None else min(opts["time_limit"], t)
    opts.update(native)
    if opts.get("time_limit") is None:
        opts.pop("time_limit", None)
    return HomegrownAdapter(variant, opts, profile)
