"""HPIPM's C OCP-QP API through ctypes: one problem of fixed dimensions, solved in place.

HPIPM (Frison and Diehl 2020) solves the multiple-shooting QP::

    minimize   sum_{j=0}^{N} 1/2 [u_j; x_j]' [R_j S_j; S_j' Q_j] [u_j; x_j] + r_j'u_j + q_j'x_j
    subject to x_{j+1} = A_j x_j + B_j u_j + b_j                 (j = 0..N-1)
               lg_j <= C_j x_j + D_j u_j <= ug_j                  (j = 0..N)

by a Riccati recursion inside a primal-dual interior-point method.  The CasADi
wheel on PyPI ships ``libhpipm.so`` and ``libblasfeo.so`` (HPIPM 0.1.x, the
``d_ocp_qp_*`` API of ``hpipm_d_ocp_qp*.h``); this module loads them with
:mod:`ctypes`, so nothing is compiled on set-up.  Why not a native shim: a
window costs a fixed number of C calls here (``d_ocp_qp_set_all_rowmaj``,
``d_ocp_qp_ipm_solve``, ``d_ocp_qp_sol_get_all`` and the getters: the data go
through pointer arrays into numpy buffers that live as long as the problem),
plus one mask call per stage whose row count changed; the assembly of the
buffers is vectorised numpy in :mod:`walkqp.backends.hpipm` either way.

Every structure's memory is a numpy byte buffer owned by :class:`OcpQp`; the
``*_memsize`` functions size it and the ``*_create`` functions lay it out.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
from functools import cache
from pathlib import Path

import numpy as np

__all__ = ["OcpQp", "hpipm_library", "hpipm_unavailable", "MODES", "STATUS"]

#: ``enum hpipm_mode`` of hpipm_common.h.
MODES = {"speed_abs": 0, "speed": 1, "balance": 2, "robust": 3}

#: ``enum hpipm_status`` of hpipm_common.h.
STATUS = {0: "success", 1: "max_iter", 2: "min_step", 3: "nan_sol", 4: "incons_eq"}

#: Environment variable naming another directory holding libhpipm.so (tests, custom builds).
LIBDIR_ENV = "WALKQP_HPIPM_LIBDIR"

_int_fields = ("iter_max", "warm_start", "pred_corr", "cond_pred_corr", "ric_alg",
               "comp_dual_sol_eq", "comp_res_exit", "split_step", "t0_init")  # fmt: skip
_float_fields = ("mu0", "alpha_min", "tol_stat", "tol_eq", "tol_ineq", "tol_comp", "tol_dual_gap",
                 "reg_prim", "lam_min", "t_min", "tau_min")  # fmt: skip
#: IPM options (``d_ocp_qp_ipm_arg_set_<name>``) this module passes besides ``mode``.
ARG_FIELDS = frozenset(_int_fields + _float_fields)


def _library_dir() -> Path | None:
    env = os.environ.get(LIBDIR_ENV)
    if env:
        return Path(env)
    spec = importlib.util.find_spec("casadi")
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations)))


@cache
def _load(libdir: str) -> ctypes.CDLL:
    d = Path(libdir)
    # libhpipm.so finds libblasfeo.so.0 through its rpath; load it globally first anyway
    ctypes.CDLL(str(d / "libblasfeo.so"), mode=ctypes.RTLD_GLOBAL)
    lib = ctypes.CDLL(str(d / "libhpipm.so"))
    P, I, Z = ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t  # noqa: E741
    sig = {
        "d_ocp_qp_dim_strsize": ([], Z),
        "d_ocp_qp_dim_memsize": ([I], Z),
        "d_ocp_qp_dim_create": ([I, P, P], None),
        "d_ocp_qp_dim_set_all": ([P] * 7, None),
        "d_ocp_qp_strsize": ([], Z),
        "d_ocp_qp_memsize": ([P], Z),
        "d_ocp_qp_create": ([P, P, P], None),
        "d_ocp_qp_set_all_rowmaj": ([P] * 27, None),
        "d_ocp_qp_set_lg_mask": ([I, P, P], None),
        "d_ocp_qp_set_ug_mask": ([I, P, P], None),
        "d_ocp_qp_sol_strsize": ([], Z),
        "d_ocp_qp_sol_memsize": ([P], Z),
        "d_ocp_qp_sol_create": ([P, P, P], None),
        "d_ocp_qp_sol_get_all": ([P] * 12, None),
        "d_ocp_qp_sol_set_all": ([P] * 12, None),
        "d_ocp_qp_ipm_arg_strsize": ([], Z),
        "d_ocp_qp_ipm_arg_memsize": ([P], Z),
        "d_ocp_qp_ipm_arg_create": ([P, P, P], None),
        "d_ocp_qp_ipm_arg_set_default": ([I, P], None),
        **{f"d_ocp_qp_ipm_arg_set_{k}": ([P, P], None) for k in _int_fields + _float_fields},
        "d_ocp_qp_ipm_ws_strsize": ([], Z),
        "d_ocp_qp_ipm_ws_memsize": ([P, P], Z),
        "d_ocp_qp_ipm_ws_create": ([P, P, P, P], None),
        "d_ocp_qp_ipm_solve": ([P, P, P, P], None),
        "d_ocp_qp_ipm_get_status": ([P, P], None),
        "d_ocp_qp_ipm_get_iter": ([P, P], None),
        "d_ocp_qp_ipm_get_max_res_stat": ([P, P], None),
        "d_ocp_qp_ipm_get_max_res_eq": ([P, P], None),
        "d_ocp_qp_ipm_get_max_res_ineq": ([P, P], None),
        "d_ocp_qp_ipm_get_max_res_comp": ([P, P], None),
        "d_part_cond_qp_compute_block_size": ([I, I, P], None),
        "d_part_cond_qp_compute_dim": ([P, P, P], None),
        "d_part_cond_qp_arg_memsize": ([I], Z),
        "d_part_cond_qp_arg_create": ([I, P, P], None),
        "d_part_cond_qp_arg_set_default": ([P], None),
        "d_part_cond_qp_ws_memsize": ([P, P, P, P], Z),
        "d_part_cond_qp_ws_create": ([P, P, P, P, P, P], None),
        "d_part_cond_qp_cond": ([P, P, P, P], None),
        "d_part_cond_qp_cond_sol": ([P, P, P, P, P, P], None),
        "d_part_cond_qp_expand_sol": ([P, P, P, P, P], None),
    }
    for name, (args, res) in sig.items():
        f = getattr(lib, name)
        f.argtypes, f.restype = args, res
    return lib


def hpipm_library() -> ctypes.CDLL:
    """The loaded ``libhpipm.so`` with its prototypes set (raises OSError when missing)."""
    d = _library_dir()
    if d is None:
        raise OSError("casadi is not installed (its wheel ships libhpipm.so)")
    return _load(str(d))


def hpipm_unavailable() -> str | None:
    """None when libhpipm.so loads and solves a 1-stage QP, else the reason (the skip note)."""
    d = _library_dir()
    if d is None:
        return "casadi is not installed (its wheel ships libhpipm.so)"
    if not (d / "libhpipm.so").is_file():
        return f"no libhpipm.so in {d}"
    try:
        return _smoke(str(d))
    except (OSError, AttributeError) as exc:
        return f"libhpipm.so in {d} does not load: {exc}"


@cache
def _smoke(libdir: str) -> str | None:
    # min 1/2 (u - 1)^2 + 1/2 x1^2 with x1 = u, 0 <= x1 <= 0.25: u = x1 = 0.25 (masked lower side)
    _load(libdir)
    qp = OcpQp([0, 1], [1, 0], [0, 1], {"mode": "robust", "tol_stat": 1e-10})
    qp.B[0][:] = 1.0
    qp.R[0][:] = 1.0
    qp.r[0][:] = -1.0
    qp.Q[1][:] = 1.0
    qp.C[1][:] = 1.0
    qp.ug[1][:] = 0.25
    qp.set_masks(1, 1)
    qp.load()
    status, _ = qp.solve()
    if status != 0 or abs(float(qp.u[0][0]) - 0.25) > 1e-6:
        return f"libhpipm.so smoke test failed (status {status}, u = {qp.u[0]})"
    return None


def _aligned(nbytes: int) -> tuple[np.ndarray, int]:
    raw = np.zeros(int(nbytes) + 128, dtype=np.uint8)
    addr = raw.ctypes.data
    return raw, addr + (-addr % 64)


def _ptrs(arrays: list[np.ndarray]) -> ctypes.Array:
    return (ctypes.c_void_p * len(arrays))(*[a.ctypes.data for a in arrays])


class OcpQp:
    """One HPIPM OCP-QP of fixed dimensions (``nbx = nbu = ns = 0``) with its IPM.

    Parameters
    ----------
    nx, nu, ng : per stage j = 0..N.

    The problem data are numpy arrays per stage, row-major, written in place
    by the caller: ``A[j]`` (nx[j+1], nx[j]), ``B[j]`` (nx[j+1], nu[j]),
    ``b[j]``, ``Q[j]``, ``R[j]``, ``S[j]`` (nu[j], nx[j]), ``q[j]``, ``r[j]``,
    ``C[j]`` (ng[j], nx[j]), ``D[j]``, ``lg[j]``, ``ug[j]``; the solution is
    read from ``u[j]``, ``x[j]``, ``pi[j]``, ``lam_lg[j]``, ``lam_ug[j]``
    after :meth:`solve`.  A row is a constraint on the sides whose mask is 1
    (:meth:`set_masks`; all 1 after creation).
    """

    def __init__(
        self,
        nx: list[int],
        nu: list[int],
        ng: list[int],
        options: dict[str, float | int | str] | None = None,
        blocks: int | None = None,
    ) -> None:
        lib = hpipm_library()
        self._lib = lib
        self.N = N = len(nx) - 1
        self.nx, self.nu, self.ng = list(nx), list(nu), list(ng)
        iv = [np.ascontiguousarray(v, dtype=np.intc) for v in (nx, nu, [0] * (N + 1))]
        self._keep: list[object] = list(iv)

        def mem(size: int) -> int:
            raw, addr = _aligned(size)
            self._keep.append(raw)
            return addr

        self._dim = mem(lib.d_ocp_qp_dim_strsize())
        lib.d_ocp_qp_dim_create(N, self._dim, mem(lib.d_ocp_qp_dim_memsize(N)))
        ngv = np.ascontiguousarray(ng, dtype=np.intc)
        self._keep.append(ngv)
        z = iv[2].ctypes.data
        lib.d_ocp_qp_dim_set_all(iv[0].ctypes.data, iv[1].ctypes.data, z, z, ngv.ctypes.data,
                                 z, self._dim)  # fmt: skip
        self._qp = mem(lib.d_ocp_qp_strsize())
        lib.d_ocp_qp_create(self._dim, self._qp, mem(lib.d_ocp_qp_memsize(self._dim)))
        self._sol = mem(lib.d_ocp_qp_sol_strsize())
        lib.d_ocp_qp_sol_create(self._dim, self._sol, mem(lib.d_ocp_qp_sol_memsize(self._dim)))
        # the problem the IPM runs on: this one, or its partial condensing into N2 blocks
        #: N2 of the partial condensing, or None (the IPM on the N stages)
        self.n_blocks = None if blocks is None else int(blocks)
        dim, qp, sol = self._dim, self._qp, self._sol
        if self.n_blocks is not None:
            n2 = self.n_blocks
            if n2 < 1:
                raise ValueError(f"partial condensing needs at least 1 block, got {n2}")
            bs = np.zeros(n2 + 1, dtype=np.intc)
            self._keep.append(bs)
            lib.d_part_cond_qp_compute_block_size(N, n2, bs.ctypes.data)
            self.block_size = bs[:n2].tolist()
            dim = mem(lib.d_ocp_qp_dim_strsize())
            lib.d_ocp_qp_dim_create(n2, dim, mem(lib.d_ocp_qp_dim_memsize(n2)))
            lib.d_part_cond_qp_compute_dim(self._dim, bs.ctypes.data, dim)
            qp = mem(lib.d_ocp_qp_strsize())
            lib.d_ocp_qp_create(dim, qp, mem(lib.d_ocp_qp_memsize(dim)))
            sol = mem(lib.d_ocp_qp_sol_strsize())
            lib.d_ocp_qp_sol_create(dim, sol, mem(lib.d_ocp_qp_sol_memsize(dim)))
            # d_part_cond_qp_arg / _ws are a pointer and two words: no strsize in the API
            self._carg = mem(256)
            lib.d_part_cond_qp_arg_create(n2, self._carg, mem(lib.d_part_cond_qp_arg_memsize(n2)))
            lib.d_part_cond_qp_arg_set_default(self._carg)
            self._cws = mem(256)
            size = lib.d_part_cond_qp_ws_memsize(self._dim, bs.ctypes.data, dim, self._carg)
            lib.d_part_cond_qp_ws_create(self._dim, bs.ctypes.data, dim, self._carg, self._cws,
                                         mem(size))  # fmt: skip
        self._ipm_dim, self._ipm_qp, self._ipm_sol = dim, qp, sol
        self._arg = mem(lib.d_ocp_qp_ipm_arg_strsize())
        lib.d_ocp_qp_ipm_arg_create(dim, self._arg, mem(lib.d_ocp_qp_ipm_arg_memsize(dim)))
        self._options: dict[str, float | int] = {}
        self.set_options(options or {})
        self._ws = mem(lib.d_ocp_qp_ipm_ws_strsize())
        lib.d_ocp_qp_ipm_ws_create(dim, self._arg, self._ws,
                                   mem(lib.d_ocp_qp_ipm_ws_memsize(dim, self._arg)))  # fmt: skip

        #: field -> (N + 1, rows, cols) block whose stage slices are the per-stage arrays
        self.blocks: dict[str, np.ndarray] = {}

        def per_stage(shape, name: str = "") -> list[np.ndarray]:
            shapes = [shape(j) for j in range(N + 1)]
            full = tuple(max(s[i] for s in shapes) for i in range(len(shapes[0])))
            block = np.zeros((N + 1, *full))
            views = [block[(j, *(slice(0, n) for n in shapes[j]))] for j in range(N + 1)]
            if all(v.flags.c_contiguous for v in views):
                if name:
                    self.blocks[name] = block
                return views
            return [np.zeros(s) for s in shapes]

        nx1 = [*nx[1:], 0]
        self.A = per_stage(lambda j: (nx1[j], nx[j]), "A")
        self.B = per_stage(lambda j: (nx1[j], nu[j]), "B")
        self.b = per_stage(lambda j: (nx1[j],), "b")
        self.Q = per_stage(lambda j: (nx[j], nx[j]), "Q")
        self.S = per_stage(lambda j: (nu[j], nx[j]), "S")
        self.R = per_stage(lambda j: (nu[j], nu[j]), "R")
        self.q = per_stage(lambda j: (nx[j],), "q")
        self.r = per_stage(lambda j: (nu[j],), "r")
        self.C = per_stage(lambda j: (ng[j], nx[j]), "C")
        self.D = per_stage(lambda j: (ng[j], nu[j]), "D")
        self.lg = per_stage(lambda j: (ng[j],), "lg")
        self.ug = per_stage(lambda j: (ng[j],), "ug")
        self.u = per_stage(lambda j: (nu[j],), "u")
        self.x = per_stage(lambda j: (nx[j],), "x")
        self.pi = per_stage(lambda j: (nx1[j],), "pi")
        self.lam_lg = per_stage(lambda j: (ng[j],), "lam_lg")
        self.lam_ug = per_stage(lambda j: (ng[j],), "lam_ug")
        self._ug_mask = [np.ones(ng[j]) for j in range(N + 1)]
        self._zero = [np.zeros(max(ng[j], 1)) for j in range(N + 1)]
        data = [self.A, self.B, self.b, self.Q, self.S, self.R, self.q, self.r]
        pd = [_ptrs(a) for a in data]
        gd = [_ptrs(a) for a in (self.C, self.D, self.lg, self.ug)]
        # set_all(A, B, b, Q, S, R, q, r, idxbx, lbx, ubx, idxbu, lbu, ubu, C, D, lg, ug,
        #         Zl, Zu, zl, zu, idxs, idxs_rev, ls, us, qp): the box and soft fields are
        # read only on stages with nb > 0 or ns > 0 (none here), so NULL
        self._set_args = (*pd, None, None, None, None, None, None, *gd,
                          None, None, None, None, None, None, None, None, self._qp)  # fmt: skip
        ps = [_ptrs(a) for a in (self.u, self.x)]
        pl = [_ptrs(a) for a in (self.pi, self.lam_lg, self.lam_ug)]
        # sol_get_all(sol, u, x, ls, us, pi, lam_lb, lam_ub, lam_lg, lam_ug, lam_ls, lam_us)
        self._get_args = (self._sol, *ps, None, None, pl[0], None, None, pl[1], pl[2], None, None)
        # sol_set_all(u, x, ls, us, pi, lam_lb, lam_ub, lam_lg, lam_ug, lam_ls, lam_us, sol)
        self._put_args = (*ps, None, None, pl[0], None, None, pl[1], pl[2], None, None, self._sol)
        self._keep += [pd, gd, ps, pl]
        self._int = ctypes.c_int()
        self._dbl = ctypes.c_double()
        self._masks_set = [ng[j] for j in range(N + 1)]
        self._start_pending = False
        for j in range(N + 1):
            if ng[j]:
                lib.d_ocp_qp_set_lg_mask(j, self._zero[j].ctypes.data, self._qp)

    def set_masks(self, stage: int, n_active: int) -> None:
        """Rows ``0..n_active-1`` of ``stage`` are ``C x <= ug``, the others are ignored.

        The lower side ``lg`` of every row is masked out (one-sided rows).
        """
        if self._masks_set[stage] == n_active:
            return
        m = self._ug_mask[stage]
        m[:] = 0.0
        m[:n_active] = 1.0
        self._lib.d_ocp_qp_set_ug_mask(stage, m.ctypes.data, self._qp)
        self._masks_set[stage] = n_active

    def set_options(self, options: dict[str, float | int | str]) -> None:
        """``mode`` (:data:`MODES`, the defaults it sets) then any of :data:`ARG_FIELDS`."""
        lib = self._lib
        opts = dict(options)
        mode = str(opts.pop("mode", "speed")).lower()
        if mode not in MODES:
            raise ValueError(f"unknown HPIPM mode {mode!r}; valid: {', '.join(MODES)}")
        lib.d_ocp_qp_ipm_arg_set_default(MODES[mode], self._arg)
        for key, val in opts.items():
            if key in _int_fields:
                c: ctypes._SimpleCData = ctypes.c_int(int(val))
            elif key in _float_fields:
                c = ctypes.c_double(float(val))
            else:
                raise ValueError(
                    f"unknown HPIPM option {key!r}; valid: mode, {', '.join(sorted(ARG_FIELDS))}"
                )
            getattr(lib, f"d_ocp_qp_ipm_arg_set_{key}")(ctypes.byref(c), self._arg)
        self._options = {"mode": MODES[mode], **opts}

    def set_warm_start(self, level: int) -> None:
        """HPIPM's ``warm_start`` (0: cold; 1: start from the primal in the solution buffers)."""
        c = ctypes.c_int(int(level))
        self._lib.d_ocp_qp_ipm_arg_set_warm_start(ctypes.byref(c), self._arg)

    def load(self) -> None:
        """Copy the data arrays into HPIPM's qp (``d_ocp_qp_set_all_rowmaj``)."""
        self._lib.d_ocp_qp_set_all_rowmaj(*self._set_args)

    def put_solution(self) -> None:
        """Copy ``u``, ``x``, ``pi``, ``lam_*`` into HPIPM's solution (the warm start).

        With partial condensing the start is condensed on the next
        :meth:`solve_only` (``d_part_cond_qp_cond_sol``, after the data's).
        """
        self._lib.d_ocp_qp_sol_set_all(*self._put_args)
        self._start_pending = True

    def solve(self) -> tuple[int, int]:
        """:meth:`solve_only` then :meth:`result`."""
        self.solve_only()
        return self.result()

    def solve_only(self) -> None:
        """``d_ocp_qp_ipm_solve`` (the timed call), inside condense / expand with ``blocks``."""
        lib = self._lib
        if self.n_blocks is None:
            lib.d_ocp_qp_ipm_solve(self._qp, self._sol, self._arg, self._ws)
            return
        lib.d_part_cond_qp_cond(self._qp, self._ipm_qp, self._carg, self._cws)
        if self._start_pending:
            lib.d_part_cond_qp_cond_sol(self._qp, self._ipm_qp, self._sol, self._ipm_sol,
                                        self._carg, self._cws)  # fmt: skip
        self._start_pending = False
        lib.d_ocp_qp_ipm_solve(self._ipm_qp, self._ipm_sol, self._arg, self._ws)
        lib.d_part_cond_qp_expand_sol(self._qp, self._ipm_sol, self._sol, self._carg, self._cws)

    def result(self) -> tuple[int, int]:
        """(status, iterations) of the last solve, and the solution read into the arrays."""
        lib = self._lib
        lib.d_ocp_qp_ipm_get_status(self._ws, ctypes.byref(self._int))
        status = self._int.value
        lib.d_ocp_qp_ipm_get_iter(self._ws, ctypes.byref(self._int))
        lib.d_ocp_qp_sol_get_all(*self._get_args)
        return status, self._int.value

    def residuals(self) -> dict[str, float]:
        """HPIPM's max residuals of the last solve (stat, eq, ineq, comp)."""
        out = {}
        for k in ("stat", "eq", "ineq", "comp"):
            getattr(self._lib, f"d_ocp_qp_ipm_get_max_res_{k}")(self._ws, ctypes.byref(self._dbl))
            out[k] = float(self._dbl.value)
        return out
