"""Which form of the window QP each (backend, variant) takes (:mod:`walkqp.mpc.forms`).

Every adapter takes the ``condensed`` window (:class:`walkqp.mpc.qp.WindowQP`).
An adapter listed here also takes a formed window
(:class:`walkqp.mpc.forms.FormedQP`, ``sparse`` or ``partial:M``): CSC P, G,
A, the jerks at ``u_index``.  The runner forms the window before the solve
(its build is timed as ``window_build_s``) and maps the outcome back to U
(:func:`walkqp.mpc.forms.to_condensed`) before any metric reads it.

``cold``/``warm`` through qpsolvers take sparse matrices where qpsolvers
lists the solver in ``qpsolvers.sparse_solvers`` (OSQP, Clarabel, PIQP's and
ProxQP's sparse back ends, QPALM, SCS, ECOS, HiGHS, Gurobi, CVXOPT, KVXOPT,
...); the dense-only solvers (quadprog, qpmad, DAQP, qpOASES, the home-grown
walkqp) take the condensed window only.  Of the native hot adapters, OSQP's
and PIQP's have a sparse path (:mod:`walkqp.backends.osqp_formed`,
:mod:`walkqp.backends.piqp_formed`); the others (ProxQP, HiGHS, Gurobi, DAQP,
qpmad, quadprog, qpOASES) are condensed only.

A backend that reads the window's OCP itself (:func:`walkqp.mpc.ocp.describe`,
e.g. HPIPM) registers with ``mode="own"``: it is handed the condensed
WindowQP and the formulation name in ``settings["formulation"]`` and does its
own assembly; with ``mode="formed"`` it is handed the FormedQP.  Every
adapter of a non-condensed combination gets ``settings["formulation"]``.
"""

from __future__ import annotations

from functools import cache

from walkqp.mpc.forms import CONDENSED, parse_formulation

#: native (backend, variant) pairs with a formed-window path, and the kinds they take
_NATIVE: dict[tuple[str, str], tuple[tuple[str, ...], str]] = {
    ("osqp", "hot"): (("sparse", "partial"), "formed"),
    ("piqp", "hot"): (("sparse", "partial"), "formed"),
}

#: qpsolvers variants (cold, warm): the runner forms the window
_QPSOLVERS_VARIANTS = ("cold", "warm")


def register_formulations(
    backend: str, variant: str, kinds: tuple[str, ...] = ("sparse", "partial"), mode: str = "formed"
) -> None:
    """Declare that (backend, variant) takes the forms ``kinds`` (``mode`` "formed" or "own")."""
    if mode not in ("formed", "own"):
        raise ValueError(f"mode must be 'formed' or 'own', got {mode!r}")
    bad = [k for k in kinds if k not in ("sparse", "partial")]
    if bad:
        raise ValueError(f"kinds: {bad} (valid: sparse, partial)")
    _NATIVE[(backend, variant)] = (tuple(kinds), mode)


@cache
def _sparse_qpsolvers() -> frozenset[str]:
    try:
        import qpsolvers
    except ImportError:  # pragma: no cover - qpsolvers is a dependency
        return frozenset()
    return frozenset(qpsolvers.sparse_solvers)


def why_not(backend: str, variant: str, formulation: str) -> str | None:
    """None when (backend, variant) takes ``formulation``, else the reason it does not."""
    kind, _ = parse_formulation(formulation)
    if kind == CONDENSED:
        return None
    native = _NATIVE.get((backend, variant))
    if native is not None:
        if kind in native[0]:
            return None
        return f"{backend} ({variant}) takes {', '.join(native[0])} forms, not {formulation}"
    if variant in _QPSOLVERS_VARIANTS and backend in _sparse_qpsolvers():
        return None
    if variant in _QPSOLVERS_VARIANTS:
        return f"{backend} takes dense matrices only (not in qpsolvers.sparse_solvers)"
    return f"{backend} ({variant}) has no path for a {kind} window: condensed only"


def mode(backend: str, variant: str) -> str:
    """How a non-condensed window reaches the adapter: ``"formed"`` (a FormedQP) or ``"own"``."""
    native = _NATIVE.get((backend, variant))
    return native[1] if native is not None else "formed"
