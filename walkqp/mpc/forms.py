"""The window QP in the form a solver consumes: condensed, sparse, or partially condensed.

A *formulation* names one assembly of the window's
:class:`walkqp.mpc.ocp.WindowOCP`:

``condensed``
    The QP (12) s.t. (10) in U = [U^x; U^y] only, as
    :class:`walkqp.mpc.window.WindowBuilder` builds it (dense P and G).
``sparse``
    Multiple shooting: states and jerks are variables, the dynamics (3) are
    equality rows (:mod:`walkqp.mpc.sparse`).
``partial:M``
    Partial condensing in blocks of M stages: the block-start states and
    all jerks are variables (:mod:`walkqp.mpc.partial`).  ``partial:N`` (one
    block) is the condensed QP, ``partial:1`` has every state but x_N.

All three give the same U, the same polygon multipliers and the same value
of (11): with ``constant`` each form's objective ``1/2 w'Pw + q'w + constant``
is (11) exactly.  :class:`FormBuilder` builds a form's window from
``(t0, state)`` or again from a built window (:meth:`FormBuilder.rebuild`,
what :mod:`walkqp.bench.buildtime` times): it reads the builder's frame
(:meth:`walkqp.mpc.window.WindowBuilder.frame`, the state-independent part of
a window) and keeps, per frame, the form's matrices and the affine map from
the state to its vectors (:class:`walkqp.mpc.assembly.FrameForm`); a window
is then one (7, n + m + meq) product.  WindowBuilder knows nothing of the forms.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as spa

from walkqp.mpc import partial as partial_form
from walkqp.mpc import sparse as sparse_form
from walkqp.mpc.assembly import FrameForm, StageLift
from walkqp.mpc.lazy import Template
from walkqp.mpc.model import output_row
from walkqp.mpc.ocp import WindowOCP, stage_matrices
from walkqp.mpc.qp import WindowLayout, WindowQP
from walkqp.mpc.sampling import SamplingError

CONDENSED = "condensed"
SPARSE = "sparse"
#: the formulation names (``partial:M`` for any whole M >= 1)
FORMULATIONS = (CONDENSED, SPARSE, "partial:M")


class FormulationError(ValueError):
    """A formulation name that is not one of :data:`FORMULATIONS`."""


def parse_formulation(name: Any, where: str = "formulation") -> tuple[str, int]:
    """``(kind, M)`` of a formulation name: ``("condensed", 0)``, ``("sparse", 0)``, ``("partial", M)``.

    Raises
    ------
    FormulationError
        Naming ``where`` (e.g. the solver-set file and key) and the valid names.
    """
    if isinstance(name, str):
        s = name.strip()
        if s in (CONDENSED, SPARSE):
            return s, 0
        if s.startswith("partial:"):
            tail = s.split(":", 1)[1]
            if tail.isdigit() and int(tail) >= 1:
                return "partial", int(tail)
            raise FormulationError(
                f"{where}: {name!r}: the block length of partial:M must be a whole number >= 1"
            )
    raise FormulationError(
        f"{where}: unknown formulation {name!r} (valid: {', '.join(FORMULATIONS)})"
    )


def canonical(name: str, where: str = "formulation") -> str:
    """The formulation's name as rows record it (``"partial:5"``, ``"sparse"``, ...)."""
    kind, M = parse_formulation(name, where)
    return f"partial:{M}" if kind == "partial" else kind


@dataclass(frozen=True)
class FormedQP:
    """One window QP in one formulation, in qpsolvers' convention, with its window's bookkeeping.

    ``minimize 1/2 w'Pw + q'w  s.t.  G w <= h, A w = b``; ``lb``/``ub`` are
    unused (None: fixed jerks are equality rows).  P, G, A are CSC (shared by
    the windows of a frame or sequence; read, never written) except in the
    condensed form, whose arrays are the window's.

    Attributes
    ----------
    formulation : canonical name (``"sparse"``, ``"partial:15"``, ...).
    layout, index, t, state, sampling_id, name : those of the window
        (:class:`walkqp.mpc.qp.WindowQP`).
    u_index : (2N,) the jerks, ``U = w[u_index]`` (``[U^x; U^y]``).
    row_map : (m,) the G row of each polygon row of the condensed window
        (same sample, same edge; the identity in every form here).
    constant : the objective's constant: ``1/2 w'Pw + q'w + constant`` is (11).
    precomputed : the sequence's :class:`walkqp.mpc.assembly.StageLift` (P is
        its H; lifts jerks to w for a warm start); None for ``condensed``.
    structure : always None (what a worker's window encoding looks for).
    window : the condensed window it was formed from, when it was (not
        pickled: a worker gets the form alone).
    """

    formulation: str
    P: Any
    q: np.ndarray
    G: Any
    h: np.ndarray
    A: Any
    b: np.ndarray | None
    layout: WindowLayout
    index: int
    t: float
    state: np.ndarray
    sampling_id: int
    name: str
    u_index: np.ndarray
    row_map: np.ndarray
    constant: float
    precomputed: Any = field(default=None, repr=False, compare=False)
    structure: Any = field(default=None, repr=False, compare=False)
    window: Any = field(default=None, repr=False, compare=False)
    lb: np.ndarray | None = None
    ub: np.ndarray | None = None

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["window"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        object.__setattr__(self, "__dict__", state)

    @property
    def n_vars(self) -> int:
        return int(self.P.shape[0])

    @property
    def n_ineq(self) -> int:
        return int(self.h.shape[0])

    @property
    def n_eq(self) -> int:
        return 0 if self.A is None else int(self.A.shape[0])

    @property
    def is_sparse(self) -> bool:
        return spa.issparse(self.P)

    def jerks(self, w: np.ndarray) -> np.ndarray:
        """U = [U^x; U^y] of a solution ``w`` of this form."""
        return np.asarray(w, dtype=float)[self.u_index]

    def lift(self, U: np.ndarray) -> np.ndarray:
        """The w of this form with jerks ``U`` from this window's state (the dynamics hold)."""
        if self.precomputed is None:
            return np.array(U, dtype=float)
        return self.precomputed.lift(self.state, U)

    def objective(self, w: np.ndarray) -> float:
        """``1/2 w'Pw + q'w`` (without the constant)."""
        w = np.asarray(w, dtype=float)
        return float(0.5 * w @ (self.P @ w) + self.q @ w)

    def problem(self) -> dict[str, Any]:
        """Fresh copies of (P, q, G, h, A, b, lb, ub) for a solver call (CSC stays CSC)."""

        def cp(a: Any) -> Any:
            if a is None:
                return None
            if spa.issparse(a):
                return a.copy()
            return np.array(a, dtype=float, order="C", copy=True)

        return {k: cp(getattr(self, k)) for k in ("P", "q", "G", "h", "A", "b", "lb", "ub")}


def condensed_constant(qp: WindowQP) -> float:
    """The constant (12) drops from (11): ``1/2 sum_a (alpha |Pvs x0^a|^2 + beta |Pps x0^a - S_ref^a|^2)``."""
    d = qp.precomputed
    x0 = np.asarray(qp.state, dtype=float)
    s_ref = np.asarray(qp.geometry.centre)[np.asarray(qp.layout.sample_polygon)]
    v = d.pred.Pvs @ x0
    p = d.pred.Pps @ x0 - s_ref
    return 0.5 * (d.alpha * float(np.sum(v**2)) + d.beta * float(np.sum(p**2)))


def from_condensed(qp: WindowQP) -> FormedQP:
    """The condensed window as a :class:`FormedQP` (its own arrays, the identity maps)."""
    return FormedQP(
        formulation=CONDENSED,
        P=qp.P,
        q=qp.q,
        G=qp.G,
        h=qp.h,
        A=qp.A,
        b=qp.b,
        layout=qp.layout,
        index=qp.index,
        t=qp.t,
        state=qp.state,
        sampling_id=qp.sampling_id,
        name=qp.name,
        u_index=np.arange(qp.n_vars, dtype=np.intp),
        row_map=np.arange(qp.n_ineq, dtype=np.intp),
        constant=condensed_constant(qp),
        window=qp,
    )


class _Frame:
    """A frame's form as the per-window build reads it.

    ``[q, h, b] = s @ M`` with ``s = [x_hat.ravel(), 1]`` is ``base`` (``M[6]``)
    plus ``x_hat.ravel() @ M_live`` on the columns ``live`` the state reaches
    (in the sparse form only b's first dynamics block: 6 of 8N + m + meq
    columns); the constant ``1/2 s'Ks`` is ``c0 + s6 (K6 s6 / 2 + k1)``,
    with ``K6`` None when it does not depend on the state.
    """

    __slots__ = ("form", "template", "base", "live", "M_live", "n", "m", "fixed_rows", "c0")
    __slots__ += ("K6", "k1")

    def __init__(self, form: FrameForm, template: Template) -> None:
        self.form, self.template = form, template
        M, K = form.M, form.K
        self.live = np.flatnonzero(np.any(M[:6] != 0.0, axis=0))
        self.base = np.ascontiguousarray(M[6])
        self.M_live = np.ascontiguousarray(M[:6, self.live])
        self.n, self.m = form.n, form.m
        self.fixed_rows = form.fixed_rows
        self.c0 = 0.5 * float(K[6, 6])
        state_part = bool(np.any(K[:6] != 0.0) or np.any(K[:, :6] != 0.0))
        self.K6 = np.ascontiguousarray(K[:6, :6]) if state_part else None
        self.k1 = 0.5 * (K[:6, 6] + K[6, :6])


#: the fields of a FormedQP that change from window to window of one frame
_VARYING = ("q", "h", "b", "index", "t", "state", "name", "constant", "window")


class FormBuilder:
    """Builds one formulation's windows from a :class:`walkqp.mpc.window.WindowBuilder`'s frames.

    Per sampling sequence (and number of fixed jerks) the form's P, A and
    lifting (:class:`walkqp.mpc.assembly.StageLift`); per frame its G and
    the affine map of the state (:class:`walkqp.mpc.assembly.FrameForm`) and
    a :class:`walkqp.mpc.lazy.Template` of its windows; per window one
    product.  For ``condensed`` the builder's own window is wrapped
    (:func:`from_condensed`).  Like the window builder, for one thread.
    """

    def __init__(self, builder: Any, formulation: str, *, max_frames: int | None = None) -> None:
        self.builder = builder
        self.kind, self.block = parse_formulation(formulation)
        self.formulation = canonical(formulation)
        self._stages: dict[tuple[int, int], StageLift] = {}
        self._blocks: dict[int, partial_form.Blocks] = {}
        self._ab: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._frames: dict[tuple[float, float | None, int], _Frame] = {}
        self.max_frames = int(max_frames if max_frames is not None else builder.max_patterns)

    # ------------------------------------------------------------ per window

    def build(
        self,
        t0: float,
        state: np.ndarray,
        *,
        index: int = 0,
        t_now: float | None = None,
        fixed: np.ndarray | None = None,
        name: str = "",
    ) -> FormedQP:
        """The window at ``(t0, t_now)`` from ``state`` in this formulation (as WindowBuilder.build)."""
        if self.kind == CONDENSED:
            qp = self.builder.build(t0, state, index=index, t_now=t_now, fixed=fixed, name=name)
            return from_condensed(qp)
        n_fixed = 0 if fixed is None else int(len(fixed))
        t = float(t_now if t_now is not None else t0)
        f = None if fixed is None or not n_fixed else np.asarray(fixed, dtype=float).T.reshape(-1)
        return self._assemble(t0, t_now, n_fixed, state, index, t, f, name, None)

    def rebuild(self, qp: WindowQP) -> FormedQP:
        """The window ``qp`` built again from its own state in this formulation.

        The grid start, the current time and the fixed jerks are read as
        :meth:`walkqp.mpc.window.WindowBuilder.rebuild` reads them; the result
        keeps ``qp`` as its ``window``.
        """
        if self.kind == CONDENSED:
            return from_condensed(self.builder.rebuild(qp))
        t0, t_now, f = self.builder.grid(qp)
        n = 0 if f is None else f.shape[0] // 2
        return self._assemble(t0, t_now, n, qp.state, qp.index, float(qp.t), f, qp.name, qp)

    def _assemble(
        self,
        t0: float,
        t_now: float | None,
        n_fixed: int,
        state: np.ndarray,
        index: int,
        t: float,
        fixed: np.ndarray | None,
        name: str,
        window: WindowQP | None,
    ) -> FormedQP:
        fr = self._frames.get((t0, t_now, n_fixed))
        if fr is None:
            fr = self.frame(t0, t_now, n_fixed)
        state = np.array(state, dtype=float)
        if state.shape != (3, 2):
            raise ValueError(f"state: shape {state.shape}, expected (3, 2)")
        s6 = state.reshape(-1)
        # [q, h, b] = s @ M, computed on the columns that depend on the state only
        v = fr.base.copy()
        v[fr.live] += s6.dot(fr.M_live)
        n, m = fr.n, fr.m
        b = v[n + m :]
        if n_fixed:
            b[fr.fixed_rows] = fixed
        constant = fr.c0
        if fr.K6 is not None:  # 1/2 s'Ks with s = [s6, 1]
            constant += float(s6.dot(fr.K6.dot(s6) * 0.5 + fr.k1))
        return fr.template.new(
            {
                "q": v[:n],
                "h": v[n : n + m],
                "b": b if b.shape[0] else None,
                "index": index,
                "t": t,
                "state": state,
                "name": name,
                "constant": constant,
                "window": window,
            }
        )

    # ------------------------------------------------------------ per frame

    def frame(self, t0: float, t_now: float | None, n_fixed: int) -> _Frame:
        """The form of the builder's frame at ``(t0, t_now)`` with ``n_fixed`` jerks (made once)."""
        key = (t0, t_now, n_fixed)
        hit = self._frames.get(key)
        if hit is not None:
            return hit
        wb = self.builder
        f = wb.frame(t0, t_now)
        wb._template(f, n_fixed)  # the frame's layout for n_fixed
        layout = f.layouts[n_fixed]
        ocp = self.frame_ocp(f, n_fixed)
        lift = self.stage(f.sampling_id, n_fixed, ocp)
        if self.kind == SPARSE:
            ff = sparse_form.frame_form(ocp, lift)
        else:
            ff = partial_form.frame_form(ocp, self.block, lift, self.blocks(f.sampling_id, ocp))
        shared = {
            "formulation": self.formulation,
            "P": lift.H,
            "G": ff.G,
            "A": lift.A,
            "layout": layout,
            "sampling_id": f.sampling_id,
            "u_index": lift.u_index,
            "row_map": ff.row_map,
            "precomputed": lift,
            "structure": None,
            "lb": None,
            "ub": None,
        }
        out = _Frame(ff, Template(FormedQP, shared, _VARYING))
        if len(self._frames) >= self.max_frames:
            del self._frames[next(iter(self._frames))]
        self._frames[key] = out
        return out

    def stage(self, sampling_id: int, n_fixed: int, ocp: WindowOCP) -> StageLift:
        """P, A and the lifting of a sequence with ``n_fixed`` fixed jerks (made once)."""
        key = (sampling_id, n_fixed)
        lift = self._stages.get(key)
        if lift is None:
            if self.kind == SPARSE:
                lift = sparse_form.stage(ocp)
            else:
                lift = partial_form.stage(ocp, self.block, self.blocks(sampling_id, ocp))
            self._stages[key] = lift
        return lift

    def blocks(self, sampling_id: int, ocp: WindowOCP) -> partial_form.Blocks:
        """The block predictions of a sequence (partial condensing only; made once)."""
        bl = self._blocks.get(sampling_id)
        if bl is None:
            bl = self._blocks[sampling_id] = partial_form.Blocks(ocp, self.block)
        return bl

    def frame_ocp(self, f: Any, n_fixed: int) -> WindowOCP:
        """The :class:`WindowOCP` of a frame, state zero (its forms never read it)."""
        d = f.data
        ab = self._ab.get(f.sampling_id)
        if ab is None:
            ab = self._ab[f.sampling_id] = stage_matrices(d.intervals)
        return WindowOCP(
            intervals=d.intervals,
            A=ab[0],
            B=ab[1],
            C=output_row(d.com_height, d.gravity),
            x0=np.zeros((3, 2)),
            alpha=float(d.alpha),
            beta=float(d.beta),
            s_ref=np.asarray(self.builder.geometry.centre)[np.asarray(f.phase)],
            row_sample=np.asarray(f.pattern.row_sample, dtype=np.intp),
            normals=np.asarray(f.normals, dtype=float),
            offsets=np.asarray(f.offsets, dtype=float),
            fixed=np.zeros((n_fixed, 2)),
        )

    def precompute_all(self) -> int:
        """The form of every frame of the scenario's rollout (untimed), as WindowBuilder.precompute_all.

        Returns the number of frames kept.
        """
        wb = self.builder
        if self.kind == CONDENSED:
            return wb.precompute_all()
        dt = wb.scenario.sampling.control_dt
        for t0, t_now in wb.window_times():
            n_fixed = 0 if t_now is None else int(round((t_now - t0) / dt))
            try:
                self.frame(t0, t_now, n_fixed)
            except SamplingError:
                continue
        return len(self._frames)

    def precompute(self, windows: list[WindowQP]) -> None:
        """Make the frames of ``windows`` before any timed build (untimed, like precompute_all)."""
        for qp in windows:
            self.rebuild(qp)


# ------------------------------------------------------------ outcomes


def condensed_duals(window: WindowQP, U: np.ndarray, z: np.ndarray | None) -> np.ndarray | None:
    """The fixed-jerk multipliers y of the condensed window from its U and polygon duals z.

    Stationarity of (12) with ``A U = b`` selecting jerks: ``y = -(P U + q + G'z)[fixed]``
    (the rows of A pick one jerk each, so y is read off the gradient).
    """
    if window.A is None or z is None:
        return None
    g = window.P @ U + window.q + window.G.T @ z
    rows, cols = np.nonzero(window.A)
    y = np.zeros(window.A.shape[0])
    y[rows] = -g[cols]
    return y


def to_condensed(formed: FormedQP, outcome: Any) -> Any:
    """``outcome`` of ``formed`` as an outcome of its condensed window (a copy).

    x becomes U = w[u_index]; the polygon multipliers z and the working set
    are read through ``row_map``; the equality multipliers become those of
    the condensed window's fixed-jerk rows (:func:`condensed_duals`).  The
    form's own solution stays in ``info["form_x"]``.
    """
    import copy

    if formed.formulation == CONDENSED:
        return outcome
    out = copy.copy(outcome)
    out.info = dict(outcome.info)
    if outcome.x is not None and np.asarray(outcome.x).shape == (formed.n_vars,):
        out.x = formed.jerks(outcome.x)
    elif outcome.x is not None:
        out.x = None
        out.found = False
    z = None
    if outcome.z is not None and np.asarray(outcome.z).shape == (formed.n_ineq,):
        z = np.asarray(outcome.z, dtype=float)[formed.row_map]
    out.z = z
    if outcome.working_set is not None:
        inverse = np.full(formed.n_ineq, -1, dtype=np.intp)
        inverse[formed.row_map] = np.arange(formed.row_map.shape[0])
        ws = np.asarray(outcome.working_set, dtype=np.intp)
        out.working_set = inverse[ws[(ws >= 0) & (ws < formed.n_ineq)]]
    window = formed.window
    out.y = None
    if window is not None and out.x is not None and window.A is not None:
        out.y = condensed_duals(window, out.x, z)
    return out
