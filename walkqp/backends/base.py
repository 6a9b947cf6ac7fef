"""The base adapter: catch everything, check for NaN, time the whole call.

A backend adapter derives from :class:`BaseAdapter` and implements ``_solve``;
the base turns any exception into ``status='error'`` with its text, a non-finite
``x`` into ``status='non_finite'``, and fills ``wall_s``.
"""

from __future__ import annotations

import math
import time
import warnings
from typing import Any

from walkqp.backends.budget import NO_BUDGET, Budget, budget_settings
from walkqp.backends.contract import SolveOutcome, sanitize_outcome
from walkqp.backends.settings import solver_settings
from walkqp.mpc.qp import WindowQP

_RESERVED_KEYS = ("settings_profile", "time_limit", "budget", "formulation")


class BaseAdapter:
    """Implements the contract's error handling around :meth:`_solve`.

    Subclasses implement ``_solve(qp, previous, previous_qp) -> SolveOutcome``
    and, if they keep state, ``reset`` and ``commit``.  ``settings`` is the
    dict a factory receives: the reserved keys ``settings_profile`` and
    ``time_limit`` plus extra settings; ``adapter_keys`` names extra settings
    consumed by the adapter itself rather than passed to the solver.  The
    reserved key ``budget`` (a :class:`walkqp.backends.budget.Budget`) becomes
    the backend's native limit (:data:`walkqp.backends.budget.BUDGET_OPTIONS`):
    a time budget T lowers the per-solve time limit to T, an iteration budget
    sets the backend's iteration option (explicit extra settings win).
    """

    adapter_keys: tuple[str, ...] = ()

    def __init__(self, backend: str, variant: str, settings: dict[str, Any] | None = None) -> None:
        settings = dict(settings or {})
        self.backend = backend
        self.variant = variant
        self.settings_profile = str(settings.get("settings_profile", "default"))
        #: the form of the window this adapter is handed (walkqp.mpc.forms)
        self.formulation = str(settings.get("formulation", "condensed"))
        tl = settings.get("time_limit")
        self.time_limit: float | None = None if tl is None else float(tl)
        budget = settings.get("budget")
        self.budget: Budget = budget if isinstance(budget, Budget) else NO_BUDGET
        native = budget_settings(backend, self.budget)
        if "time_limit" in native:
            t = float(native.pop("time_limit"))
            self.time_limit = t if self.time_limit is None else min(self.time_limit, t)
        extra = {k: v for k, v in settings.items() if k not in _RESERVED_KEYS}
        extra = {**native, **extra}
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
