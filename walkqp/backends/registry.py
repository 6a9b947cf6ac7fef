"""The registry of backends: (backend, variant) -> factory, with availability checks.

:func:`make_adapter` builds an adapter by name or from a user's
``"package.module:function"`` callable (the plugin contract of
:mod:`walkqp.backends.contract`); :func:`register` adds one; installed
qpsolvers backends this package does not know get a ``cold`` entry lazily.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from walkqp.backends.contract import Adapter, Factory
from walkqp.backends.daqp import DaqpHotAdapter
from walkqp.backends.formulations import register_formulations
from walkqp.backends.osqp import OsqpHotAdapter
from walkqp.backends.proxqp import ProxqpHotAdapter
from walkqp.backends.qpmad import QpmadHotAdapter
from walkqp.backends.qpsolvers import (
    QPSOLVERS_BACKENDS,
    WARM_START_EVIDENCE,
    QpsolversAdapter,
)
from walkqp.backends.quadprog import QuadprogHotAdapter
from walkqp.backends.settings import _ALIASES, PROFILES
from walkqp.backends.walkqp import make_adapter as homegrown_adapter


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
    from walkqp.backends.gurobi import gurobi_unavailable  # lazy: starts a Gurobi Env

    return gurobi_unavailable()


def _both(*checks: Callable[[], str | None]) -> Callable[[], str | None]:
    def check() -> str | None:
        for c in checks:
            reason = c()
            if reason is not None:
                return reason
        return None

    return check


def _hpipm_available() -> str | None:
    from walkqp.backends.hpipm_c import hpipm_unavailable  # lazy: loads the library

    return hpipm_unavailable()


def _homegrown_factory(variant: str, settings: dict) -> Adapter:
    return homegrown_adapter(variant, settings)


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
        register("walkqp", v, _homegrown_factory, _requires_module("walkqp.backends.walkqp"))
    # native hot adapters in their own modules
    register("highs", "hot", "walkqp.backends.highs:make_adapter", _requires_module("highspy"))
    register("piqp", "hot", "walkqp.backends.piqp:make_adapter", _requires_module("piqp"))
    # Gurobi: skipped with a note when gurobipy is missing or its license is refused
    grb = _both(_requires_qpsolvers("gurobi"), _gurobi_license)
    register("gurobi", "cold", _qpsolvers_factory("gurobi"), grb)
    register("gurobi", "hot", "walkqp.backends.gurobi:make_adapter", grb)
    # HPIPM on the window's stages, through ctypes on the libhpipm.so of the casadi wheel
    for v in ("cold", "warm"):
        register("hpipm", v, "walkqp.backends.hpipm:make_adapter", _hpipm_available)
        # it assembles its own stages from the condensed window (settings["formulation"])
        register_formulations("hpipm", v, ("sparse", "partial"), mode="own")
    # qpOASES through the project's own binding (native/qpoases_shim), not qpsolvers
    for v in ("cold", "hot"):
        register(
            "qpoases", v, "walkqp.backends.qpoases:make_adapter", _requires_module("walkqp_qpoases")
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
