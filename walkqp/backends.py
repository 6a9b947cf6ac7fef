"""QP backends: one small adapter per (backend, variant), and their registry.

Every window QP produced by the walking controller (:class:`walkqp.qp.WindowQP`)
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
``wall_s`` is the whole adapter call.  ``solve_s`` is measured with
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

Hot adapters and padding
------------------------
Persistent solver objects have fixed dimensions.  They are (re)built when the
sampling sequence changes (``sampling_id``, with a cheap check that ``P`` is
the same matrix), or when a window needs more rows than the current capacity.
The capacity is the first window's row count plus a margin
(``row_margin`` extra setting, default ``max(16, 10%)``), grown with a re-setup
(``info["setup"]``, ``info["setup_reason"]``) when exceeded.  Padding rows can never be active:

* OSQP: one row space ``[G; padding; A]`` (equality rows at the bottom so
  that the ``G`` rows keep their positions when ``n_eq`` changes), padding
  rows are zero with ``l = -inf, u = +inf``.  ``update(Ax=...)`` needs a
  fixed sparsity pattern: the pattern stores explicit zeros so that later
  windows fit in it.  With ``osqp_pattern="prefix"`` (default) a ``G`` row
  whose last nonzero jerk is ``k`` (either axis) stores the jerks
  ``0..k + pattern_margin`` (default 2) of both axes -- ZMP rows are
  ``(a_x Pu_k, a_y Pu_k)`` with ``Pu`` lower triangular, and a row position
  holds a neighbouring sample next window -- and equality/padding rows the
  widest row pattern; a window with a nonzero outside the pattern triggers
  a re-setup on the union (``info["setup_reason"] == "pattern"``).
  ``osqp_pattern="dense"`` stores every entry (3x slower ``update`` on
  150 x 324 windows).
* ProxQP dense: ``C = [G; padding]`` with zero rows and ``l = -inf``,
  ``u = +inf``; equality rows ``A = [A; zero rows]`` with ``b = 0`` (``0 = 0``,
  handled by ProxQP's proximal treatment of equalities).  The equality
  capacity is ``max(n_eq, eq_capacity)`` (extra setting, default 6 when the
  first window has equality rows, 0 otherwise).
* DAQP: one row space ``[G; A; padding]`` with ``sense`` 5 (equality) on the
  ``A`` rows, padding rows zero with bounds ``+-1e30`` (DAQP's infinity).
* quadprog and qpmad take the constraints per call (no fixed dimensions);
  only the Hessian factor is persistent, so they need no padding.

What each hot adapter reuses:

* ``quadprog``: ``factorized=True`` with ``R^{-1}`` (``P = R^T R``, ``R``
  upper triangular, i.e. ``R^{-1} = L^{-T}`` from the lower Cholesky factor),
  computed once per sampling sequence.  Goldfarb-Idnani always starts from the
  unconstrained minimum: no working-set reuse.
* ``pyqpmad``: one persistent ``Solver`` (workspace reserved once) with
  ``hessian_type = HESSIAN_INVERTED_CHOLESKY_FACTOR`` and the same ``L^{-T}``
  computed once per sequence (upper triangle; it is what qpmad itself returns
  with ``return_inverted_cholesky_factor``).  No working-set reuse (qpmad has
  no such input).
* ``osqp``: ``setup`` once per sequence/capacity (scaling, symbolic and numeric
  KKT factorization), then ``update(q, l, u, Ax)`` per window (numeric
  refactorization only) and ``warm_start(x, y)`` from the shifted previous
  solution/duals at every call.  OSQP adapts ``rho`` during a solve and keeps
  it; the adapter restores the ``rho`` of the committed state before every
  call (repeatability) and takes the adapted one at ``commit``.
* ``proxqp``: ``dense.QP`` built and ``init`` once per sequence/capacity
  (preconditioner computed once and kept: ``update(..., update_preconditioner
  =False)``), ``update`` per window and ``solve(x, y, z)`` with
  ``InitialGuess.WARM_START`` from the shifted previous primal/dual solution.
* ``daqp``: ``daqp.Model`` set up once per sequence/capacity (keeps
  ``R^{-1}`` of ``P``: ``update`` without ``H`` only recomputes
  ``M = A R^{-1}``), ``update(f, A, bupper, blower, sense)`` per window with the
  previous working set, shifted by one sample, marked active in ``sense``.

Shifting
--------
``x = [U^x; U^y]`` with ``N = qp.layout.n_samples`` jerks per axis; the warm
start drops the first jerk of each axis and repeats the last one
(:func:`shift_primal`).  If ``previous_qp`` has another ``n_samples``, no shift
is applied (and no warm start at all if the sizes differ).  Dual / working
set shifts (:func:`row_shift_map`) map each row of the new window to the row of
the previous window with the same polygon id and edge and the next sample
(``row_sample + 1``); unmatched rows start inactive (zero multiplier).  Warm
data is only taken from a ``previous`` outcome with ``found`` True.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from walkqp.qp import WindowQP

__all__ = [
    "SolveOutcome",
    "Adapter",
    "BaseAdapter",
    "QpsolversAdapter",
    "QuadprogHotAdapter",
    "QpmadHotAdapter",
    "OsqpHotAdapter",
    "ProxqpHotAdapter",
    "DaqpHotAdapter",
    "BackendUnavailableError",
    "PROFILES",
    "QPSOLVERS_BACKENDS",
    "WARM_START_EVIDENCE",
    "NATIVE_TIME_LIMIT",
    "register",
    "make_adapter",
    "available",
    "list_backends",
    "skipped",
    "variants",
    "solver_settings",
    "has_native_time_limit",
    "resolve_callable",
    "shift_primal",
    "row_shift_map",
    "sanitize_outcome",
    "STATUS_NAN",
]

# --------------------------------------------------------------------------
# Outcome and adapter protocol
# --------------------------------------------------------------------------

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
    """What the runner needs from a backend adapter (see the module docstring)."""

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


# --------------------------------------------------------------------------
# Settings profiles
# --------------------------------------------------------------------------

#: Absolute tolerance of each settings profile (qpbenchmark's test sets);
#: ``default`` leaves every backend at its own defaults.
PROFILES: dict[str, float | None] = {
    "default": None,
    "low_accuracy": 1e-3,
    "mid_accuracy": 1e-6,
    "high_accuracy": 1e-9,
}

#: Names of the per-solve time limit setting of the backends that have one.
NATIVE_TIME_LIMIT: dict[str, str] = {
    "clarabel": "time_limit",
    "daqp": "time_limit",
    "gurobi": "TimeLimit",
    "sip": "time_limit",
    "highs": "time_limit",
    "osqp": "time_limit",
    "qpalm": "time_limit",
    "scs": "time_limit_secs",
    "qpoases": "time_limit",
}


#: Settings of every profile that keep a backend on one thread, as the runner
#: keeps BLAS and OpenMP (Gurobi otherwise starts one thread per core).
SINGLE_THREAD: dict[str, dict[str, Any]] = {"gurobi": {"Threads": 1}}


def _accuracy_settings(backend: str, eps: float) -> dict[str, Any]:
    """Backend parameter names for an absolute tolerance ``eps``.

    Follows qpbenchmark's ``SolverSettings.set_eps_abs`` / ``set_eps_rel``
    (relative tolerances set to 0), plus OSQP solution polishing, CVXOPT /
    ECOS ``abstol``/``reltol`` (gap tolerances; qpbenchmark only sets
    ``feastol``) and HiGHS without QP regularization, see the table in
    :func:`solver_settings`.
    """
    table: dict[str, dict[str, Any]] = {
        "clarabel": {"tol_feas": eps, "tol_gap_abs": eps, "tol_gap_rel": 0.0},
        "cvxopt": {"feastol": eps, "abstol": eps, "reltol": eps},
        "daqp": {"primal_tol": eps, "dual_tol": eps},
        "ecos": {"feastol": eps, "abstol": eps, "reltol": eps},
        "highs": {
            "dual_feasibility_tolerance": eps,
            "primal_feasibility_tolerance": eps,
            # HiGHS' QP solver adds a proximal term (default 1e-7) that biases
            # the solution when P has eigenvalues ~1e-6 (the jerk weight):
            # objective errors ~1e-5 on window QPs, exact without it.
            "qp_regularization_value": 0.0,
        },
        "osqp": {"eps_abs": eps, "eps_rel": 0.0, _osqp_polish_key(): True},
        "piqp": {
            "eps_abs": eps,
            "eps_rel": 0.0,
            "check_duality_gap": True,
            "eps_duality_gap_abs": eps,
            "eps_duality_gap_rel": 0.0,
        },
        "proxqp": {
            "eps_abs": eps,
            "eps_rel": 0.0,
            "check_duality_gap": True,
            "eps_duality_gap_abs": eps,
            "eps_duality_gap_rel": 0.0,
        },
        "qpalm": {"eps_abs": eps, "eps_rel": 0.0},
        "scs": {"eps_abs": eps, "eps_rel": 0.0},
        # Gurobi: its minimum FeasibilityTol / OptimalityTol is 1e-9
        "gurobi": {
            "FeasibilityTol": max(eps, 1e-9),
            "OptimalityTol": max(eps, 1e-9),
            "BarConvTol": eps,
        },
        "kvxopt": {"feastol": eps, "abstol": eps, "reltol": eps},
        "qtqp": {"tol_feas": eps, "tol_gap_abs": eps, "tol_gap_rel": 0.0},
        "sip": {"eps_abs": eps, "eps_rel": 0.0},
        # Active-set solvers without a tolerance that matters here:
        "quadprog": {},
        "pyqpmad": {},
    }
    return dict(table.get(backend, {}))


def _osqp_polish_key() -> str:
    try:
        from importlib.metadata import version

        major = int(version("osqp").split(".")[0])
    except Exception:  # noqa: BLE001 - not installed or odd version string
        major = 1
    return "polishing" if major >= 1 else "polish"


def solver_settings(
    backend: str,
    settings_profile: str = "default",
    time_limit: float | None = None,
    extra_settings: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Keyword settings passed to a backend for a profile and a time limit.

    =========  ===============================================================
    backend    ``high_accuracy`` (eps = 1e-9; ``mid``: 1e-6, ``low``: 1e-3)
    =========  ===============================================================
    clarabel   tol_feas, tol_gap_abs = eps; tol_gap_rel = 0
    cvxopt     feastol, abstol, reltol = eps
    daqp       primal_tol, dual_tol = eps
    ecos       feastol, abstol, reltol = eps
    highs      dual_feasibility_tolerance, primal_feasibility_tolerance = eps;
               qp_regularization_value = 0
    osqp       eps_abs = eps; eps_rel = 0; polishing = True
    piqp       eps_abs, eps_duality_gap_abs = eps; eps_rel,
               eps_duality_gap_rel = 0; check_duality_gap = True
    proxqp     same names as piqp
    qpalm      eps_abs = eps; eps_rel = 0
    scs        eps_abs = eps; eps_rel = 0
    gurobi     FeasibilityTol, OptimalityTol = max(eps, 1e-9); BarConvTol = eps
    kvxopt     feastol, abstol, reltol = eps (as cvxopt)
    qtqp       tol_feas, tol_gap_abs = eps; tol_gap_rel = 0
    sip        eps_abs = eps; eps_rel = 0
    quadprog   (none)
    pyqpmad    (none)
    =========  ===============================================================

    ``time_limit`` (seconds) is added under :data:`NATIVE_TIME_LIMIT`'s name
    for the backends that have one (clarabel, daqp, highs, osqp, qpalm, sip:
    ``time_limit``; scs: ``time_limit_secs``; gurobi: ``TimeLimit``) when it
    is finite and positive.
    Every profile adds :data:`SINGLE_THREAD` (gurobi: ``Threads = 1``).
    ``extra_settings`` override everything.
    """
    if settings_profile not in PROFILES:
        raise ValueError(
            f"unknown settings profile {settings_profile!r}; valid profiles: {', '.join(PROFILES)}"
        )
    eps = PROFILES[settings_profile]
    out: dict[str, Any] = {} if eps is None else _accuracy_settings(backend, eps)
    out.update(SINGLE_THREAD.get(backend, {}))
    if (
        time_limit is not None
        and math.isfinite(time_limit)
        and time_limit > 0
        and backend in NATIVE_TIME_LIMIT
    ):
        out[NATIVE_TIME_LIMIT[backend]] = float(time_limit)
    out.update(extra_settings or {})
    return out


def has_native_time_limit(backend: str, variant: str = "cold") -> bool:
    """Whether the adapter enforces the per-solve time limit by itself.

    Backends without one (cvxopt, ecos, piqp, proxqp, quadprog, pyqpmad and
    user callables) should be run through :class:`walkqp.isolation.IsolatedAdapter`.
    """
    backend = _ALIASES.get(backend, backend)
    return backend in NATIVE_TIME_LIMIT


# --------------------------------------------------------------------------
# Shifting helpers
# --------------------------------------------------------------------------


def shift_primal(
    qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
) -> np.ndarray | None:
    """Previous window's x shifted by one sample, or None if unusable.

    ``x = [U^x; U^y]`` with ``N`` jerks per axis: drop the first jerk of each
    axis and repeat the last one.  Falls back to the unshifted x when the
    previous window had another number of samples (or the layout is not
    ``2 N`` variables), and to None when the sizes differ or ``previous`` is
    missing, failed or non-finite.
    """
    if previous is None or not previous.found or previous.x is None:
        return None
    x = np.asarray(previous.x, dtype=float)
    n = qp.n_vars
    if x.shape != (n,) or not np.all(np.isfinite(x)):
        return None
    try:
        N = int(qp.layout.n_samples)
        N_prev = int(previous_qp.layout.n_samples) if previous_qp is not None else -1
    except (AttributeError, TypeError, ValueError):
        return x.copy()
    if N_prev != N or 2 * N != n or N < 1:
        return x.copy()
    out = np.empty_like(x)
    for a in range(2):
        seg = x[a * N : (a + 1) * N]
        out[a * N : (a + 1) * N - 1] = seg[1:]
        out[(a + 1) * N - 1] = seg[-1]
    return out


def row_shift_map(prev_layout: Any, layout: Any) -> np.ndarray | None:
    """For each inequality row of ``layout``, the row of ``prev_layout`` it continues.

    Row ``i`` of the new window continues row ``j`` of the previous one when
    they have the same polygon id and edge index and
    ``prev.row_sample[j] == row_sample[i] + 1`` (one sample later in the
    previous window's numbering).  Returns an int array with ``-1`` for rows
    without predecessor, or None when the layouts lack the row bookkeeping or
    have different ``n_samples``.
    """
    try:
        ps = np.asarray(prev_layout.row_sample, dtype=int)
        pp = np.asarray(prev_layout.row_polygon, dtype=int)
        pe = np.asarray(prev_layout.row_edge, dtype=int)
        cs = np.asarray(layout.row_sample, dtype=int)
        cp = np.asarray(layout.row_polygon, dtype=int)
        ce = np.asarray(layout.row_edge, dtype=int)
        if int(prev_layout.n_samples) != int(layout.n_samples):
            return None
    except (AttributeError, TypeError, ValueError):
        return None
    if not (ps.shape == pp.shape == pe.shape and cs.shape == cp.shape == ce.shape):
        return None
    keys = {
        (int(s) - 1, int(p), int(e)): j
        for j, (s, p, e) in enumerate(zip(ps, pp, pe, strict=True))
        if s >= 1
    }
    return np.array(
        [keys.get((int(s), int(p), int(e)), -1) for s, p, e in zip(cs, cp, ce, strict=True)],
        dtype=int,
    )


class _ShiftCache:
    """Caches the row map between two layouts (the runner repeats solves)."""

    def __init__(self) -> None:
        self._key: tuple[int, int] | None = None
        self._refs: tuple[Any, Any] | None = None
        self._map: np.ndarray | None = None

    def get(self, prev_qp: WindowQP | None, qp: WindowQP) -> np.ndarray | None:
        if prev_qp is None:
            return None
        key = (id(prev_qp.layout), id(qp.layout))
        if key != self._key:
            self._map = row_shift_map(prev_qp.layout, qp.layout)
            if self._map is not None and (
                self._map.shape[0] != qp.n_ineq or np.any(self._map >= prev_qp.n_ineq)
            ):
                self._map = None
            self._key = key
            self._refs = (prev_qp.layout, qp.layout)  # keep ids valid
        return self._map

    def clear(self) -> None:
        self._key = self._refs = self._map = None


def _shift_rows(
    values: np.ndarray | None, m_prev: int, m: int, row_map: np.ndarray | None, fill: Any = 0.0
) -> np.ndarray | None:
    """Map per-row values of the previous window onto the current rows."""
    if values is None:
        return None
    values = np.asarray(values)
    if values.shape[0] != m_prev:
        return None
    if row_map is None:
        return values.copy() if m_prev == m else None
    out = np.full(m, fill, dtype=values.dtype)
    ok = row_map >= 0
    out[ok] = values[row_map[ok]]
    return out


def _warm_duals(
    qp: WindowQP,
    previous: SolveOutcome | None,
    previous_qp: WindowQP | None,
    cache: _ShiftCache,
) -> tuple[np.ndarray, np.ndarray]:
    """Shifted (z, y) of the previous outcome, zeros where unknown."""
    m, meq = qp.n_ineq, qp.n_eq
    z = np.zeros(m)
    y = np.zeros(meq)
    if previous is None or not previous.found or previous_qp is None:
        return z, y
    row_map = cache.get(previous_qp, qp)
    zs = _shift_rows(previous.z, previous_qp.n_ineq, m, row_map)
    if zs is not None and np.all(np.isfinite(zs)):
        z = np.maximum(zs, 0.0)
    if previous.y is not None and np.asarray(previous.y).shape == (meq,):
        ys = np.asarray(previous.y, dtype=float)
        if np.all(np.isfinite(ys)):
            y = ys.copy()
    return z, y


def _warm_working_set(
    qp: WindowQP,
    previous: SolveOutcome | None,
    previous_qp: WindowQP | None,
    cache: _ShiftCache,
) -> np.ndarray:
    """Boolean mask of current rows active in the previous (shifted) working set."""
    m = qp.n_ineq
    active = np.zeros(m, dtype=bool)
    if previous is None or not previous.found or previous_qp is None:
        return active
    mp = previous_qp.n_ineq
    prev_active = np.zeros(mp, dtype=bool)
    if previous.working_set is not None:
        ws = np.asarray(previous.working_set, dtype=int)
        ws = ws[(ws >= 0) & (ws < mp)]
        prev_active[ws] = True
    elif previous.z is not None and np.asarray(previous.z).shape == (mp,):
        prev_active = _active_mask(previous.z)
    else:
        return active
    shifted = _shift_rows(prev_active, mp, m, cache.get(previous_qp, qp), fill=False)
    return active if shifted is None else shifted.astype(bool)


# --------------------------------------------------------------------------
# Base adapter
# --------------------------------------------------------------------------

_RESERVED_KEYS = ("settings_profile", "time_limit")


class BaseAdapter:
    """Implements the contract's error handling around :meth:`_solve`.

    Subclasses implement ``_solve(qp, previous, previous_qp) -> SolveOutcome``
    and, if they keep state, ``reset`` and ``commit``.  ``settings`` is the
    dict a factory receives: the reserved keys ``settings_profile`` and
    ``time_limit`` plus extra settings; ``adapter_keys`` names extra settings
    consumed by the adapter itself rather than passed to the solver.
    """

    adapter_keys: tuple[str, ...] = ()

    def __init__(self, backend: str, variant: str, settings: dict[str, Any] | None = None) -> None:
        settings = dict(settings or {})
        self.backend = backend
        self.variant = variant
        self.settings_profile = str(settings.get("settings_profile", "default"))
        tl = settings.get("time_limit")
        self.time_limit: float | None = None if tl is None else float(tl)
        extra = {k: v for k, v in settings.items() if k not in _RESERVED_KEYS}
        self.adapter_options = {k: extra.pop(k) for k in list(extra) if k in self.adapter_keys}
        self.solver_kwargs = solver_settings(backend, self.settings_profile, self.time_limit, extra)

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(backend={self.backend!r}, variant={self.variant!r}, "
            f"settings_profile={self.settings_profile!r})"
        )

    def reset(self) -> None:
        """Drop persistent state (nothing for a stateless adapter)."""

    def commit(self, qp: WindowQP, outcome: SolveOutcome) -> None:
        """Record the outcome carried to the next window (nothing by default)."""

    def solve(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome:
        t0 = time.perf_counter_ns()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                out = self._solve(qp, previous, previous_qp)
        except Exception as exc:  # noqa: BLE001 - the contract: never raise
            out = SolveOutcome.failure("error", f"{type(exc).__name__}: {exc}")
        out = sanitize_outcome(out)
        out.wall_s = (time.perf_counter_ns() - t0) * 1e-9
        if not math.isfinite(out.solve_s):
            out.solve_s = out.wall_s
        return out

    def _solve(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome:  # pragma: no cover - abstract
        raise NotImplementedError


# --------------------------------------------------------------------------
# qpsolvers adapters (cold / warm)
# --------------------------------------------------------------------------

#: qpsolvers backends handled by :class:`QpsolversAdapter`.
QPSOLVERS_BACKENDS: tuple[str, ...] = (
    "clarabel",
    "cvxopt",
    "daqp",
    "ecos",
    "highs",
    "osqp",
    "piqp",
    "proxqp",
    "qpalm",
    "quadprog",
    "pyqpmad",
    "scs",
    "gurobi",
    "kvxopt",
    "qtqp",
    "sip",
)

#: Whether each qpsolvers 4.13 wrapper really forwards ``initvals``, with the
#: evidence read in ``qpsolvers/solvers/<name>_.py`` (and checked on window
#: QPs: iterations or times change with ``initvals``).
WARM_START_EVIDENCE: dict[str, tuple[bool, str]] = {
    "osqp": (True, "solver.warm_start(x=initvals) after setup (x only, y left at 0)"),
    "proxqp": (
        True,
        "kwargs['x'] = initvals -> proxqp.dense.solve(..., x=...) (WARM_START, y=z=0)",
    ),
    "cvxopt": (True, "initvals={'x': ...} -> coneqp copies x; s and z start at ones"),
    "scs": (True, "data['x'] = initvals -> scs.solve() warm_start=True with x (y, s None)"),
    "daqp": (
        True,
        "daqp.solve(..., primal_start=initvals): initial active set from the nearly "
        "active rows at x (the 'ignored by DAQP' warning of the wrapper is stale)",
    ),
    "qpalm": (
        False,
        "wrapper bug: kwargs['x'] = initvals is then setattr() on qpalm.Settings, which "
        "has no 'x', and the AttributeError is swallowed; Solver.warm_start is never called",
    ),
    "pyqpmad": (
        False,
        "initvals only fills the output buffer 'primal'; qpmad (Goldfarb-Idnani) starts "
        "from the unconstrained minimum whatever it holds",
    ),
    "clarabel": (False, "warns 'warm-start values are ignored'"),
    "ecos": (False, "warns 'warm-start values are ignored by this wrapper'"),
    "highs": (False, "warns 'warm-start values are not available for this solver'"),
    "piqp": (False, "warns 'warm-start values are ignored by PIQP'"),
    "quadprog": (False, "warns 'warm-start values are ignored by quadprog'"),
    "gurobi": (False, "warns 'warm-start values are ignored by this wrapper'"),
    "kvxopt": (True, "initvals={'x': ...} -> coneqp copies x (the cvxopt wrapper's code)"),
    "qtqp": (False, "initvals never reach QTQP.solve (warns 'ignored' when verbose)"),
    "sip": (True, "initial_primal = initvals -> sip.Solver.solve(initial_primal)"),
}

_ALIASES = {"qpmad": "pyqpmad", "highspy": "highs", "proxsuite": "proxqp"}


def _qpsolvers_iterations(backend: str, extras: dict) -> tuple[int | None, int | None]:
    """(iterations, active_set_changes) from a qpsolvers Solution's extras."""
    try:
        if backend in ("osqp", "proxqp", "piqp", "qpalm"):
            return int(extras["info"].iter), None
        if backend == "quadprog":
            it = extras["iterations"]
            iact = np.asarray(extras.get("iact", []))
            drops = int(it[1])
            return int(it[0]), int(np.count_nonzero(iact > 0)) + 2 * drops
        if backend in ("cvxopt", "kvxopt"):
            return int(extras["iterations"]), None
        if backend == "sip":
            return int(extras["sip_output"].num_iterations), None
        if backend in ("ecos", "scs"):
            return int(extras["iter"]), None
        if backend == "pyqpmad":
            n = int(extras["num_iterations"])
            return n, n
    except (KeyError, TypeError, AttributeError, ValueError, IndexError):
        pass
    return None, None


def _raw_status(backend: str, extras: dict) -> str:
    try:
        if backend in ("osqp", "proxqp", "piqp", "qpalm"):
            return str(extras["info"].status)
        if backend in ("clarabel", "cvxopt", "kvxopt", "scs", "qtqp", "gurobi"):
            return str(extras["status"])
        if backend == "sip":
            return str(extras["sip_output"].exit_status)
        if backend == "ecos":
            return f"{extras.get('exitFlag')}: {extras.get('infostring', '')}"
    except (KeyError, TypeError, AttributeError):
        pass
    return ""


def classify_status(raw: str) -> str:
    """Normalise a backend status text to the outcome vocabulary."""
    s = raw.lower()
    if "iter" in s:
        return "iteration_limit"
    if "time" in s:
        return "timeout"
    if "infeas" in s:
        return "infeasible"
    if "inaccurate" in s or "almost" in s or "closest" in s:
        return "inaccurate"
    if "numer" in s:
        return "numerical_error"
    return "failed"


class QpsolversAdapter(BaseAdapter):
    """``cold`` / ``warm`` adapter through :func:`qpsolvers.solve_problem`."""

    def __init__(self, backend: str, variant: str, settings: dict[str, Any] | None = None) -> None:
        if variant not in ("cold", "warm"):
            raise ValueError(f"qpsolvers adapters have variants cold, warm; got {variant!r}")
        super().__init__(backend, variant, settings)
        import qpsolvers  # noqa: F401 - fail early if missing

    def _solve(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome:
        import qpsolvers

        initvals = shift_primal(qp, previous, previous_qp) if self.variant == "warm" else None
        problem = qpsolvers.Problem(**qp.problem())
        kwargs = dict(self.solver_kwargs)
        t0 = time.perf_counter_ns()
        sol = qpsolvers.solve_problem(
            problem, solver=self.backend, initvals=initvals, verbose=False, **kwargs
        )
        t1 = time.perf_counter_ns()
        info: dict[str, Any] = {"warm_started": initvals is not None}
        if sol.solve_time is not None:
            solve_s = float(sol.solve_time)
            info["solve_s_source"] = "qpsolvers"
        else:
            solve_s = (t1 - t0) * 1e-9
            info["solve_s_source"] = "wrapper_wall"
        extras = sol.extras if isinstance(sol.extras, dict) else {}
        iters, changes = _qpsolvers_iterations(self.backend, extras)
        raw = _raw_status(self.backend, extras)
        if raw:
            info["raw_status"] = raw
        found = bool(sol.found)
        z = None if sol.z is None else np.array(sol.z, dtype=float)
        working_set = None
        if found and z is not None and self.backend in ("quadprog", "daqp", "pyqpmad"):
            working_set = np.flatnonzero(z != 0.0)  # exact zeros off the working set
        return SolveOutcome(
            x=None if sol.x is None else np.array(sol.x, dtype=float),
            y=None if sol.y is None else np.array(sol.y, dtype=float),
            z=z,
            status="optimal" if found else classify_status(raw),
            found=found,
            solve_s=solve_s,
            build_s=None if sol.build_time is None else float(sol.build_time),
            wall_s=math.nan,
            iterations=iters,
            active_set_changes=changes,
            n_active=None,
            working_set=working_set,
            reason="" if found else (raw or "backend reported no solution"),
            info=info,
        )


# --------------------------------------------------------------------------
# Native hot adapters
# --------------------------------------------------------------------------


def _inverse_upper_factor(qp: WindowQP) -> np.ndarray:
    """``R^{-1}`` with ``P = R^T R``, ``R`` upper triangular (``R^{-1} = L^{-T}``)."""
    import scipy.linalg as sla

    L = qp.chol
    if L is None or np.asarray(L).shape != qp.P.shape:
        L = np.linalg.cholesky(qp.P)
    L = np.asarray(L, dtype=float)
    Linv = sla.solve_triangular(L, np.eye(L.shape[0]), lower=True)
    return np.triu(Linv.T)


class _HessianCache:
    """One Hessian-dependent object per sampling sequence (checked against P)."""

    def __init__(self) -> None:
        self.key: int | None = None
        self.P: np.ndarray | None = None
        self.value: Any = None

    def matches(self, qp: WindowQP) -> bool:
        if self.key != qp.sampling_id or self.P is None:
            return False
        return qp.P is self.P or (qp.P.shape == self.P.shape and np.array_equal(qp.P, self.P))

    def store(self, qp: WindowQP, value: Any) -> None:
        self.key, self.P, self.value = qp.sampling_id, qp.P, value

    def clear(self) -> None:
        self.key = self.P = self.value = None


class QuadprogHotAdapter(BaseAdapter):
    """quadprog with ``factorized=True``: ``R^{-1}`` computed once per sequence."""

    def __init__(self, variant: str = "hot", settings: dict[str, Any] | None = None) -> None:
        super().__init__("quadprog", variant, settings)
        import quadprog  # noqa: F401

        self._factor = _HessianCache()

    def reset(self) -> None:
        self._factor.clear()

    def _solve(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome:
        import quadprog

        tb = time.perf_counter_ns()
        setup = not self._factor.matches(qp)
        if setup:
            self._factor.store(qp, _inverse_upper_factor(qp))
        Rinv = np.array(self._factor.value, order="C", copy=True)
        meq = qp.n_eq
        if meq:
            C = -np.vstack([qp.A, qp.G]).T
            b = -np.concatenate([qp.b, qp.h])
        else:
            C = -qp.G.T
            b = -qp.h
        C = np.array(C, dtype=float, order="C", copy=True)
        b = np.array(b, dtype=float, copy=True)
        a = -np.array(qp.q, dtype=float, copy=True)
        build_s = (time.perf_counter_ns() - tb) * 1e-9
        t0 = time.perf_counter_ns()
        try:
            x, _f, _xu, iters, lag, iact = quadprog.solve_qp(Rinv, a, C, b, meq, True)
        except ValueError as exc:
            solve_s = (time.perf_counter_ns() - t0) * 1e-9
            msg = str(exc)
            status = "infeasible" if "no solution" in msg or "inconsistent" in msg else "failed"
            out = SolveOutcome.failure(status, msg, solve_s=solve_s)
            out.build_s = build_s
            return out
        solve_s = (time.perf_counter_ns() - t0) * 1e-9
        iact = np.asarray(iact)
        act = iact[iact > 0] - 1
        ws = np.sort(act[act >= meq] - meq)
        lag = np.asarray(lag, dtype=float)
        return SolveOutcome(
            x=np.array(x),
            y=lag[:meq].copy(),
            z=lag[meq:].copy(),
            status="optimal",
            found=True,
            solve_s=solve_s,
            build_s=build_s,
            wall_s=math.nan,
            iterations=int(iters[0]),
            active_set_changes=int(act.size) + 2 * int(iters[1]),
            n_active=int(ws.size),
            working_set=ws,
            info={"setup": setup},
        )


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
        y = np.zeros(meq)
        if meq:
            # Equality multipliers from stationarity, as the qpsolvers wrapper does.
            r = qp.P @ x + qp.q + qp.G.T @ z
            y = np.linalg.lstsq(qp.A.T, -r, rcond=None)[0]
        return SolveOutcome(
            x=x,
            y=y,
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


def _capacity(rows: int, margin: Any) -> int:
    if margin is None:
        return rows + max(16, int(math.ceil(0.1 * rows)))
    return rows + int(margin)


def _dense_csc(M: np.ndarray) -> Any:
    """CSC matrix with every entry stored (fixed pattern for in-place updates)."""
    return _pattern_csc(M, np.ones(M.shape, dtype=bool))[0]


def _pattern_csc(M: np.ndarray, mask: np.ndarray) -> tuple[Any, np.ndarray, np.ndarray]:
    """CSC matrix of ``M`` on the pattern ``mask`` (explicit zeros kept).

    Returns the matrix and the (row, column) index arrays giving its data
    order, so that ``M[rows, cols]`` is the ``Ax`` of a later update.
    """
    import scipy.sparse as spa

    cols, rows = np.nonzero(mask.T)  # column-major order, rows sorted per column
    indptr = np.concatenate(([0], np.cumsum(mask.sum(axis=0)))).astype(np.int64)
    data = np.asarray(M, dtype=float)[rows, cols]
    A = spa.csc_matrix((data, rows.astype(np.int64), indptr), shape=M.shape)
    return A, rows, cols


def _prefix_pattern(nz: np.ndarray, margin: int) -> np.ndarray | None:
    """Sparsity pattern closing ``nz`` the way ZMP rows fill in.

    A ZMP row of sample k is ``(a_x Pu_k, a_y Pu_k)`` with ``Pu`` lower
    triangular: its nonzeros are the first k+1 jerks of one or both axes, and
    the same row position holds a neighbouring sample (or another edge
    normal) in the next window.  Row i therefore gets the columns
    ``0..k_i + margin`` of *both* axis blocks, ``k_i`` its last nonzero jerk
    index; rows without nonzeros (padding) get the widest pattern.  None
    when ``x`` is not ``[Ux; Uy]`` (odd n).
    """
    cap, n = nz.shape
    if n % 2 or n == 0:
        return None
    N = n // 2
    per_sample = nz.reshape(cap, 2, N).any(axis=1)
    has = per_sample.any(axis=1)
    last = np.where(has, N - 1 - np.argmax(per_sample[:, ::-1], axis=1), -1)
    k = np.where(has, np.minimum(last + int(margin), N - 1), -1)
    if np.any(has):
        k[~has] = k[has].max()
    pat = np.arange(N)[None, :] <= k[:, None]
    return np.concatenate([pat, pat], axis=1)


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
        if self._solver is not None:
            self._rho = self._current_rho()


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


_DAQP_INF = 1e30
_DAQP_EXIT = {
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration_limit",
    -5: "nonconvex",
    -6: "overdetermined_initial_active_set",
    -7: "timeout",
}


class DaqpHotAdapter(BaseAdapter):
    """Persistent ``daqp.Model``: H factor kept, previous working set via ``sense``."""

    adapter_keys = ("row_margin",)

    def __init__(self, variant: str = "hot", settings: dict[str, Any] | None = None) -> None:
        super().__init__("daqp", variant, settings)
        import daqp

        self._daqp = daqp
        self._cache = _ShiftCache()
        self.reset()

    def reset(self) -> None:
        self._model: Any = None
        self._hess = _HessianCache()
        self._cap = 0
        self._cache.clear()

    def _solve(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome:
        from ctypes import c_int

        tb = time.perf_counter_ns()
        n, m, meq = qp.n_vars, qp.n_ineq, qp.n_eq
        rows = m + meq
        setup = self._model is None or not self._hess.matches(qp) or rows > self._cap
        cap = _capacity(rows, self.adapter_options.get("row_margin")) if setup else self._cap
        A = np.zeros((cap, n))
        A[:m] = qp.G
        bu = np.full(cap, _DAQP_INF)
        bl = np.full(cap, -_DAQP_INF)
        bu[:m] = qp.h
        sense = np.zeros(cap, dtype=c_int)
        if meq:
            A[m:rows] = qp.A
            bu[m:rows] = qp.b
            bl[m:rows] = qp.b
            sense[m:rows] = 5
        active = _warm_working_set(qp, previous, previous_qp, self._cache)
        sense[:m][active] = 1
        f = np.array(qp.q, dtype=float, copy=True)
        info: dict[str, Any] = {"setup": setup, "capacity": cap, "warm_active": int(active.sum())}
        build_s = (time.perf_counter_ns() - tb) * 1e-9
        t_upd = time.perf_counter_ns()
        if setup:
            model = self._daqp.Model()
            flag = model.setup(np.array(qp.P, dtype=float, copy=True), f, A, bu, bl, sense)
            flag = flag[0] if isinstance(flag, tuple) else flag
            if flag < 0:
                raise RuntimeError(f"daqp.Model.setup failed with exit flag {flag}")
            settings = {k: v for k, v in self.solver_kwargs.items() if k != "verbose"}
            if settings:
                model.settings = settings
            self._model, self._cap = model, cap
            self._hess.store(qp, None)
        else:
            flag = self._model.update(f=f, A=A, bupper=bu, blower=bl, sense=sense)
            if isinstance(flag, tuple):
                flag = flag[0]
            if flag is not None and flag < 0:
                raise RuntimeError(f"daqp.Model.update failed with exit flag {flag}")
        t0 = time.perf_counter_ns()
        x, _fval, exitflag, dinfo = self._model.solve()
        t1 = time.perf_counter_ns()
        info["update_s"] = (t0 - t_upd) * 1e-9
        info["solve_only_s"] = (t1 - t0) * 1e-9
        found = exitflag > 0
        iters = int(dinfo["iterations"])
        if not found:
            status = _DAQP_EXIT.get(int(exitflag), "failed")
            out = SolveOutcome.failure(
                status, f"daqp exit flag {exitflag}", solve_s=(t1 - t_upd) * 1e-9
            )
            out.build_s, out.iterations, out.info = build_s, iters, info
            return out
        lam = np.array(dinfo["lam"], dtype=float, copy=True)
        z = lam[:m].copy()
        ws = np.flatnonzero(z != 0.0)
        return SolveOutcome(
            x=np.array(x, dtype=float, copy=True),
            y=lam[m:rows].copy(),
            z=z,
            status="optimal",
            found=True,
            solve_s=(t1 - t_upd) * 1e-9,
            build_s=build_s,
            wall_s=math.nan,
            iterations=iters,
            active_set_changes=iters,
            n_active=int(ws.size),
            working_set=ws,
            info=info,
        )


# --------------------------------------------------------------------------
# Registry
# --------------------------------------------------------------------------


class BackendUnavailableError(ImportError):
    """A registered backend whose package is not installed."""


@dataclass
class _Entry:
    factory: Factory | str
    requires: Callable[[], str | None]  # None if available, else the reason


_REGISTRY: dict[tuple[str, str], _Entry] = {}


def _always() -> str | None:
    return None


def register(
    backend: str,
    variant: str,
    factory: Factory | str,
    requires: Callable[[], str | None] | None = None,
) -> None:
    """Register ``factory(variant, settings) -> Adapter`` under (backend, variant).

    ``factory`` may be a callable or a ``"module:function"`` string imported on
    first use.  ``requires`` returns None when the backend is usable, or the
    reason it is not (shown by :func:`list_backends`).  Re-registering a pair
    replaces it.
    """
    if not backend or ":" in backend:
        raise ValueError(f"invalid backend name {backend!r} (':' is reserved for callables)")
    _REGISTRY[(backend, variant)] = _Entry(factory, requires or _always)


def resolve_callable(spec: str) -> Callable[..., Any]:
    """Import ``"package.module:function"`` (dots allowed after the colon)."""
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name or not attr:
        raise ValueError(f"expected 'module:function', got {spec!r}")
    obj: Any = importlib.import_module(module_name)
    for part in attr.split("."):
        obj = getattr(obj, part)
    if not callable(obj):
        raise TypeError(f"{spec!r} is not callable")
    return obj


_MODULE_OF = {
    "clarabel": "clarabel",
    "cvxopt": "cvxopt",
    "daqp": "daqp",
    "ecos": "ecos",
    "highs": "highspy",
    "osqp": "osqp",
    "piqp": "piqp",
    "proxqp": "proxsuite",
    "qpalm": "qpalm",
    "quadprog": "quadprog",
    "pyqpmad": "pyqpmad",
    "scs": "scs",
    "gurobi": "gurobipy",
    "kvxopt": "kvxopt",
    "qtqp": "qtqp",
    "sip": "sip_qp_python",
}

_QPSOLVERS_AVAILABLE: list[str] | None = None


def _qpsolvers_available() -> list[str]:
    global _QPSOLVERS_AVAILABLE
    if _QPSOLVERS_AVAILABLE is None:
        try:
            import qpsolvers

            _QPSOLVERS_AVAILABLE = list(qpsolvers.available_solvers)
        except ImportError:
            _QPSOLVERS_AVAILABLE = []
    return _QPSOLVERS_AVAILABLE


def _requires_qpsolvers(backend: str) -> Callable[[], str | None]:
    def check() -> str | None:
        if importlib.util.find_spec("qpsolvers") is None:
            return "qpsolvers is not installed"
        if backend not in _qpsolvers_available():
            return f"not in qpsolvers.available_solvers (package {_MODULE_OF[backend]!r} not installed)"
        return None

    return check


def _requires_module(module: str) -> Callable[[], str | None]:
    def check() -> str | None:
        try:
            found = importlib.util.find_spec(module) is not None
        except (ImportError, ValueError):
            found = False
        return None if found else f"module {module!r} not importable"

    return check


def _qpsolvers_factory(backend: str) -> Factory:
    def factory(variant: str, settings: dict) -> Adapter:
        return QpsolversAdapter(backend, variant, settings)

    return factory


def _gurobi_license() -> str | None:
    from walkqp.gurobi_adapter import gurobi_unavailable  # lazy: starts a Gurobi Env

    return gurobi_unavailable()


def _both(*checks: Callable[[], str | None]) -> Callable[[], str | None]:
    def check() -> str | None:
        for c in checks:
            reason = c()
            if reason is not None:
                return reason
        return None

    return check


def _homegrown_factory(variant: str, settings: dict) -> Adapter:
    from walkqp import homegrown  # lazy: written elsewhere

    return homegrown.make_adapter(variant, settings)


def _register_builtins() -> None:
    for b in QPSOLVERS_BACKENDS:
        req = _requires_qpsolvers(b)
        register(b, "cold", _qpsolvers_factory(b), req)
        if WARM_START_EVIDENCE.get(b, (False, ""))[0]:
            register(b, "warm", _qpsolvers_factory(b), req)
    hot: dict[str, Factory] = {
        "quadprog": lambda v, s: QuadprogHotAdapter(v, s),
        "pyqpmad": lambda v, s: QpmadHotAdapter(v, s),
        "osqp": lambda v, s: OsqpHotAdapter(v, s),
        "proxqp": lambda v, s: ProxqpHotAdapter(v, s),
        "daqp": lambda v, s: DaqpHotAdapter(v, s),
    }
    for b, fac in hot.items():
        register(b, "hot", fac, _requires_module(_MODULE_OF[b]))
    for v in ("cold", "guess", "oracle", "floor"):
        register("walkqp", v, _homegrown_factory, _requires_module("walkqp.homegrown"))
    # native hot adapters in their own modules (walkqp/<name>_adapter.py)
    register("highs", "hot", "walkqp.highs_adapter:make_adapter", _requires_module("highspy"))
    register("piqp", "hot", "walkqp.piqp_adapter:make_adapter", _requires_module("piqp"))
    # Gurobi: skipped with a note when gurobipy is missing or its license is refused
    grb = _both(_requires_qpsolvers("gurobi"), _gurobi_license)
    register("gurobi", "cold", _qpsolvers_factory("gurobi"), grb)
    register("gurobi", "hot", "walkqp.gurobi_adapter:make_adapter", grb)
    # qpOASES through the project's own binding (native/qpoases_shim), not qpsolvers
    for v in ("cold", "hot"):
        register(
            "qpoases", v, "walkqp.qpoases_adapter:make_adapter", _requires_module("walkqp_qpoases")
        )


_register_builtins()


_EXTRA_DONE = False


def _register_other_qpsolvers() -> None:
    """Register ``cold`` for installed qpsolvers backends this module does not know.

    Done lazily (first call to :func:`list_backends` / :func:`make_adapter` /
    :func:`variants`) so that importing this module does not import every
    solver; such backends get no tuned settings, iteration count or warm
    variant (their wrappers were not reviewed).
    """
    global _EXTRA_DONE
    if _EXTRA_DONE:
        return
    _EXTRA_DONE = True
    for name in _qpsolvers_available():
        if name not in QPSOLVERS_BACKENDS and (name, "cold") not in _REGISTRY:
            register(name, "cold", _qpsolvers_factory(name))


def variants(backend: str) -> list[str]:
    """Registered variants of a backend (installed or not)."""
    _register_other_qpsolvers()
    backend = _ALIASES.get(backend, backend)
    return [v for (b, v) in _REGISTRY if b == backend]


def list_backends() -> tuple[list[tuple[str, str]], list[tuple[str, str, str]]]:
    """(available (backend, variant) pairs, skipped (backend, variant, reason))."""
    _register_other_qpsolvers()
    ok: list[tuple[str, str]] = []
    skipped: list[tuple[str, str, str]] = []
    for (b, v), entry in _REGISTRY.items():
        try:
            reason = entry.requires()
        except Exception as exc:  # noqa: BLE001
            reason = f"availability check failed: {exc}"
        if reason is None:
            ok.append((b, v))
        else:
            skipped.append((b, v, reason))
    return ok, skipped


def skipped() -> list[tuple[str, str]]:
    """One ``("backend (variant)", reason)`` note per registered pair that is unavailable."""
    return [(f"{b} ({v})", reason) for b, v, reason in list_backends()[1]]


def available() -> list[tuple[str, str]]:
    """Registered (backend, variant) pairs whose packages are installed."""
    return list_backends()[0]


def make_adapter(
    backend: str,
    variant: str = "cold",
    settings_profile: str = "default",
    time_limit: float | None = None,
    extra_settings: dict[str, Any] | None = None,
) -> Adapter:
    """Build an adapter.

    Parameters
    ----------
    backend : registered backend name (``"osqp"``, ``"walkqp"``, ...) or a
        ``"module:function"`` user callable.
    variant : ``"cold"``, ``"warm"``, ``"hot"``, ... (see :func:`variants`).
    settings_profile : one of :data:`PROFILES`.
    time_limit : per-solve time limit in seconds, passed to backends that
        have one (:data:`NATIVE_TIME_LIMIT`).
    extra_settings : backend settings overriding the profile's (and adapter
        options such as ``row_margin`` for hot adapters).

    Raises
    ------
    KeyError
        Unknown backend (the message lists the valid names).
    ValueError
        Unknown variant of a known backend, or unknown settings profile.
    BackendUnavailableError
        The backend is registered but its package is not installed.
    """
    if settings_profile not in PROFILES:
        raise ValueError(
            f"unknown settings profile {settings_profile!r}; valid profiles: {', '.join(PROFILES)}"
        )
    settings: dict[str, Any] = dict(extra_settings or {})
    settings["settings_profile"] = settings_profile
    settings["time_limit"] = time_limit
    if ":" in backend:
        factory = resolve_callable(backend)
        adapter = factory(variant, settings)
        _fill_identity(adapter, backend, variant, settings_profile)
        return adapter
    _register_other_qpsolvers()
    name = _ALIASES.get(backend, backend)
    known = sorted({b for (b, _v) in _REGISTRY})
    if name not in known:
        raise KeyError(
            f"unknown backend {backend!r}; valid backends: {', '.join(known)} "
            "(or a 'module:function' callable)"
        )
    entry = _REGISTRY.get((name, variant))
    if entry is None:
        raise ValueError(
            f"unknown variant {variant!r} for backend {name!r}; valid variants: "
            f"{', '.join(variants(name))}"
        )
    reason = entry.requires()
    if reason is not None:
        raise BackendUnavailableError(f"backend {name!r} ({variant}) unavailable: {reason}")
    factory = resolve_callable(entry.factory) if isinstance(entry.factory, str) else entry.factory
    adapter = factory(variant, settings)
    _fill_identity(adapter, name, variant, settings_profile)
    return adapter


def _fill_identity(adapter: Any, backend: str, variant: str, profile: str) -> None:
    for attr, val in (("backend", backend), ("variant", variant), ("settings_profile", profile)):
        if not getattr(adapter, attr, None):
            try:
                setattr(adapter, attr, val)
            except (AttributeError, TypeError):
                pass
