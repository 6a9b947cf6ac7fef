"""qpOASES adapters (online active-set strategy, Ferreau, Bock, Diehl 2008).

Two variants of the ``qpoases`` backend, built on the pybind11 binding
``walkqp_qpoases`` (native/qpoases_shim) and following the adapter contract
of :mod:`walkqp.backends` (usable as the user callable
``"walkqp.backends.qpoases:make_adapter"``):

``cold``
    A fresh ``SQProblem`` per window and ``init`` (qpOASES' initial homotopy
    from the empty working set).  Only the ``init`` call is timed; building the
    object goes to ``info["construct_s"]``.
``hot``
    One persistent ``SQProblem`` per sequence.  The first window, and every
    window after a reset, a failed or missing previous outcome, a previous
    window that is not the committed one, a change of the number of variables
    or a row count above the capacity, is an ``init`` (``info["setup"] =
    True``, ``info["init_reason"]``).  Every other window is an SQProblem
    *matrix* hot start ``hotstart(g, lbA, ubA, A=..., [H=...])`` of the
    committed solver state: ``A`` changes every window (the rows slide through
    the preview).  ``H`` is passed only when it changed (a new
    ``sampling_id``, e.g. every window of the ``variable`` scheme): a new
    sampling sequence is handled by the same matrix hot start, not by a
    re-init (``info["new_hessian"]``).

What a qpOASES matrix hot start reuses
--------------------------------------
With new matrices qpOASES (``SQProblem::setupNewAuxiliaryQP``) keeps the
previous primal-dual pair ``(x, y)`` and the working set *by constraint
index*, rebuilds its TQ and projected-Hessian Cholesky factorizations from
scratch with the new ``H`` and ``A`` while re-adding the old working set,
sets up an auxiliary QP for which the old ``(x, y)`` is optimal with that
working set, and runs the parametric homotopy from it to the new data.  The
working set and the iterate are reused, the factorizations are not: the
rebuild (dense ``Z' H Z`` of a ~145-dimensional null space) costs a few
milliseconds at 150 variables even when nWSR = 0, about what a cold ``init``
costs when few rows are active.

Mapping the working set across windows (row slots)
--------------------------------------------------
Because qpOASES keeps the working set by row index, handing it the rows in
their natural order would be wrong: the rows shift by ``p^1`` rows per window,
and index ``i`` would keep the *old* row ``i`` active (qpOASES then repairs
the working set in its homotopy: measured 8-14 nWSR per window instead of
0-4).  The shim does not expose qpOASES' guessed working sets
(``guessedBounds``/``guessedConstraints``), so the adapter keeps a
fixed-capacity row space of *slots* whose meaning is kept across windows:

* every inequality row has an identity (support polygon id, edge index,
  absolute time of its ZMP sample in microseconds); a row of the new window
  whose identity is in a slot of the committed state goes to that slot, so the
  slot's working-set status and multiplier are those of the same constraint
  one window earlier.  For the ``constant`` scheme this is exactly
  :func:`walkqp.backends.row_shift_map`; unlike that map it also matches the
  rows of ``fast`` sub-steps (whose samples do not all move by one) and the
  coinciding samples of ``variable`` sequences.  Equality rows (fast sampling,
  16c) are keyed by the variables they fix;
* rows without predecessor (the new last sample, a new polygon) take free
  slots, inactive in the committed state; an equality row only a slot whose
  bounds are finite on both sides (padding or a former equality row), any row
  only a slot with a finite upper bound (see :data:`PAD_BOUND`);
* a slot whose row left the window becomes a padding row, except when that row
  was *active* in the committed working set: then it is *released* for one
  window (``info["released"]``): it keeps its previous ``A`` row, with bounds
  :data:`RELEASE_SLACK` away from its committed value.  qpOASES re-adds it to
  the working set and its homotopy drops it at once (one nWSR each).  A zero
  row in an active slot would fail qpOASES' linear-independence test when the
  working set is re-added and leave a stale multiplier on an inactive
  constraint, which biases the solution of any later window that puts a real
  row in that slot;
* padding rows fill the capacity: zero rows with ``-PAD_BOUND <= 0 <=
  PAD_BOUND``, which can never be active.

After each hot start the adapter checks that no inactive slot with a nonzero
row carries a nonzero multiplier and that no released row is active
(``info["stale_duals"]``, ``info["released_active"]``); if that ever happens
the hot-start result is discarded and the window is solved by ``init``
(``info["fallback"] = True``, both calls' times in ``solve_s``, both nWSR in
``iterations``).  It did not happen on any built-in scenario.

The variables can be slotted the same way (adapter option ``shift_variables``,
default False): the jerk of axis ``a`` starting at absolute time ``t`` keeps
its slot and the new last jerk takes the slot of the departed one, so that the
iterate qpOASES starts from is the previous solution shifted by one sample.
It needs a permuted Hessian every window and measured no fewer nWSR (qpOASES'
auxiliary QP starts from the unshifted ``x`` just as well once the working set
is right), so it is off.

Capacity: the first window's row count (inequalities plus equalities) plus
``row_margin`` (default ``max(16, 10%)``, as the other hot adapters); a window
that needs more slots re-initialises with a new capacity.

Repeatability and timings
-------------------------
``solve`` never changes the committed state: it hot starts a ``copy()`` of
it.  The copy is made *outside* the timed region (``info["copy_s"]``, not in
``build_s`` either: it only exists to make repeats independent, like OSQP's
rho restore).  ``solve_s`` is ``time.perf_counter_ns`` around the one qpOASES
call (``hotstart`` or ``init``; qpOASES' own measure is
``info["qpoases_cputime_s"]``); ``build_s`` is the Python-side slot mapping
and matrix assembly.  ``commit`` adopts the solved copy of that window as the
new committed state when the outcome was found (otherwise the next window
re-initialises).  Windows are recognised by content, not object identity, so
the adapter also works inside :class:`walkqp.backends.isolation.IsolatedAdapter`.

Settings
--------
Every profile sets ``initialStatusBounds = ST_INACTIVE`` (:data:`BASE_OPTIONS`):
the QPs have no simple bounds, and with qpOASES' default ``ST_LOWER`` its
``init`` starts with all 150 variables fixed at a fictitious far lower bound
and spends one nWSR releasing each (measured on a nominal window: 154 nWSR
instead of 4, about ten times the time).  Pass ``initialStatusBounds =
"lower"`` to get qpOASES' behaviour back.

* ``default``: otherwise qpOASES' own defaults (``Options::setToDefault``:
  terminationTolerance = 5e6 EPS = 1.1e-9, far bounds, ramping, flipping
  bounds, drift correction, one refinement step).  Not the ``MPC`` preset,
  which trades robustness for speed (terminationTolerance 2.2e-7, no ramping,
  NZC tests or drift correction; measured errors up to 3e-9 against the reference
  instead of ~1e-14); ask for it with the extra setting ``preset = "MPC"``.
* ``high_accuracy``: the defaults with ``terminationTolerance = 1e-9`` (the
  benchmark's eps; qpOASES' default is already 1.1e-9, so the two profiles
  differ very little).  The ``reliable`` preset is not used: it gave the same
  solutions (errors ~1e-14 either way) and refactorizes the projected Hessian
  at every iteration.
* ``mid_accuracy`` / ``low_accuracy``: ``terminationTolerance`` 1e-6 / 1e-3
  (the relative homotopy length left when qpOASES stops).

``time_limit`` (seconds) is qpOASES' ``cputime`` argument (qpOASES measures
wall time; ``status = "timeout"`` when it runs out), ``max_iter`` its ``nWSR``
(default ``5 (nV + nC)``; ``"iteration_limit"``).  Any other extra setting is a
qpOASES option name (``terminationTolerance``, ``enableRamping``, ``preset``,
...).  Adapter options: ``row_margin``, ``shift_variables``.

qpOASES 3.2 crashes (null pointer in ``updateActivitiesForHotstart``) on any
hot start without simple bounds when far bounds are disabled; the adapter
therefore always passes ``lb = -INFTY``, ``ub = +INFTY`` explicitly.

Outcome
-------
``x`` the primal solution; ``z`` the multipliers of the ``G`` rows in
qpsolvers' convention, ``z >= 0`` (qpOASES' multiplier is negative at an upper
bound: ``z = -y``); ``y`` those of the equality rows with the sign of
``P x + q + G'z + A'y = 0`` (also ``-y`` of qpOASES); ``iterations`` the nWSR
used; ``working_set`` / ``n_active`` the ``G`` rows in qpOASES' final working
set; ``active_set_changes`` the size of the symmetric difference between the
working set the solve began with (the committed slots' statuses for a hot
start, empty for ``init``) and the final one, over all slots (G, equality and
released rows): a lower bound on the additions plus removals qpOASES made
(each of its nWSR iterations adds or removes at most one constraint; rows
re-added when the auxiliary QP is set up are not counted).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from walkqp.backends.base import BaseAdapter
from walkqp.backends.contract import Adapter, SolveOutcome
from walkqp.backends.padding import _capacity
from walkqp.backends.settings import PROFILES
from walkqp.mpc.qp import WindowQP

__all__ = [
    "QpoasesAdapter",
    "make_adapter",
    "row_keys",
    "variable_keys",
    "BASE_OPTIONS",
    "QPOASES_PROFILES",
    "PAD_BOUND",
    "RELEASE_SLACK",
]

BACKEND = "qpoases"

#: qpOASES options set for every profile: the window QPs have no simple
#: bounds (lb = ub = None), and with qpOASES' default ``initialStatusBounds =
#: ST_LOWER`` its ``init`` starts with every variable fixed at a fictitious
#: (far) lower bound and spends one nWSR per variable releasing them.
BASE_OPTIONS: dict[str, Any] = {"initialStatusBounds": "inactive"}

#: qpOASES options of each settings profile (on top of qpOASES' defaults and
#: :data:`BASE_OPTIONS`).
QPOASES_PROFILES: dict[str, dict[str, Any]] = {
    "default": {},
    "low_accuracy": {"terminationTolerance": 1e-3},
    "mid_accuracy": {"terminationTolerance": 1e-6},
    "high_accuracy": {"terminationTolerance": 1e-9},
}

#: Bounds of the padding (zero) rows: ``-PAD_BOUND <= 0 <= PAD_BOUND`` holds
#: strictly for every x, so they can never be active.  Finite on purpose:
#: qpOASES moves a slot's bounds linearly from their current to their new
#: values, so a slot whose bound is (far-)infinite (``INFTY``, or the far
#: bound ~1e6 qpOASES substitutes for it) and that receives a real row would
#: lose the row's bound to cancellation; padding with finite bounds is safe to
#: hand any row.
PAD_BOUND = 1.0

#: A released row ``a`` (a departed row that was active) gets the bounds
#: ``v -+ RELEASE_SLACK * max(1, |v|)`` around its value ``v = a x`` at the
#: committed solution (finite: qpOASES crashes on an *active* constraint whose
#: bounds are both infinite when far bounds are disabled).
RELEASE_SLACK = 1e3

_TIME_KEYS = ("time_limit", "cputime")
_US = 1e6  # keys use absolute times in microseconds


# --------------------------------------------------------------------------
# Row and variable identities
# --------------------------------------------------------------------------


def variable_keys(qp: WindowQP) -> np.ndarray:
    """Identity of each variable: (start time of its interval in us) * 2 + axis.

    ``x = [U^x; U^y]`` with ``N`` jerks per axis; jerk ``k`` acts on the
    interval ending at ``sample_times[k]``.  Falls back to the index when the
    layout does not describe ``2 N`` variables.
    """
    n = qp.n_vars
    try:
        L = qp.layout
        N = int(L.n_samples)
        if 2 * N != n:
            raise ValueError
        start = np.asarray(L.sample_times, float) - np.asarray(L.intervals, float)
        t = np.rint(start * _US).astype(np.int64)
        return np.concatenate([2 * t, 2 * t + 1])
    except (AttributeError, TypeError, ValueError):
        return -1 - np.arange(n, dtype=np.int64)


def row_keys(qp: WindowQP, vkeys: np.ndarray | None = None) -> tuple[list, list]:
    """Identities of the inequality rows and of the equality rows.

    Inequality row: ``(polygon id, edge index, time of its sample in us)``.
    Equality row: ``("eq", identities of the variables it involves)``.
    Without layout bookkeeping the row index is the key (no row matching
    beyond a plain index).
    """
    if vkeys is None:
        vkeys = variable_keys(qp)
    try:
        L = qp.layout
        ts = np.rint(np.asarray(L.sample_times, float) * _US).astype(np.int64)
        rs = np.asarray(L.row_sample, int)
        rp = np.asarray(L.row_polygon, int)
        re = np.asarray(L.row_edge, int)
        if not (rs.shape == rp.shape == re.shape == (qp.n_ineq,)):
            raise ValueError
        gk = list(zip(rp.tolist(), re.tolist(), ts[rs].tolist(), strict=True))
    except (AttributeError, TypeError, ValueError, IndexError):
        gk = [("row", i) for i in range(qp.n_ineq)]
    ek: list = []
    if qp.A is not None:
        for i, row in enumerate(np.asarray(qp.A)):
            nz = np.flatnonzero(row)
            ek.append(("eq", tuple(vkeys[nz].tolist())) if nz.size else ("eq-zero", i))
    return gk, ek


def _match(old_keys: list, new_keys: list) -> np.ndarray:
    """For each new key, the index of the same key among ``old_keys`` (or -1).

    Keys occurring more than once on either side are not matched.
    """
    first: dict = {}
    dup: set = set()
    for j, k in enumerate(old_keys):
        if k is None:
            continue
        if k in first:
            dup.add(k)
        else:
            first[k] = j
    out = np.full(len(new_keys), -1, dtype=int)
    seen: dict = {}
    for i, k in enumerate(new_keys):
        if k in seen:
            dup.add(k)
            out[seen[k]] = -1
            continue
        seen[k] = i
        if k not in dup:
            out[i] = first.get(k, -1)
    return out


def _same_window(a: WindowQP | None, b: WindowQP | None) -> bool:
    """Whether two WindowQP objects are the same window (also across pickling)."""
    if a is None or b is None:
        return False
    if a is b:
        return True
    try:
        return (
            a.index == b.index
            and a.name == b.name
            and a.sampling_id == b.sampling_id
            and a.n_vars == b.n_vars
            and a.n_ineq == b.n_ineq
            and a.n_eq == b.n_eq
            and np.array_equal(a.q, b.q)
            and np.array_equal(a.h, b.h)
        )
    except (AttributeError, TypeError, ValueError):
        return False


# --------------------------------------------------------------------------
# Solver state
# --------------------------------------------------------------------------


@dataclass
class _State:
    """One solved qpOASES object and what its slots mean."""

    solver: Any
    n: int
    cap: int
    var_slot: np.ndarray  # var_slot[k] = slot of variable k
    var_keys: list  # per variable slot
    row_keys: list  # per row slot (None: padding / released)
    g_slots: np.ndarray  # slot of each G row
    e_slots: np.ndarray  # slot of each equality row
    H: np.ndarray  # Hessian in slot order (as handed to qpOASES)
    A: np.ndarray  # constraint matrix in slot order
    lbA: np.ndarray | None = None  # bounds handed to qpOASES, per row slot
    ubA: np.ndarray | None = None
    status: np.ndarray | None = None  # working set per row slot (-1, 0, +1)
    dual: np.ndarray | None = None  # qpOASES multiplier per row slot
    released: np.ndarray | None = None  # slots released in this solve
    x: np.ndarray | None = None  # primal solution in slot order
    qp: WindowQP | None = None


class QpoasesAdapter(BaseAdapter):
    """qpOASES ``cold`` (init per window) or ``hot`` (matrix hot start) adapter."""

    adapter_keys = ("row_margin", "shift_variables", "max_iter")

    def __init__(self, variant: str = "hot", settings: dict[str, Any] | None = None) -> None:
        if variant not in ("cold", "hot"):
            raise ValueError(f"qpoases variants are cold, hot; got {variant!r}")
        super().__init__(BACKEND, variant, settings)
        import walkqp_qpoases

        self._q = walkqp_qpoases
        kw = dict(self.solver_kwargs)
        for k in _TIME_KEYS:  # a time limit added by solver_settings, if ever
            v = kw.pop(k, None)
            if v is not None and self.time_limit is None:
                self.time_limit = float(v)
        kw.pop("verbose", None)
        opts = dict(BASE_OPTIONS)
        opts.update(QPOASES_PROFILES.get(self.settings_profile, {}))
        opts.update(kw)
        self.options: dict[str, Any] = opts
        # fail early on unknown option names
        walkqp_qpoases.SQProblem(1, 0, True, self.options or None)
        mi = self.adapter_options.get("max_iter")
        self.max_iter: int | None = None if mi is None else int(mi)
        self.shift_variables = bool(self.adapter_options.get("shift_variables", False))
        self.reset()

    # ----------------------------------------------------------------- state
    def reset(self) -> None:
        self._state: _State | None = None
        self._pending: _State | None = None

    def commit(self, qp: WindowQP, outcome: SolveOutcome) -> None:
        pending, self._pending = self._pending, None
        if self.variant != "hot":
            return
        if (
            pending is not None
            and outcome is not None
            and outcome.found
            and _same_window(pending.qp, qp)
        ):
            self._state = pending
        else:
            self._state = None

    # ------------------------------------------------------------- helpers
    def _nwsr(self, n: int, rows: int) -> int:
        return self.max_iter if self.max_iter is not None else 5 * (n + rows)

    def _free_bounds(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Explicit lb = -INFTY, ub = +INFTY (the variables have no bounds).

        Passed instead of None: qpOASES 3.2's ``updateActivitiesForHotstart``
        reads ``lb_new[i]`` without a null check, which crashes every hot start
        with ``lb = None`` when far bounds are disabled (``enableFarBounds =
        False``; with far bounds it reads its own far-bound copies).
        """
        inf = self._q.INFTY
        return np.full(n, -inf), np.full(n, inf)

    def _cputime(self) -> float | None:
        tl = self.time_limit
        return float(tl) if tl is not None and math.isfinite(tl) and tl > 0 else None

    def _status_of(self, code: int, cputime_used: float) -> str:
        q = self._q
        simple = q.simple_status(code)
        if code == q.SUCCESSFUL_RETURN:
            return "optimal"
        if simple == 1:
            tl = self._cputime()
            return "timeout" if tl is not None and cputime_used >= tl else "iteration_limit"
        if simple == -2:
            return "infeasible"
        if simple == -3:
            return "unbounded"
        return "failed"

    # ------------------------------------------------------------- solving
    def _solve(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome:
        tb = time.perf_counter_ns()
        st = self._state
        if self.variant != "hot":
            return self._solve_init(qp, tb, reason="cold")
        if st is None:
            reason = "first window"
        elif previous is None or not previous.found:
            reason = "no previous solution"
        elif not _same_window(previous_qp, st.qp):
            reason = "previous window is not the committed one"
        elif st.n != qp.n_vars:
            reason = "number of variables changed"
        else:
            plan = self._plan_hot(qp, st)
            if plan is not None:
                return self._solve_hot(qp, st, plan, tb)
            reason = "capacity exceeded"
        return self._solve_init(qp, tb, reason=reason)

    def _layout_init(self, qp: WindowQP, cap: int) -> _State:
        """Natural slot order: G rows, then equality rows, then padding."""
        n, m, meq = qp.n_vars, qp.n_ineq, qp.n_eq
        vkeys = variable_keys(qp)
        gk, ek = row_keys(qp, vkeys)
        keys: list = [None] * cap
        keys[:m] = gk
        keys[m : m + meq] = ek
        A = np.zeros((cap, n))
        A[:m] = qp.G
        if meq:
            A[m : m + meq] = qp.A
        return _State(
            solver=None,
            n=n,
            cap=cap,
            var_slot=np.arange(n),
            var_keys=vkeys.tolist(),
            row_keys=keys,
            g_slots=np.arange(m),
            e_slots=np.arange(m, m + meq),
            H=np.array(qp.P, dtype=float, order="C", copy=True),
            A=A,
            qp=qp,
        )

    def _bounds(
        self, qp: WindowQP, ns: _State, released: np.ndarray | None = None, st: _State | None = None
    ) -> None:
        """lbA, ubA per slot: G rows (-INFTY, h], equality rows [b, b],
        released rows around their committed value, padding [-PAD, +PAD]."""
        inf = self._q.INFTY
        lbA = np.full(ns.cap, -PAD_BOUND)
        ubA = np.full(ns.cap, PAD_BOUND)
        lbA[ns.g_slots] = -inf
        ubA[ns.g_slots] = qp.h
        if qp.n_eq:
            lbA[ns.e_slots] = qp.b
            ubA[ns.e_slots] = qp.b
        if released is not None and released.size and st is not None:
            v = ns.A[released] @ st.x
            slack = RELEASE_SLACK * np.maximum(1.0, np.abs(v))
            lbA[released] = v - slack
            ubA[released] = v + slack
        ns.lbA, ns.ubA = lbA, ubA

    def _solve_init(self, qp: WindowQP, tb: int, reason: str) -> SolveOutcome:
        q = self._q
        n, rows = qp.n_vars, qp.n_ineq + qp.n_eq
        if self.variant == "hot":
            cap = _capacity(rows, self.adapter_options.get("row_margin"))
        else:
            cap = rows
        ns = self._layout_init(qp, cap)
        self._bounds(qp, ns)
        g = np.array(qp.q, dtype=float, copy=True)
        lb, ub = self._free_bounds(n)
        nwsr = self._nwsr(n, cap)
        build_s = (time.perf_counter_ns() - tb) * 1e-9
        tc = time.perf_counter_ns()
        solver = q.SQProblem(n, cap, True, self.options or None)
        construct_s = (time.perf_counter_ns() - tc) * 1e-9
        t0 = time.perf_counter_ns()
        code, used, cpu = solver.init(ns.H, g, ns.A, ns.lbA, ns.ubA, lb, ub, nwsr, self._cputime())
        t1 = time.perf_counter_ns()
        ns.solver = solver
        info: dict[str, Any] = {
            "setup": self.variant == "hot",
            "init_reason": reason if self.variant == "hot" else "cold",
            "capacity": cap,
            "construct_s": construct_s,
        }
        start = np.zeros(cap, dtype=int)
        return self._finish(qp, ns, code, used, cpu, (t1 - t0) * 1e-9, build_s, start, info)

    def _plan_hot(self, qp: WindowQP, st: _State) -> dict[str, Any] | None:
        """Slot assignment of the new window against the committed state."""
        n, m = qp.n_vars, qp.n_ineq
        vkeys = variable_keys(qp)
        if self.shift_variables:
            vm = _match(st.var_keys, vkeys.tolist())
            var_slot = np.full(n, -1, dtype=int)
            used = np.zeros(n, dtype=bool)
            ok = vm >= 0
            var_slot[ok] = vm[ok]
            used[vm[ok]] = True
            free = np.flatnonzero(~used)
            var_slot[~ok] = free[: int(np.count_nonzero(~ok))]
        else:
            var_slot = np.arange(n)
        var_keys = [None] * n
        for k, s in enumerate(var_slot.tolist()):
            var_keys[s] = int(vkeys[k])
        gk, ek = row_keys(qp, vkeys)
        new_keys = gk + ek
        rm = _match(st.row_keys, new_keys)
        status = st.status if st.status is not None else np.zeros(st.cap, dtype=int)
        taken = np.zeros(st.cap, dtype=bool)
        taken[rm[rm >= 0]] = True
        # departed rows that were active: released for one window
        had_key = np.array([k is not None for k in st.row_keys], dtype=bool)
        released = np.flatnonzero(had_key & ~taken & (status != 0))
        free = ~taken
        free[released] = False
        if st.released is not None:
            free[st.released] = False  # far bounds: padding first, then reuse
        free &= status == 0
        if st.dual is not None:
            free &= st.dual == 0.0  # a stale multiplier: keep the slot a zero row
        # qpOASES moves a bound linearly from its current to its new value:
        # never hand a slot whose current bound is (far-)infinite a finite one
        inf = self._q.INFTY
        up_ok = st.ubA < inf
        lo_ok = st.lbA > -inf
        slots = rm.copy()
        ue = m + np.flatnonzero(rm[m:] < 0)
        ug = np.flatnonzero(rm[:m] < 0)
        cand_e = np.flatnonzero(free & up_ok & lo_ok)
        if ue.size > cand_e.size:
            return None  # capacity exceeded: re-init
        slots[ue] = cand_e[: ue.size]
        free[cand_e[: ue.size]] = False
        cand_g = np.flatnonzero(free & up_ok)
        if ug.size > cand_g.size:
            return None
        slots[ug] = cand_g[: ug.size]
        keys: list = [None] * st.cap
        for i, s in enumerate(slots.tolist()):
            keys[s] = new_keys[i]
        return {
            "var_slot": var_slot,
            "var_keys": var_keys,
            "slots": slots,
            "row_keys": keys,
            "released": released,
            "matched": int(np.count_nonzero(rm >= 0)),
            "start": status.copy(),
            "m": m,
        }

    def _solve_hot(self, qp: WindowQP, st: _State, plan: dict[str, Any], tb: int) -> SolveOutcome:
        n, m, cap = qp.n_vars, plan["m"], st.cap
        vs = plan["var_slot"]
        slots = plan["slots"]
        ns = _State(
            solver=None,
            n=n,
            cap=cap,
            var_slot=vs,
            var_keys=plan["var_keys"],
            row_keys=plan["row_keys"],
            g_slots=slots[:m],
            e_slots=slots[m:],
            H=np.empty((n, n)),
            A=np.zeros((cap, n)),
            qp=qp,
        )
        identity = bool(np.array_equal(vs, np.arange(n)))
        if identity:
            ns.H[...] = qp.P
            ns.A[ns.g_slots] = qp.G
            if qp.n_eq:
                ns.A[ns.e_slots] = qp.A
        else:
            ns.H[np.ix_(vs, vs)] = qp.P
            ns.A[np.ix_(ns.g_slots, vs)] = qp.G
            if qp.n_eq:
                ns.A[np.ix_(ns.e_slots, vs)] = qp.A
        rel = plan["released"]
        if rel.size:
            ns.A[rel] = st.A[rel]
        self._bounds(qp, ns, rel, st)
        g = np.empty(n)
        g[vs] = qp.q
        H_arg = None if np.array_equal(ns.H, st.H) else ns.H
        lb, ub = self._free_bounds(n)
        nwsr = self._nwsr(n, cap)
        cputime = self._cputime()
        build_s = (time.perf_counter_ns() - tb) * 1e-9
        tc = time.perf_counter_ns()
        solver = st.solver.copy()
        copy_s = (time.perf_counter_ns() - tc) * 1e-9
        if H_arg is None:
            ns.H = st.H  # unchanged: share the committed array
        t0 = time.perf_counter_ns()
        code, used, cpu = solver.hotstart(g, ns.lbA, ns.ubA, lb, ub, nwsr, cputime, H_arg, ns.A)
        t1 = time.perf_counter_ns()
        ns.solver = solver
        info: dict[str, Any] = {
            "setup": False,
            "capacity": cap,
            "copy_s": copy_s,
            "new_hessian": H_arg is not None,
            "matched_rows": plan["matched"],
            "released": int(rel.size),
            "warm_active": int(np.count_nonzero(plan["start"])),
        }
        ns.released = rel
        solve_s = (t1 - t0) * 1e-9
        out = self._finish(qp, ns, code, used, cpu, solve_s, build_s, plan["start"], info)
        stale = info.get("stale_duals", 0) + info.get("released_active", 0)
        if stale:
            # hot-start result biased by a stale multiplier (or a released row
            # still active): discard it and re-solve by init
            retry = self._solve_init(qp, time.perf_counter_ns(), reason="stale duals")
            retry.solve_s += solve_s
            retry.info.update(
                {
                    "fallback": True,
                    "stale_duals": stale,
                    "hot_iterations": out.iterations,
                    "hot_solve_s": solve_s,
                    "copy_s": copy_s,
                }
            )
            retry.iterations = (retry.iterations or 0) + (out.iterations or 0)
            return retry
        return out

    def _finish(
        self,
        qp: WindowQP,
        ns: _State,
        code: int,
        used: int,
        cpu: float,
        solve_s: float,
        build_s: float,
        start: np.ndarray,
        info: dict[str, Any],
    ) -> SolveOutcome:
        q = self._q
        n = ns.n
        info.update(
            {
                "raw_status": q.message(code) or str(code),
                "return_code": int(code),
                "qpoases_cputime_s": float(cpu),
                "nwsr": int(used),
            }
        )
        status = self._status_of(code, cpu)
        found = status == "optimal"
        self._pending = None
        if not found:
            out = SolveOutcome.failure(
                status, f"qpOASES: {info['raw_status']} ({code})", solve_s=solve_s
            )
            out.build_s, out.iterations, out.info = build_s, int(used), info
            if status in ("iteration_limit", "timeout"):
                # stopped by nWSR or cputime: the homotopy's current point, optimal
                # for an intermediate QP between the previous and this window's data
                try:
                    x_slot = np.asarray(ns.solver.get_primal(), dtype=float)
                    out.x = x_slot[ns.var_slot]
                except Exception as exc:  # noqa: BLE001 - no iterate to hand on
                    info["iterate_error"] = f"{type(exc).__name__}: {exc}"
            return out
        x_slot = np.asarray(ns.solver.get_primal(), dtype=float)
        dual = np.asarray(ns.solver.get_dual(), dtype=float)[n:]
        ws = np.rint(np.asarray(ns.solver.working_set_constraints(), dtype=float)).astype(int)
        ns.status = ws
        ns.dual = dual
        ns.x = x_slot
        # an inactive slot with a nonzero row must carry a zero multiplier
        inactive_rows = (ws == 0) & np.any(ns.A != 0.0, axis=1)
        stale = int(np.count_nonzero(inactive_rows & (dual != 0.0)))
        if stale:
            info["stale_duals"] = stale
        if ns.released is not None and ns.released.size:
            ract = int(np.count_nonzero(ws[ns.released] != 0))
            if ract:
                info["released_active"] = ract
        x = x_slot[ns.var_slot]
        z = -dual[ns.g_slots]
        y = -dual[ns.e_slots] if qp.n_eq else np.zeros(0)
        g_active = ws[ns.g_slots] != 0
        working_set = np.flatnonzero(g_active)
        changes = int(np.count_nonzero((start != 0) != (ws != 0)))
        if self.variant == "hot":
            self._pending = ns
        return SolveOutcome(
            x=x,
            y=y if qp.n_eq else None,
            z=z,
            status="optimal",
            found=True,
            solve_s=solve_s,
            build_s=build_s,
            wall_s=math.nan,
            iterations=int(used),
            active_set_changes=changes,
            n_active=int(working_set.size),
            working_set=working_set,
            info=info,
        )


def make_adapter(
    variant: str,
    settings: dict[str, Any] | None = None,
    settings_profile: str = "high_accuracy",
    **kw: Any,
) -> Adapter:
    """A qpOASES adapter (``variant`` ``"cold"`` or ``"hot"``).

    ``settings`` is the dict a :mod:`walkqp.backends` factory receives (its
    reserved keys ``settings_profile`` and ``time_limit`` win over the
    ``settings_profile`` argument); ``kw`` are further settings (``time_limit``,
    ``max_iter``, ``row_margin``, ``shift_variables`` or qpOASES option names).
    Usable as the user callable ``"walkqp.backends.qpoases:make_adapter"``.
    """
    s: dict[str, Any] = dict(settings or {})
    s.update(kw)
    if s.get("settings_profile") is None:
        s["settings_profile"] = settings_profile
    if s["settings_profile"] not in PROFILES:
        raise ValueError(
            f"unknown settings profile {s['settings_profile']!r}; valid profiles: {', '.join(PROFILES)}"
        )
    return QpoasesAdapter(variant, s)
