"""What each registered backend is: package, license, what "hot" means, native budgets.

One frozen :class:`BackendInfo` per backend of :mod:`walkqp.backends`'
registry (:data:`BACKEND_INFO`).  The budgets are the solver's *own* options
that stop a solve after a number of iterations or an amount of time (the
names as the solver's Python API spells them); a backend without a time
budget is stopped from outside by :class:`walkqp.backends.isolation.IsolatedAdapter`.
The option names were checked against each solver's Python API (attributes of
its settings object) or its documentation.

:func:`installed_version` reads the installed distribution's version with
:mod:`importlib.metadata`; :func:`backend_table` gives the rows printed by
``walkqp-bench list`` and the report's backend table.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata

__all__ = ["BackendInfo", "BACKEND_INFO", "info", "installed_version", "backend_table"]


@dataclass(frozen=True)
class BackendInfo:
    """Facts about one backend.

    Attributes
    ----------
    name : registry name (``walkqp.backends``).
    package : the distribution that provides it (for its version).
    license : the package's license (SPDX id where there is one).
    method : the algorithm, in a few words.
    hot : what the ``hot`` variant reuses across windows ("" without one).
    iteration_budget : native option(s) limiting iterations, "" if none.
    time_budget : native option(s) limiting the solve time, "" if none.
    """

    name: str
    package: str
    license: str
    method: str
    hot: str
    iteration_budget: str
    time_budget: str


_INFO = (
    BackendInfo(
        "walkqp",
        "walkqp",
        "BSD-3-Clause",
        "primal active set (this project)",
        "variants guess/oracle/floor: the paper's sliding working set and eq. (14) point",
        "max_iter",
        "time_limit",
    ),
    BackendInfo(
        "qpoases",
        "cmeel-qpoases",
        "LGPL-2.1-or-later",
        "online active set (parametric)",
        "one SQProblem per sequence, matrix hotstart keeping the working set by row slot",
        "nWSR",
        "cputime",
    ),
    BackendInfo(
        "quadprog",
        "quadprog",
        "GPL-2.0-or-later",
        "dual active set (Goldfarb-Idnani)",
        "factorized=True: R^-1 of P computed once per sequence",
        "",
        "",
    ),
    BackendInfo(
        "pyqpmad",
        "pyqpmad",
        "Apache-2.0",
        "dual active set (Goldfarb-Idnani)",
        "persistent Solver with the inverted Cholesky factor of P",
        "max_iter",
        "",
    ),
    BackendInfo(
        "daqp",
        "daqp",
        "MIT",
        "dual active set",
        "persistent Model (R^-1 kept) started on the shifted working set",
        "iter_limit",
        "time_limit",
    ),
    BackendInfo(
        "highs",
        "highspy",
        "MIT",
        "primal active set (QUASS) after a phase-1 LP",
        "one Highs per sequence, rows replaced, QUASS started from the shifted "
        "solution / eq. (14) point and working set (no phase 1)",
        "qp_iteration_limit",
        "time_limit",
    ),
    BackendInfo(
        "gurobi",
        "gurobipy",
        "Proprietary (pip size-limited license)",
        "barrier (cold) / QP simplex (hot)",
        "one Model per sequence, constraints replaced, dual simplex from the shifted VBasis/CBasis",
        "IterationLimit, BarIterLimit",
        "TimeLimit",
    ),
    BackendInfo(
        "osqp",
        "osqp",
        "Apache-2.0",
        "ADMM",
        "setup once (KKT factorization), update + warm_start(x, y) per window; sparse and "
        "partial forms: one setup per sequence over a row space per sample",
        "max_iter",
        "time_limit",
    ),
    BackendInfo(
        "proxqp",
        "proxsuite",
        "BSD-2-Clause",
        "proximal augmented Lagrangian",
        "dense QP init once (preconditioner kept), update + WARM_START(x, y, z)",
        "max_iter",
        "",
    ),
    BackendInfo(
        "piqp",
        "piqp",
        "BSD-2-Clause",
        "proximal interior point",
        "one DenseSolver per sequence, update per window (setup reuse, no warm start); "
        "sparse and partial forms: one SparseSolver per sequence and n_fixed",
        "max_iter",
        "",
    ),
    BackendInfo(
        "hpipm",
        "casadi",
        "BSD-2-Clause",
        "interior point, Riccati recursion on the OCP stages (multiple shooting)",
        "variant warm: the IPM starts from the previous window's shifted jerks and their "
        "states (warm_start = 1); the problem's memory is kept per sampling sequence",
        "iter_max",
        "",
    ),
    BackendInfo(
        "clarabel",
        "clarabel",
        "Apache-2.0",
        "interior point (conic)",
        "",
        "max_iter",
        "time_limit",
    ),
    BackendInfo(
        "scs",
        "scs",
        "MIT",
        "ADMM (conic, homogeneous embedding)",
        "",
        "max_iters",
        "time_limit_secs",
    ),
    BackendInfo(
        "ecos",
        "ecos",
        "GPL-3.0-only",
        "interior point (conic)",
        "",
        "maxit",
        "",
    ),
    BackendInfo(
        "cvxopt",
        "cvxopt",
        "GPL-3.0-or-later",
        "interior point (coneqp)",
        "",
        "maxiters",
        "",
    ),
    BackendInfo(
        "kvxopt",
        "kvxopt",
        "GPL-3.0-or-later",
        "interior point (coneqp, CVXOPT fork)",
        "",
        "maxiters",
        "",
    ),
    BackendInfo(
        "qpalm",
        "qpalm",
        "LGPL-3.0-or-later",
        "proximal augmented Lagrangian (nonconvex-capable)",
        "",
        "max_iter",
        "time_limit",
    ),
    BackendInfo(
        "qtqp",
        "qtqp",
        "Apache-2.0",
        "primal-dual interior point",
        "",
        "max_iter",
        "",
    ),
    BackendInfo(
        "sip",
        "sip-qp-python",
        "MIT",
        "barrier augmented Lagrangian (interior point)",
        "",
        "max_iterations",
        "time_limit",
    ),
)

#: Registry name -> :class:`BackendInfo`.
BACKEND_INFO: dict[str, BackendInfo] = {i.name: i for i in _INFO}


def info(backend: str) -> BackendInfo | None:
    """The :class:`BackendInfo` of a registered backend name, or None if unknown."""
    from walkqp.backends.settings import _ALIASES

    return BACKEND_INFO.get(_ALIASES.get(backend, backend))


def installed_version(backend: str) -> str | None:
    """Installed version of the backend's package (``importlib.metadata``), or None."""
    bi = info(backend)
    if bi is None:
        return None
    try:
        return metadata.version(bi.package)
    except metadata.PackageNotFoundError:
        return None


def backend_table() -> list[dict[str, str]]:
    """One row per registered backend: name, version, variants, hot, budgets, license.

    Unavailable backends are listed too, with version ``"-"`` and the reason
    in ``note``; backends without a :class:`BackendInfo` get empty fields.
    """
    from walkqp.backends.registry import list_backends

    ok, skipped = list_backends()
    names: dict[str, list[str]] = {}
    notes: dict[str, str] = {}
    for b, v in ok:
        names.setdefault(b, []).append(v)
    for b, v, reason in skipped:
        names.setdefault(b, [])
        notes.setdefault(b, f"{v}: {reason}")
    rows = []
    for b in sorted(names):
        bi = info(b)
        rows.append(
            {
                "backend": b,
                "version": installed_version(b) or "-",
                "variants": ",".join(names[b]) or "-",
                "hot": bi.hot if bi and bi.hot else "-",
                "iterations": bi.iteration_budget if bi and bi.iteration_budget else "-",
                "time": bi.time_budget if bi and bi.time_budget else "-",
                "license": bi.license if bi else "",
                "note": notes.get(b, ""),
            }
        )
    return rows


_COLUMNS = ("backend", "version", "variants", "iterations", "time", "license", "hot")


def format_table(rows: list[dict[str, str]] | None = None) -> str:
    """Plain-text table of :func:`backend_table` rows (``walkqp-bench list``)."""
    rows = backend_table() if rows is None else rows
    widths = {c: max([len(c)] + [len(r[c]) for r in rows]) for c in _COLUMNS[:-1]}
    lines = ["  ".join(c.ljust(widths[c]) for c in _COLUMNS[:-1]) + "  hot"]
    for r in rows:
        lines.append("  ".join(r[c].ljust(widths[c]) for c in _COLUMNS[:-1]) + "  " + r["hot"])
    return "\n".join(lines)


def markdown_table(rows: list[dict[str, str]] | None = None) -> list[str]:
    """Markdown lines of :func:`backend_table` rows (the report's backend table)."""
    rows = backend_table() if rows is None else rows
    head = ["backend", "version", "variants", "what hot reuses", "iteration budget",
            "time budget", "license"]  # fmt: skip
    keys = ["backend", "version", "variants", "hot", "iterations", "time", "license"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r[k].replace("|", "/") for k in keys]
        cells[2] = cells[2].replace(",", ", ")
        out.append("| " + " | ".join(cells) + " |")
    return out
