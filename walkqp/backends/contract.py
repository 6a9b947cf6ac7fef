"""The adapter contract: what every backend hands the runner.

Every window QP produced by the walking controller (:class:`walkqp.mpc.qp.WindowQP`)
is handed to *adapters*.  An adapter wraps one QP backend in one *variant*:

``cold``
    Solve every window from scratch, through :func:`qpsolvers.solve_problem`.
``warm``
    Same qpsolvers call, with ``initvals`` = the previous window's solution
    shifted by one sample.  Registered only for backends whose qpsolvers
    wrapper really forwards ``initvals`` to the solver (see
    :data:`WARM_START_EVIDENCE`).
``hot``
    A *native*, persistent solver object kept across the windows of a
    sequence: it reuses factorizations (of the constant Hessian) and/or the
    working set / iterates across windows.  In Ferreau et al.'s vocabulary,
    *warm* starts from the previous solution, *hot* also reuses factorizations
    or the working set.

Adapter contract
----------------
An adapter is any object with the attributes ``backend``, ``variant`` and
``settings_profile`` (strings) and the three methods::

    reset() -> None
        Start of a new sequence: drop every piece of persistent state.
    solve(qp, previous, previous_qp) -> SolveOutcome
        Solve ``qp``.  ``previous`` is the outcome committed for the previous
        window (``None`` at the start of a sequence) and ``previous_qp`` its
        problem.  The runner calls ``solve`` R times per window with the same
        ``previous`` (to take the median and min of ``solve_s``), so ``solve``
        must be REPEATABLE: every call restores the warm-start data from
        ``previous`` (and any solver parameter the solver adapts internally)
        before solving, so that repeat 2 never starts from repeat 1's answer.
        Exceptions must be caught and reported as ``status="error"`` with
        the text in ``reason``; a non-finite ``x`` is reported as
        ``status="non_finite"``; ``found`` is False in both cases.
    commit(qp, outcome) -> None
        ``outcome`` is the one carried over to the next window.

User-defined backends
---------------------
A solver-set TOML may name a Python callable ``"package.module:function"``
instead of a registered backend.  :func:`make_adapter` imports it and calls
``function(variant, settings)`` where ``settings`` is a plain dict holding the
TOML's extra settings plus two reserved keys, ``settings_profile`` (``"default"``,
``"high_accuracy"``, ...) and ``time_limit`` (seconds or ``None``).  The
callable must return an adapter as above.  The same callable can be made
available under a short name with ``register(backend, variant, "pkg.mod:fn")``.
Adapters may derive from :class:`BaseAdapter`, which implements the
catch-everything / NaN-check / ``wall_s`` part of the contract around a
``_solve`` method.

Timings
-------
The runner does not rely on them alone: it times every ``solve`` call itself
(``harness_s``, :mod:`walkqp.backends.harness`) and applies time limits to
the slower clock.  ``wall_s`` is the whole adapter call.  ``solve_s`` is measured with
``perf_counter`` around the solver call only and ``build_s`` is the problem
build / conversion time:

* qpsolvers adapters (``cold``/``warm``): ``solve_s`` and ``build_s`` are
  qpsolvers' ``Solution.solve_time`` and ``Solution.build_time``.  What the
  wrapper counts as "solve" differs per backend: e.g. OSQP's and HiGHS'
  ``setup``/``passModel`` (OSQP's setup includes scaling and the KKT
  factorization) fall in ``build_s``, ProxQP's and DAQP's one-shot functions
  (setup + solve) in ``solve_s``.  The pyqpmad wrapper reports no times; its
  ``solve_s`` is the wall time of the whole wrapper call (conversions
  included), flagged by ``info["solve_s_source"] == "wrapper_wall"``.
* native ``hot`` adapters mirror the qpsolvers split of the same backend so
  that cold and hot ``solve_s`` are comparable: OSQP ``solve_s`` = ``solve()``
  only, its ``update()`` + ``warm_start()`` going to ``build_s``; ProxQP and
  DAQP ``solve_s`` = ``update()`` + ``solve()``; quadprog ``solve_qp`` and
  qpmad ``solve``.  ``build_s`` of hot adapters also counts the Python-side
  padding and, on the windows where it happens, the (re)setup of the solver
  (``info["setup"] is True`` on those windows).  ``info`` holds the finer
  split (``update_s``, ``solve_only_s``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from walkqp.mpc.qp import WindowQP

#: Status of an outcome whose x has NaN/inf entries (CSV-safe name).
STATUS_NAN = "non_finite"  # not "nan": CSV readers would parse that as a missing value


#: Multiplier threshold (relative to ``max(1, max z)``) above which an
#: inequality counts as active for solvers that expose no working set.
ACTIVE_TOL = 1e-6


@dataclass
class SolveOutcome:
    """Result of one adapter call, in qpsolvers' sign conventions.

    Attributes
    ----------
    x, y, z : primal solution, equality multipliers, inequality multipliers
        (``z >= 0``, ``z_i > 0`` on active rows of ``G x <= h``), or ``None``.
    status : ``"optimal"``, ``"failed"``, ``"error"`` (exception),
        ``"non_finite"`` (NaN or inf in x), ``"timeout"``, ``"iteration_limit"``,
        ``"infeasible"``, ``"inaccurate"``, ``"crash"`` (worker died), ...
        When a limit or budget (:mod:`walkqp.backends.budget`) stops a solver
        (``iteration_limit``, ``time_limit``, ``timeout``), ``found`` is False
        and ``x`` is the last iterate where the backend hands one back (the
        home-grown solver's feasible point, qpmad's and qpOASES' iterates, OSQP's,
        ProxQP's, ...), else None (DAQP).
    found : True when the backend reports success and x is finite.
    solve_s : time of the solver call only (see the module docstring).
    build_s : problem build / conversion time where the backend has one.
    wall_s : the whole adapter call.
    iterations : the backend's own iteration count where exposed.
    active_set_changes : additions + removals of the working set where
        known (active-set solvers).
    n_active : number of active inequality rows at the solution (working
        set of an active-set solver, else ``z_i > ACTIVE_TOL * max(1, max z)``).
    working_set : indices of the active inequality rows (0-based rows of
        ``G``), or None.
    reason : error text for failed rows.
    info : free-form extras (raw status, setup flags, timing split, ...).
    harness_s : the caller's own clock around the ``solve`` call
        (:mod:`walkqp.backends.harness`), set by the runner after the call,
        never by the adapter (whatever an adapter puts there is overwritten).
    """

    x: np.ndarray | None
    y: np.ndarray | None
    z: np.ndarray | None
    status: str
    found: bool
    solve_s: float
    build_s: float | None
    wall_s: float
    iterations: int | None
    active_set_changes: int | None
    n_active: int | None
    working_set: np.ndarray | None
    reason: str = ""
    info: dict[str, Any] = field(default_factory=dict)
    harness_s: float = math.nan

    @classmethod
    def failure(
        cls,
        status: str,
        reason: str = "",
        *,
        solve_s: float = math.nan,
        wall_s: float = math.nan,
        info: dict[str, Any] | None = None,
    ) -> SolveOutcome:
        """A failed outcome without solution."""
        return cls(
            x=None,
            y=None,
            z=None,
            status=status,
            found=False,
            solve_s=solve_s,
            build_s=None,
            wall_s=wall_s,
            iterations=None,
            active_set_changes=None,
            n_active=None,
            working_set=None,
            reason=reason,
            info=dict(info or {}),
        )


@runtime_checkable
class Adapter(Protocol):
    """What the runner needs from a backend adapter (see the module docstring).

    A reference entry (told the answer: walkqp's ``oracle`` and ``floor``) may also
    define ``prepare(qp)``, run once per window outside the repeats' clock
    (:func:`walkqp.backends.harness.solve_repeats`); a solver adapter must not.
    """

    backend: str
    variant: str
    settings_profile: str

    def reset(self) -> None: ...

    def solve(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome: ...

    def commit(self, qp: WindowQP, outcome: SolveOutcome) -> None: ...


#: ``factory(variant, settings) -> Adapter``
Factory = Callable[[str, dict], Adapter]


def equality_multipliers(qp: WindowQP, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """The equality multipliers y of a solution (x, z) from stationarity, as qpsolvers does.

    ``P x + q + G' z + A' y = 0`` solved for y in the least-squares sense
    (``(0,)`` without equality rows); for a backend whose answer has no y of its own.
    """
    if not qp.n_eq:
        return np.zeros(0)
    grad = qp.P @ x + qp.q + qp.G.T @ z
    return np.linalg.lstsq(qp.A.T, -grad, rcond=None)[0]


def _as_float_array(a: Any) -> np.ndarray | None:
    if a is None:
        return None
    try:
        return np.array(a, dtype=float, copy=True).reshape(-1)
    except (TypeError, ValueError):
        return None


def sanitize_outcome(outcome: Any) -> SolveOutcome:
    """Enforce the contract on an outcome returned by any adapter.

    Arrays are copied to float arrays (solvers may return views of their own
    memory), a non-finite ``x`` of a "found" outcome turns into
    ``status="non_finite"``, ``found=False``; a found outcome without ``x`` becomes
    ``"failed"``; anything that is not a :class:`SolveOutcome` becomes an
    ``"error"`` outcome.
    """
    if not isinstance(outcome, SolveOutcome):
        return SolveOutcome.failure(
            "error", f"adapter returned {type(outcome).__name__}, not SolveOutcome"
        )
    outcome.x = _as_float_array(outcome.x)
    outcome.y = _as_float_array(outcome.y)
    outcome.z = _as_float_array(outcome.z)
    if outcome.working_set is not None:
        outcome.working_set = np.asarray(outcome.working_set, dtype=int).reshape(-1)
    outcome.found = bool(outcome.found)
    if outcome.x is not None and not np.all(np.isfinite(outcome.x)):
        if outcome.found or outcome.status in ("optimal", ""):
            outcome.info.setdefault("status_before_nan_check", outcome.status)
            outcome.status = STATUS_NAN
            outcome.reason = outcome.reason or "non-finite entries in x"
        outcome.found = False
    if outcome.found and outcome.x is None:
        outcome.found = False
        outcome.status = "failed"
        outcome.reason = outcome.reason or "found without x"
    if not outcome.found and outcome.status == "optimal":
        outcome.status = "failed"
        outcome.reason = outcome.reason or "status optimal without a found solution"
    if outcome.found and outcome.status != "optimal":
        outcome.status = "optimal"
    if outcome.n_active is None:
        if outcome.working_set is not None:
            outcome.n_active = int(outcome.working_set.size)
        elif outcome.found and outcome.z is not None:
            outcome.n_active = int(np.count_nonzero(_active_mask(outcome.z)))
    return outcome


def _active_mask(z: np.ndarray) -> np.ndarray:
    z = np.asarray(z, dtype=float)
    if z.size == 0:
        return np.zeros(0, dtype=bool)
    zmax = float(np.nanmax(z)) if np.any(np.isfinite(z)) else 0.0
    return z > ACTIVE_TOL * max(1.0, zmax)
