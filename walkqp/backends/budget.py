"""Real-time budgets: how much a solver may do in one control period, per backend.

A real controller must act every control period (Section II, step ii): when
its QP solver runs out of time it applies whatever it holds.  A
:class:`Budget` is that limit for one solve:

``iterations:K``
    at most K iterations of the backend's own kind (active-set changes of a
    primal or dual active-set method, ADMM or interior-point iterations):
    machine-independent, the reproducible budget;
``time:T``
    at most T seconds of wall time for the solve;
``none``
    no budget (the backend's own limits only); ``iterations:inf`` and
    ``time:inf`` mean the same.

Each backend takes a budget through its own native option where it has one
(:data:`BUDGET_OPTIONS`: one line per backend, a function ``budget -> extra
settings``).  The key ``"time_limit"`` in that table stands for the reserved
per-solve time limit of the adapter contract, which every time-honouring
backend already maps to its native name (``cputime`` of qpOASES,
``time_limit_secs`` of SCS, ...; :data:`walkqp.backends.settings.NATIVE_TIME_LIMIT`).
:func:`honours` says which budget kinds a backend takes natively; a backend
that honours neither (quadprog) runs unbounded, and the closed-loop driver
enforces a time budget from outside (an answer later than the budget arrives
too late: the controller never had it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

KINDS = ("iterations", "time", "none")


class BudgetError(ValueError):
    """A budget text that cannot be parsed."""


@dataclass(frozen=True)
class Budget:
    """One per-solve budget: ``kind`` in :data:`KINDS` and its ``value``.

    ``value`` is K (iterations, a positive integer) or T (seconds, positive);
    ``math.inf`` for ``none``.
    """

    kind: str
    value: float

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise BudgetError(f"unknown budget kind {self.kind!r} (valid: {', '.join(KINDS)})")
        if self.kind == "none":
            object.__setattr__(self, "value", math.inf)
        elif not self.value > 0 or math.isinf(self.value):
            raise BudgetError(f"a {self.kind} budget must be positive and finite, got {self.value}")
        elif self.kind == "iterations" and self.value != int(self.value):
            raise BudgetError(f"an iteration budget must be an integer, got {self.value}")

    @property
    def active(self) -> bool:
        """False for ``none``."""
        return self.kind != "none"

    @property
    def label(self) -> str:
        """``iterations:2``, ``time:0.0005`` or ``none`` (the ``budget`` column)."""
        if self.kind == "none":
            return "none"
        if self.kind == "iterations":
            return f"iterations:{int(self.value)}"
        return f"time:{self.value:g}"

    @property
    def iterations(self) -> int | None:
        """K for an iteration budget, else None."""
        return int(self.value) if self.kind == "iterations" else None

    @property
    def seconds(self) -> float | None:
        """T for a time budget, else None."""
        return float(self.value) if self.kind == "time" else None

    def __str__(self) -> str:
        return self.label


NO_BUDGET = Budget("none", math.inf)


def _parse_value(kind: str, text: str, spec: str) -> Budget:
    text = text.strip().lower()
    if text in ("inf", "unlimited", "none"):
        return NO_BUDGET
    try:
        value = float(text)
    except ValueError:
        raise BudgetError(f"budget {spec!r}: cannot read {text!r} as a number") from None
    try:
        return Budget(kind, value)
    except BudgetError as exc:
        raise BudgetError(f"budget {spec!r}: {exc}") from None


def parse_budgets(specs: str | Iterable[str]) -> list[Budget]:
    """Budgets from ``"iterations:1,2,3,inf"``, ``"time:0.0005"``, ``"none"``, or a list of them.

    A comma-separated list keeps the kind of the last ``kind:`` prefix, so
    ``"iterations:1,2,time:0.001"`` is two iteration budgets and one time
    budget.  ``inf`` (or ``unlimited``) is :data:`NO_BUDGET`.  Duplicates are
    dropped, the order is kept.

    Raises
    ------
    BudgetError
        An unknown kind, a value that is not a number, a non-positive value,
        a non-integer iteration count, or a bare number before any kind.
    """
    if isinstance(specs, str):
        specs = [specs]
    out: list[Budget] = []
    for spec in specs:
        kind: str | None = None
        for part in spec.split(","):
            part = part.strip()
            if not part:
                continue
            if part.lower() == "none":
                out.append(NO_BUDGET)
                continue
            if ":" in part:
                k, _, v = part.partition(":")
                kind = k.strip().lower()
                if kind not in ("iterations", "time"):
                    raise BudgetError(
                        f"budget {spec!r}: unknown kind {k!r} (use iterations:K, time:SECONDS or none)"
                    )
                out.append(_parse_value(kind, v, spec))
            elif kind is None:
                raise BudgetError(f"budget {spec!r}: {part!r} has no kind (iterations: or time:)")
            else:
                out.append(_parse_value(kind, part, spec))
    return list(dict.fromkeys(out))


def _native(
    iterations: str | None = None, time: bool = False, offset: int = 0
) -> Callable[[Budget], dict]:
    """The settings of a backend whose iteration option is ``iterations`` (None: none).

    ``offset`` is added to K where the option counts otherwise than the
    iteration count the backend reports (qpmad: ``max_iter = m`` reports m + 1).
    """

    def settings(b: Budget) -> dict[str, Any]:
        if b.kind == "iterations" and iterations is not None:
            return {iterations: int(b.value) + offset}
        if b.kind == "time" and time:
            return {"time_limit": float(b.value)}
        return {}

    settings.iterations_key = iterations  # type: ignore[attr-defined]
    settings.time = time  # type: ignore[attr-defined]
    return settings


#: backend -> function(budget) -> extra settings (native option names).
#: ``time_limit`` is the contract's reserved per-solve limit (see the module docstring).
BUDGET_OPTIONS: dict[str, Callable[[Budget], dict[str, Any]]] = {
    "walkqp": _native("max_iter", time=True),  # solve_active_set(max_iter, time_limit)
    "qpoases": _native("max_iter", time=True),  # nWSR and cputime
    "daqp": _native("iter_limit", time=True),
    # SolverParameters.max_iter; qpmad counts the unconstrained minimum as an iteration
    "pyqpmad": _native("max_iter", offset=-1),
    "osqp": _native("max_iter", time=True),
    "proxqp": _native("max_iter"),  # Settings.max_iter (outer ALM iterations)
    "highs": _native("qp_iteration_limit", time=True),
    "clarabel": _native("max_iter", time=True),
    "piqp": _native("max_iter"),
    "scs": _native("max_iters", time=True),  # time_limit_secs
    "ecos": _native("max_iters"),
    "cvxopt": _native("maxiters"),
    "qpalm": _native("max_iter", time=True),
    "hpipm": _native("iter_max"),  # d_ocp_qp_ipm_arg_set_iter_max; no time limit
    "quadprog": _native(),  # no limit at all: runs unbounded
}


def honours(backend: str) -> frozenset[str]:
    """The budget kinds ``backend`` takes natively (``{"iterations", "time"}``, a subset, or none)."""
    f = BUDGET_OPTIONS.get(backend)
    if f is None:
        return frozenset()
    kinds = set()
    if getattr(f, "iterations_key", None) is not None:
        kinds.add("iterations")
    if getattr(f, "time", False):
        kinds.add("time")
    return frozenset(kinds)


def enforcement(backend: str, budget: Budget) -> str:
    """How ``budget`` is enforced on ``backend``: ``native``, ``outside`` or ``unbounded``.

    ``none`` for no budget; ``native`` when the backend takes it through its
    own option; ``outside`` for a time budget on a backend without a time
    limit (an answer later than the budget is discarded by the controller);
    ``unbounded`` for an iteration budget on a backend without an iteration
    limit (it runs to the end; its iteration count shows how far over it went).
    """
    if not budget.active:
        return "none"
    if budget.kind in honours(backend):
        return "native"
    return "outside" if budget.kind == "time" else "unbounded"


def budget_settings(backend: str, budget: Budget | None) -> dict[str, Any]:
    """Extra settings that give ``budget`` to ``backend`` (empty if it has no such option)."""
    if budget is None or not budget.active:
        return {}
    f = BUDGET_OPTIONS.get(backend)
    return dict(f(budget)) if f is not None else {}


#: Relative slack of the ignored-time-budget test: solvers read their clock
#: once per iteration, so a natively time-limited solve ends up to one
#: iteration late; a solve longer than (1 + slack) T did not honour T.
TIME_SLACK = 0.5


def budget_ignored(budget: Budget, iterations: int | None, solve_s: float) -> bool:
    """Whether an outcome shows the backend did not stop at its budget.

    Iterations: the reported count exceeds K.  Time: the solve took longer than
    ``(1 + TIME_SLACK) T``.  False without a budget, or without the count.
    """
    if budget.kind == "iterations":
        return iterations is not None and iterations > budget.value
    if budget.kind == "time":
        return math.isfinite(solve_s) and solve_s > (1.0 + TIME_SLACK) * budget.value
    return False
