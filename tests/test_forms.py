"""The window QP in three forms (walkqp.mpc.forms): the same U, objective and active rows.

Each form is checked on every window of every built-in scenario's reference
rollout by the optimality conditions on the reference's active set: the
equality-constrained QP of the form with the reference's active polygon rows
as equalities is solved exactly (one sparse KKT solve); its jerks must be the
reference's U (1e-8), the point must satisfy every other row, and the
multipliers of the active rows must be nonnegative.  Those are the KKT
conditions of the form's QP: the form's optimum is that point, with the same
active rows (mapped through ``row_map``) and the same multipliers as the
condensed window.  A real solver (Clarabel) checks a sample through the
solver-facing ``problem()`` path.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as spa
import scipy.sparse.linalg as spla

from walkqp.mpc.forms import (
    FormBuilder,
    FormulationError,
    canonical,
    from_condensed,
    parse_formulation,
    to_condensed,
)

SCENARIOS = ["nominal", "perturbed", "variable", "variable-perturbed", "fast", "push-strong"]
FORMS = ["sparse", "partial:5", "partial:15", "partial:25"]


def kkt_solve(F, active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(w, z_active) of min 1/2 w'Pw + q'w s.t. A w = b, G[active] w = h[active] (exact)."""
    P = spa.csc_matrix(F.P)
    G = spa.csr_matrix(F.G)[F.row_map[active]]
    rows = [G] if F.A is None else [spa.csr_matrix(F.A), G]
    rhs = [F.h[F.row_map[active]]] if F.A is None else [F.b, F.h[F.row_map[active]]]
    E = spa.vstack(rows, format="csc")
    K = spa.bmat([[P, E.T], [E, None]], format="csc")
    r = np.concatenate([-F.q, *rhs])
    lu = spla.splu(K)
    sol = lu.solve(r)
    sol += lu.solve(r - K @ sol)  # one step of refinement
    n = F.n_vars
    lam = sol[n:]
    return sol[:n], lam[lam.shape[0] - active.shape[0] :]


def check_window(F, ref_U, active, cond, cond_obj, cond_z) -> None:
    w, z = kkt_solve(F, active)
    U = F.jerks(w)
    scale = max(1.0, float(np.max(np.abs(ref_U))))
    assert np.max(np.abs(U - ref_U)) <= 1e-8 * scale, (F.name, F.formulation)
    # every polygon row holds, the active ones with nonnegative multipliers (KKT)
    viol = spa.csr_matrix(F.G) @ w - F.h
    assert np.max(viol) <= 1e-8, (F.name, F.formulation)
    assert np.all(z >= -1e-7 * max(1.0, float(np.max(np.abs(z), initial=0.0)))), F.name
    np.testing.assert_allclose(z, cond_z, rtol=1e-6, atol=1e-8)
    # the form's objective is (11) at its own point, and its optimum is the condensed one
    f = F.objective(w) + F.constant
    assert abs(f - cond(U)) <= 1e-10 * max(1.0, abs(f)), (F.name, F.formulation)
    assert abs(f - cond_obj) <= 1e-8 * max(1.0, abs(cond_obj)), (F.name, F.formulation)


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_form_has_the_reference_optimum_on_every_window(rollouts, name):
    ro = rollouts(name)
    wins = [w for w in ro.windows if w.x is not None and w.active is not None]
    assert len(wins) >= 100
    builders = [FormBuilder(ro.builder, f) for f in FORMS]
    for rec in wins:
        C = from_condensed(rec.qp)
        active = np.asarray(rec.active, dtype=np.intp)
        U_c, z_c = kkt_solve(C, active)
        np.testing.assert_allclose(U_c, rec.x, atol=1e-8 * max(1.0, np.abs(rec.x).max()))
        obj = C.objective(U_c) + C.constant

        def cond(U, C=C):
            return C.objective(U) + C.constant

        for fb in builders:
            check_window(fb.rebuild(rec.qp), rec.x, active, cond, obj, z_c)


def test_a_real_solver_gives_the_same_solution_in_every_form(rollouts):
    import qpsolvers

    ro = rollouts("fast")  # fixed jerks (16c) and left-out past rows
    forms = ["condensed", "sparse", "partial:1", "partial:15", "partial:100"]
    builders = {f: FormBuilder(ro.builder, f) for f in forms}
    for rec in [w for w in ro.windows if w.x is not None][3:300:97]:
        assert rec.qp.layout.n_fixed or rec.qp.index % 4 == 0
        objs = []
        for f, fb in builders.items():
            F = fb.rebuild(rec.qp)
            sol = qpsolvers.solve_problem(
                qpsolvers.Problem(**F.problem()),
                solver="clarabel",
                tol_gap_abs=1e-12,
                tol_gap_rel=1e-12,
                tol_feas=1e-12,
            )
            assert sol.found, (f, rec.qp.name)
            np.testing.assert_allclose(F.jerks(sol.x), rec.x, atol=1e-7)
            objs.append(F.objective(sol.x) + F.constant)
            out = to_condensed(F, _Outcome(sol.x, sol.z, sol.y))
            np.testing.assert_allclose(out.x, F.jerks(sol.x))
            if rec.qp.A is not None:
                # the condensed window's fixed-jerk multipliers close its stationarity
                r = rec.qp.P @ out.x + rec.qp.q + rec.qp.G.T @ out.z + rec.qp.A.T @ out.y
                assert np.max(np.abs(r)) < 1e-6
        np.testing.assert_allclose(objs, objs[0], rtol=1e-9)


class _Outcome:
    def __init__(self, x, z, y):
        self.x, self.z, self.y = x, z, y
        self.working_set = None
        self.found = True
        self.info = {}


def test_one_block_is_the_condensed_qp_and_blocks_of_one_the_sparse_states(rollouts):
    ro = rollouts("variable")
    rec = ro.windows[17]
    qp = rec.qp
    N = qp.layout.n_samples
    one = FormBuilder(ro.builder, f"partial:{N}").rebuild(qp)
    np.testing.assert_allclose(one.P.toarray(), qp.P, atol=1e-12 * np.abs(qp.P).max())
    np.testing.assert_allclose(one.G.toarray(), qp.G, atol=1e-13)
    np.testing.assert_allclose(one.q, qp.q, atol=1e-9 * np.abs(qp.q).max())
    np.testing.assert_allclose(one.h, qp.h, atol=1e-12)
    assert one.A is None and np.array_equal(one.u_index, np.arange(2 * N))
    assert one.constant == pytest.approx(from_condensed(qp).constant, rel=1e-12)
    sp = FormBuilder(ro.builder, "sparse").rebuild(qp)
    p1 = FormBuilder(ro.builder, "partial:1").rebuild(qp)
    assert sp.n_vars == 8 * N and p1.n_vars == 8 * N - 6  # all states but x_N
    assert sp.n_eq == 6 * N and p1.n_eq == 6 * (N - 1)
    # the dynamics hold at a lifted point, in both
    U = rec.x
    for F in (sp, p1):
        w = F.lift(U)
        assert np.max(np.abs(F.A @ w - F.b)) < 1e-10
        np.testing.assert_allclose(F.jerks(w), U)


def test_the_sparse_form_does_not_depend_on_the_state(rollouts):
    ro = rollouts("nominal")
    fb = FormBuilder(ro.builder, "sparse")
    a, b = (fb.rebuild(ro.windows[i].qp) for i in (40, 40))
    t0 = float(a.layout.sample_times[0] - a.layout.intervals[0])
    c = fb.build(t0, np.zeros((3, 2)), index=40)
    assert a.P is c.P and a.G is c.G and a.A is c.A  # shared per frame / sequence
    np.testing.assert_array_equal(a.q, c.q)
    np.testing.assert_array_equal(a.h, c.h)
    assert np.count_nonzero(c.b) == 0 and np.count_nonzero(a.b) > 0
    assert a.b is not b.b and a.q is not b.q  # each window its own vectors
    assert spa.isspmatrix_csc(a.P) and spa.isspmatrix_csc(a.G) and spa.isspmatrix_csc(a.A)


def test_a_formed_window_pickles_without_its_condensed_window(rollouts):
    import pickle

    ro = rollouts("nominal")
    F = FormBuilder(ro.builder, "partial:5").rebuild(ro.windows[3].qp)
    assert F.window is ro.windows[3].qp
    G = pickle.loads(pickle.dumps(F))
    assert G.window is None and G.formulation == "partial:5"
    np.testing.assert_array_equal(G.q, F.q)
    assert (G.G != F.G).nnz == 0


@pytest.mark.parametrize(
    "name, parsed",
    [("condensed", ("condensed", 0)), ("sparse", ("sparse", 0)), ("partial:15", ("partial", 15))],
)
def test_formulation_names(name, parsed):
    assert parse_formulation(name) == parsed
    assert canonical(f" {name}") == name


@pytest.mark.parametrize("bad", ["dense", "partial", "partial:0", "partial:x", "partial:-2", 5])
def test_bad_formulation_names_are_refused_with_the_valid_ones(bad):
    with pytest.raises(FormulationError, match=r"solvers/x.toml: solver\[0\].formulation"):
        parse_formulation(bad, "solvers/x.toml: solver[0].formulation")
