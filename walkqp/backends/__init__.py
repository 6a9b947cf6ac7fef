"""Stage 3 of the data flow: QP backends, one module per solver, and their registry.

Every window QP of the walking controller (:class:`walkqp.mpc.qp.WindowQP`) is handed to
*adapters*; an adapter wraps one backend in one *variant* (``cold``, ``warm``, ``hot``,
and the home-grown solver's ``guess``, ``oracle``, ``floor``).  The contract every adapter
keeps is in :mod:`walkqp.backends.contract`; each solver module says what cold, warm and
hot mean for that solver and the evidence:

================  ===========================================================
module            what it holds
================  ===========================================================
``contract``      :class:`SolveOutcome`, the adapter protocol, sanitising
``settings``      the settings profiles (``high_accuracy``, ``default``)
``budget``        real-time budgets (iterations, time) and each backend's native option
``warmstart``     shifting the previous primal, duals and working set
``base``          :class:`BaseAdapter` (exceptions, NaN, wall time)
``hessian``       the Hessian factor kept per sampling sequence
``padding``       fixed-size row spaces for persistent solver objects
``qpsolvers``     the generic cold/warm adapter over :mod:`qpsolvers`
``quadprog`` ...  one native hot adapter per solver (quadprog, qpmad, osqp,
                  proxqp, daqp, qpoases, highs, piqp, gurobi)
``info``          per backend: license, what hot reuses, the budgets it honours
``formulations``  which form of the window (condensed, sparse, partial:M) each
                  (backend, variant) takes
``osqp_formed``   OSQP and PIQP hot on the sparse and partially condensed forms
``piqp_formed``   (a row space of slots per sample, one setup per sequence)
``hpipm``         HPIPM (acados' QP solver) on the window's stages, sparse or its
``hpipm_c``       own partial condensing; its C API through ctypes (casadi wheel)
``walkqp``        the home-grown primal active-set solver with the paper's hot start
``registry``      (backend, variant) -> factory; :func:`make_adapter`
``isolation``     every adapter but the home-grown one in a worker process
``harness``       the harness clock around every ``solve`` call, the time flag
================  ===========================================================

This face re-exports the public names, so ``from walkqp.backends import SolveOutcome``
and ``make_adapter`` work as before.  Modules inside this package import from the
submodules, never from this face.
"""

from walkqp.backends.base import BaseAdapter
from walkqp.backends.contract import (
    ACTIVE_TOL,
    STATUS_NAN,
    Adapter,
    Factory,
    SolveOutcome,
    sanitize_outcome,
)
from walkqp.backends.daqp import DaqpHotAdapter
from walkqp.backends.hessian import _inverse_upper_factor
from walkqp.backends.osqp import OsqpHotAdapter
from walkqp.backends.proxqp import ProxqpHotAdapter
from walkqp.backends.qpmad import QpmadHotAdapter
from walkqp.backends.qpsolvers import (
    QPSOLVERS_BACKENDS,
    WARM_START_EVIDENCE,
    QpsolversAdapter,
    classify_status,
)
from walkqp.backends.quadprog import QuadprogHotAdapter
from walkqp.backends.registry import (
    _REGISTRY,
    BackendUnavailableError,
    available,
    list_backends,
    make_adapter,
    register,
    resolve_callable,
    skipped,
    variants,
)
from walkqp.backends.settings import (
    _ALIASES,
    NATIVE_TIME_LIMIT,
    PROFILES,
    has_native_time_limit,
    solver_settings,
)
from walkqp.backends.warmstart import row_shift_map, shift_primal

__all__ = [
    "ACTIVE_TOL",
    "Adapter",
    "BackendUnavailableError",
    "BaseAdapter",
    "DaqpHotAdapter",
    "Factory",
    "NATIVE_TIME_LIMIT",
    "OsqpHotAdapter",
    "PROFILES",
    "ProxqpHotAdapter",
    "QPSOLVERS_BACKENDS",
    "QpmadHotAdapter",
    "QpsolversAdapter",
    "QuadprogHotAdapter",
    "STATUS_NAN",
    "SolveOutcome",
    "WARM_START_EVIDENCE",
    "_ALIASES",
    "_REGISTRY",
    "_inverse_upper_factor",
    "available",
    "classify_status",
    "has_native_time_limit",
    "list_backends",
    "make_adapter",
    "register",
    "resolve_callable",
    "row_shift_map",
    "sanitize_outcome",
    "shift_primal",
    "skipped",
    "solver_settings",
    "variants",
]
