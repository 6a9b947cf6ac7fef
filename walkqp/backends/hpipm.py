"""HPIPM on the window's OCP structure: the multiple-shooting form solved by a Riccati IPM.

The window (:class:`walkqp.mpc.ocp.WindowOCP`, eq. 3, 4, 11, 5/9/10, 16c) is
handed to HPIPM (:mod:`walkqp.backends.hpipm_c`) as stages j = 0..M, with
``M = N - n_fixed`` free jerks per axis and stage j the sample
``k = n_fixed + j``:

* state (nx = 6, both axes, since a polygon row couples them)
  ``x_k = [c^x, c_dot^x, c_ddot^x, c^y, c_dot^y, c_ddot^y]``, input (nu = 2)
  ``u_k = [u^x_k, u^y_k]``; stage M has no input;
* dynamics ``x_{k+1} = blkdiag(A_k, A_k) x_k + blkdiag(B_k, B_k) u_k`` with the
  A_k, B_k of each interval (variable sampling: time-varying);
* stage 0 has no state (nx_0 = 0): the known ``x_{n_fixed}`` (the measured
  state pushed through the jerks fixed by eq. 16c, which are thus removed
  from the problem) enters as ``b_0 = blkdiag(A, A) x_{n_fixed}``;
* cost (11): ``R_j = I_2``; ``Q_j = diag(beta, alpha, 0, beta, alpha, 0)``,
  ``q_j = -beta [s^x_k, 0, 0, s^y_k, 0, 0]`` on j >= 1;
* polygon row r on sample k_r (it constrains x_{k_r + 1}) is a general
  constraint of stage ``j = k_r + 1 - n_fixed``:
  ``C_j[slot] = [n^x_r C, n^y_r C]``, ``D_j = 0``, ``ug = b_r``, lower side
  masked out.  Every stage j >= 1 has ``ng = cap`` rows (the most rows a
  sample of the window has); the unused ones are masked, so the dimensions,
  and HPIPM's memory, depend on the sampling sequence and cap only and are
  created once for them.  Rows on x_1..x_{n_fixed} are constant (their
  jerks are fixed): they are checked, not passed.

The answer is mapped back to the condensed variables ``U = [U^x; U^y]``
(the fixed jerks included), the multipliers of the polygon rows to ``z`` in
the window's row order, and for fast sampling the equality multipliers from
stationarity of (12): ``y = -A (P U + q + G' z)``.

Variants
--------
``cold``: HPIPM's own initial point every window (``warm_start = 0``).
``warm``: ``warm_start = 1``: the IPM starts from the primal the adapter
writes into HPIPM's solution before every solve: the previous window's U
shifted by one sample (:func:`walkqp.backends.warmstart.shift_primal`) and
the states it gives from the new state (the window's prediction matrices,
eq. 7); its duals start from HPIPM's heuristic.  Every repeat rewrites that
start, so repeats are identical (the contract's repeatability).

Timing: ``solve_s`` is ``perf_counter_ns`` around ``d_ocp_qp_ipm_solve``
only; ``build_s`` is the assembly of the stage data in numpy and their copy
into HPIPM (``d_ocp_qp_set_all_rowmaj``), plus the creation of the problem on
the windows where one is made (``info["setup"]``).  Iterations: HPIPM's own
count (``d_ocp_qp_ipm_get_iter``); the budget ``iterations:K`` sets
``iter_max = K`` (:mod:`walkqp.backends.budget`).  HPIPM has no time limit.

Formulation (``settings["formulation"]``, the names of
:mod:`walkqp.mpc.forms`; the runner hands this backend the condensed window
and the name, :mod:`walkqp.backends.formulations` ``mode="own"``):

``sparse``
    its natural form: the IPM's Riccati recursion on the M stages;
``partial:K``
    HPIPM's own partial condensing (``d_part_cond_qp``) of the M stages into
    ``ceil(M / K)`` blocks of about K stages (HPIPM spreads the remainder:
    the first ``M mod N2`` blocks are one stage longer), the IPM on the
    blocks, the solution expanded back; condensing and expansion are inside
    ``solve_s`` (they are HPIPM's solve);
``condensed`` (also when no name is given, as for every backend)
    one block: HPIPM's IPM on the condensed QP (12) itself, the 2M jerks.

Other names are refused with the valid ones.  The per-sequence data (A_k,
B_k, C, alpha, beta) come from :func:`walkqp.mpc.ocp.describe` once per
sampling sequence; the per-window ones (state, rows, reference, fixed jerks)
straight from the window's fields that ``describe`` reads.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from walkqp.backends.base import BaseAdapter
from walkqp.backends.contract import SolveOutcome, equality_multipliers
from walkqp.backends.hpipm_c import ARG_FIELDS, MODES, STATUS, OcpQp
from walkqp.backends.warmstart import shift_primal
from walkqp.mpc.forms import parse_formulation
from walkqp.mpc.ocp import describe
from walkqp.mpc.qp import WindowQP

__all__ = ["HpipmAdapter", "make_adapter", "FORMULATIONS", "blocks_of"]

#: Formulations this backend runs: the kinds of :func:`walkqp.mpc.forms.parse_formulation`.
FORMULATIONS = ("condensed", "sparse", "partial:K")


def blocks_of(formulation: str, M: int) -> int | None:
    """HPIPM's N2 for ``formulation`` on M stages: None (``sparse``), ``ceil(M / K)``
    (``partial:K``), 1 (``condensed``: the whole window one block, the QP (12)).

    Raises :class:`walkqp.mpc.forms.FormulationError` (a ValueError) on another name.
    """
    kind, K = parse_formulation(formulation, "hpipm formulation")
    if kind == "sparse":
        return None
    if kind == "partial":
        return -(-M // K)
    return 1


#: HPIPM status -> outcome status.
_STATUS = {
    "success": "optimal",
    "max_iter": "iteration_limit",
    "min_step": "failed",
    "nan_sol": "non_finite",
    "incons_eq": "infeasible",
}

#: An IPM stopped by iter_max with complementarity within this factor of tol_comp (and
#: the other residuals within theirs) is at the optimum (:meth:`HpipmAdapter._stalled_at_optimum`).
COMP_STALL = 10.0

#: Slack of the check of rows on states fixed by eq. (16c), metres.
FIXED_ROW_TOL = 1e-9


@dataclass
class _Structure:
    """HPIPM's problem for one sampling sequence, n_fixed and row capacity."""

    key: tuple
    ocp: OcpQp
    M: int
    n_fixed: int
    cap: int
    A6: np.ndarray  # (N, 6, 6) blkdiag(A_k, A_k)
    B6: np.ndarray  # (N, 6, 2)
    counts: np.ndarray  # rows of each stage in the last window (its masks)
    C: np.ndarray  # (3,) the ZMP row of eq. (4)


def _blk(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    N = A.shape[0]
    A6 = np.zeros((N, 6, 6))
    A6[:, :3, :3] = A
    A6[:, 3:, 3:] = A
    B6 = np.zeros((N, 6, 2))
    B6[:, :3, 0] = B
    B6[:, 3:, 1] = B
    return A6, B6


class HpipmAdapter(BaseAdapter):
    """HPIPM's OCP-QP IPM on the window's stages (see the module docstring)."""

    def __init__(self, variant: str = "cold", settings: dict[str, Any] | None = None) -> None:
        if variant not in ("cold", "warm"):
            raise ValueError(f"hpipm has variants cold, warm; got {variant!r}")
        super().__init__("hpipm", variant, settings)
        # BaseAdapter keeps settings["formulation"] (default condensed) as self.formulation
        self.formulation = self.formulation.strip()
        blocks_of(self.formulation, 1)  # a bad name fails here, with the valid ones
        bad = sorted(set(self.solver_kwargs) - ARG_FIELDS - {"mode"})
        if bad:
            raise ValueError(
                f"unknown HPIPM setting(s) {', '.join(bad)}; valid: mode, {', '.join(sorted(ARG_FIELDS))}"
            )
        mode = str(self.solver_kwargs.get("mode", "speed")).lower()
        if mode not in MODES:
            raise ValueError(f"unknown HPIPM mode {mode!r}; valid: {', '.join(MODES)}")
        self._options = dict(self.solver_kwargs)
        self.reset()

    def reset(self) -> None:
        self._structures: dict[tuple, _Structure] = {}

    # -- structure ---------------------------------------------------------------------------

    def _structure(self, qp: WindowQP, cap: int) -> tuple[_Structure, bool]:
        lay = qp.layout
        N, nf = lay.n_samples, lay.n_fixed
        key = (qp.sampling_id, N, nf)  # (N, nf: a sampling id is unique per run only)
        st = self._structures.get(key)
        if st is not None and st.cap >= cap:
            return st, False
        cap = max(cap, st.cap if st is not None else 0)
        M = N - nf
        if M < 1:
            raise ValueError(f"{qp.name}: every jerk is fixed (N = {N}, n_fixed = {nf})")
        ocp_data = describe(qp)  # A_k, B_k, C, alpha, beta: what depends on the sequence only
        A6, B6 = _blk(ocp_data.A, ocp_data.B)
        nx = [0] + [6] * M
        nu = [2] * M + [0]
        ng = [0] + [cap] * M
        ocp = OcpQp(nx, nu, ng, self._options, blocks_of(self.formulation, M))
        ocp.blocks["A"][1:M] = A6[nf + 1 : N]
        ocp.blocks["B"][:M] = B6[nf:N]
        ocp.blocks["R"][:M] = np.eye(2)
        Q = np.diag([ocp_data.beta, ocp_data.alpha, 0.0, ocp_data.beta, ocp_data.alpha, 0.0])
        ocp.blocks["Q"][1:] = Q
        st = _Structure(key, ocp, M, nf, cap, A6, B6, np.full(M + 1, cap), ocp_data.C)
        self._structures[key] = st
        return st, True

    # -- one window --------------------------------------------------------------------------

    def _solve(
        self, qp: WindowQP, previous: SolveOutcome | None, previous_qp: WindowQP | None
    ) -> SolveOutcome:
        tb = time.perf_counter_ns()
        lay, rows, d = qp.layout, qp.structure, qp.precomputed
        if rows is None or d is None or qp.geometry is None:
            raise ValueError(f"{qp.name}: hpipm needs a window made by WindowBuilder")
        nf = lay.n_fixed
        # polygon rows: stage j = k_r + 1 - n_fixed, slot = rank among the rows of the stage
        rs = np.asarray(rows.row_sample, dtype=np.intp)
        stage = rs + 1 - nf
        free = stage >= 1
        counts = np.bincount(stage[free], minlength=lay.n_samples - nf + 1)
        order = np.argsort(stage, kind="stable")
        low = int(stage.min()) if rs.size else 0
        starts = np.concatenate(([0], np.cumsum(np.bincount(stage[order] - low))))
        slot = np.empty(rs.size, dtype=np.intp)
        slot[order] = np.arange(rs.size) - starts[stage[order] - low]
        st, setup = self._structure(qp, int(counts.max()) if counts.size else 0)
        ocp, M = st.ocp, st.M
        x0 = np.asarray(rows.state, dtype=float).T.reshape(6)  # [x axis; y axis]
        fixed = np.column_stack([qp.b[:nf], qp.b[nf : 2 * nf]]) if nf else np.zeros((0, 2))
        # the states x_1..x_{n_fixed} the fixed jerks give, then b_0
        xs = [x0]
        for k in range(nf):
            xs.append(st.A6[k] @ xs[-1] + st.B6[k] @ fixed[k])
        ocp.b[0][:] = st.A6[nf] @ xs[-1]
        # gradient of the position term at stages 1..M (samples nf+1..N)
        s_ref = np.asarray(qp.geometry.centre)[np.asarray(lay.sample_polygon)]
        qb = ocp.blocks["q"]
        qb[1:, 0] = -d.beta * s_ref[nf:, 0]
        qb[1:, 3] = -d.beta * s_ref[nf:, 1]
        C = st.C
        nrm = np.asarray(rows.normals, dtype=float)
        off = np.asarray(rows.offsets, dtype=float)
        Cb, ub = ocp.blocks["C"], ocp.blocks["ug"]
        Cb[:] = 0.0
        ub[:] = 0.0
        sf, lf = stage[free], slot[free]
        Cb[sf, lf, :3] = nrm[free, :1] * C
        Cb[sf, lf, 3:] = nrm[free, 1:] * C
        ub[sf, lf] = off[free]
        for j in np.flatnonzero(counts != st.counts):
            ocp.set_masks(int(j), int(counts[j]))
        st.counts = counts
        fixed_viol = 0.0
        if not np.all(free):
            zk = np.array([C @ xs[k][:3] for k in range(1, nf + 1)])
            zy = np.array([C @ xs[k][3:] for k in range(1, nf + 1)])
            kk = stage[~free] + nf - 1  # x_k index - 1
            g = nrm[~free, 0] * zk[kk] + nrm[~free, 1] * zy[kk] - off[~free]
            fixed_viol = float(max(0.0, g.max()))
        ocp.load()
        warm = False
        if self.variant == "warm":
            U = shift_primal(qp, previous, previous_qp)
            if U is not None:
                self._write_start(qp, st, U)
                ocp.put_solution()
                warm = True
        ocp.set_warm_start(1 if warm else 0)
        t0 = time.perf_counter_ns()
        ocp.solve_only()
        t1 = time.perf_counter_ns()
        raw, iters = ocp.result()
        build_s = (t0 - tb) * 1e-9
        solve_s = (t1 - t0) * 1e-9
        info: dict[str, Any] = {
            "setup": setup,
            "capacity": st.cap,
            "warm_start": warm,
            "raw_status": STATUS.get(raw, str(raw)),
            "formulation": self.formulation,
            "blocks": ocp.n_blocks,
        }
        u = ocp.blocks["u"][:M]
        Ux = np.concatenate([fixed[:, 0], u[:, 0]])
        Uy = np.concatenate([fixed[:, 1], u[:, 1]])
        x = np.concatenate([Ux, Uy])
        z = np.zeros(rs.size)
        z[free] = ocp.blocks["lam_ug"][sf, lf]
        status = _STATUS.get(info["raw_status"], "failed")
        if status == "iteration_limit" and self._stalled_at_optimum(ocp, info):
            status = "optimal"
        if fixed_viol > FIXED_ROW_TOL:
            status = "infeasible"
            info["fixed_row_violation"] = fixed_viol
        if status != "optimal":
            out = SolveOutcome.failure(status, f"hpipm: {info['raw_status']}", solve_s=solve_s)
            out.x = x if np.all(np.isfinite(x)) else None
            out.build_s, out.iterations, out.info = build_s, iters, info
            return out
        return SolveOutcome(
            x=x,
            y=equality_multipliers(qp, x, z),
            z=z,
            status="optimal",
            found=True,
            solve_s=solve_s,
            build_s=build_s,
            wall_s=math.nan,
            iterations=iters,
            active_set_changes=None,
            n_active=None,
            working_set=None,
            info=info,
        )

    def _stalled_at_optimum(self, ocp: OcpQp, info: dict[str, Any]) -> bool:
        """Whether an IPM stopped by ``iter_max`` holds the optimum all the same.

        True when no iteration budget stopped it, its stationarity, equality
        and inequality residuals meet their tolerances and its complementarity
        is within :data:`COMP_STALL` times ``tol_comp``: HPIPM's complementarity
        floors at ~1.5e-11 on some windows (fast, windows 0 and 160) and no
        iteration count lowers it, while the profile asks for eps / 100 (see
        :mod:`walkqp.backends.settings`).  ``info["stalled"]`` records it;
        the benchmark checks the answer's KKT residuals itself.
        """
        if self.budget.kind == "iterations":
            return False
        res = ocp.residuals()
        info["residuals"] = res
        tol = {k: float(self._options.get(f"tol_{k}", math.inf)) for k in res}
        ok = all(res[k] <= tol[k] for k in ("stat", "eq", "ineq"))
        ok = ok and res["comp"] <= COMP_STALL * tol["comp"]
        info["stalled"] = bool(ok)
        return bool(ok)

    def _write_start(self, qp: WindowQP, st: _Structure, U: np.ndarray) -> None:
        """The primal start: jerks ``U`` and the states they give from the window's state (7)."""
        pred = qp.precomputed.pred
        N, nf, M = qp.layout.n_samples, st.n_fixed, st.M
        s = np.asarray(qp.structure.state, dtype=float)
        Ut = np.column_stack([U[:N], U[N:]])
        X = np.empty((N, 6))
        for i, (Ps, Pu) in enumerate(
            ((pred.Pps, pred.Ppu), (pred.Pvs, pred.Pvu), (pred.Pas, pred.Pau))
        ):
            X[:, [i, i + 3]] = Ps @ s + Pu @ Ut
        ocp = st.ocp
        ocp.blocks["u"][:M] = Ut[nf:]
        ocp.blocks["x"][1:] = X[nf:]
        ocp.blocks["pi"][:] = 0.0
        ocp.blocks["lam_lg"][:] = 0.0
        ocp.blocks["lam_ug"][:] = 0.0


def make_adapter(variant: str, settings: dict[str, Any] | None = None) -> HpipmAdapter:
    """Factory for the registry: ``HpipmAdapter(variant, settings)``."""
    return HpipmAdapter(variant, settings)
