"""A guess that is not optimal: the start the method goes on from, and the fused compiled call.

* :func:`walkqp.solver.first_iteration` hands back x_W as the start exactly when
  it is feasible with the guessed rows active and only a multiplier is
  negative; the method from there ends at the QP's optimum.
* :func:`walkqp.solver.resume.resume` is :func:`walkqp.solver.feasible.feasible_point`
  followed by :func:`walkqp.solver.structured.solve_structured` (or the latter
  from x_W): the same iterates, working sets, counts and statuses.
* the incremental independence test of the method's start
  (:func:`walkqp.solver.structured._append_row`) takes the decisions of the test
  that factorises S_W anew for every row (:func:`walkqp.solver.structured._independent`).
"""

from __future__ import annotations

import numpy as np
import pytest

from walkqp.mpc.closedloop import quadprog_solver
from walkqp.solver import compiled, feasible, first_iteration, solve_active_set, structured
from walkqp.solver.dependence import threshold
from walkqp.solver.resume import resume, resume_scratch
from walkqp.solver.sampled import SampledRows

SCENARIOS = ["nominal", "perturbed", "variable", "variable-perturbed", "fast"]


def _wrong_sets(qp, active, rng):
    """The true set with a row missing (x_W violates it) and with a row too many
    (a negative multiplier, x_W often feasible)."""
    m = qp.h.shape[0]
    if len(active):
        yield active[:-1]
        yield active[1:]
    for extra in rng.choice(np.setdiff1d(np.arange(m), active), 3, replace=False):
        yield np.sort(np.append(active, extra))


@pytest.mark.parametrize("name", SCENARIOS)
def test_first_iteration_starts_from_x_w_only_when_it_is_a_feasible_point_on_w(rollouts, name):
    ro = rollouts(name)
    rng = np.random.default_rng(3)
    starts = 0
    for w in ro.windows[::4]:
        qp = w.qp
        st, pre = qp.structure, qp.precomputed
        G = SampledRows(st.Pzu, st.row_sample, st.normals)
        active = np.unique(np.asarray(w.active, dtype=np.intp))
        nf = qp.layout.n_fixed if qp.A is not None else 0
        for W in _wrong_sets(qp, active, rng):
            where = f"{name} window {qp.index}, W = {W.tolist()}"
            res, x_w = first_iteration(
                qp.q, G, qp.h, qp.A, qp.b, working_set=W, hess_inv=pre.Hinv_block
            )
            code = compiled.first_subproblem(qp.q, qp.h, qp.b, nf, st, pre, W)[0]
            assert (x_w is not None) == (code == compiled.NEGATIVE), where
            if x_w is None:
                continue
            assert res is None, where
            g = G.dot(x_w) - qp.h
            assert g.max() <= 1e-9 and np.all(np.abs(g[W]) <= 1e-9), where
            out = solve_active_set(
                None, qp.q, qp.G, qp.h, qp.A, qp.b, x0=x_w, working_set=W, chol=qp.chol
            )
            ref = quadprog_solver(qp)
            assert out.status == "optimal", where
            assert np.allclose(out.x, ref.x, rtol=0, atol=1e-7), where
            assert out.removed >= 1, where  # its first change drops a guessed row
            starts += 1
    assert starts >= 5  # the case is met, not only its absence


@pytest.mark.parametrize("name", SCENARIOS)
def test_resume_is_the_feasible_point_then_the_structured_method(rollouts, name):
    ro = rollouts(name)
    rng = np.random.default_rng(4)
    seen = {"eq14": 0, "x_w": 0}
    for w in ro.windows[::3]:
        qp = w.qp
        st, pre = qp.structure, qp.precomputed
        nf = qp.layout.n_fixed if qp.A is not None else 0
        N, m = pre.Hinv_block.shape[0], qp.h.shape[0]
        scratch = resume_scratch(N, m, nf)
        active = np.unique(np.asarray(w.active, dtype=np.intp))
        for W in _wrong_sets(qp, active, rng):
            code, x, *_ = compiled.first_subproblem(qp.q, qp.h, qp.b, nf, st, pre, W)
            if code == compiled.OPTIMAL:
                continue
            x_w = x if code == compiled.NEGATIVE else None
            if x_w is None:
                x0, kept_ref = feasible.feasible_point(qp, W, qp.geometry)
            else:
                x0, kept_ref = x_w.copy(), W
            ref = structured.solve_structured(
                qp.q, qp.h, qp.b, nf, st, pre, x0=x0, working_set=kept_ref,
                chol=qp.chol, chol_inv=pre.chol_inv, A=qp.A,
            )  # fmt: skip
            for sc in (None, scratch):
                got, kept = resume(qp, W, qp.geometry, x_w, scratch=sc)
                where = f"{name} window {qp.index}, W = {W.tolist()}, scratch {sc is not None}"
                assert np.array_equal(kept, kept_ref), where
                assert (got.status, got.iterations, got.added, got.removed) == (
                    ref.status, ref.iterations, ref.added, ref.removed,
                ), where  # fmt: skip
                assert np.array_equal(got.working_set, ref.working_set), where
                assert np.allclose(got.x, ref.x, rtol=0, atol=1e-12), where
                assert np.allclose(got.z, ref.z, rtol=0, atol=1e-12), where
                if nf:
                    assert np.allclose(got.y, ref.y, rtol=0, atol=1e-12), where
            seen["eq14" if x_w is None else "x_w"] += 1
    assert seen["eq14"] >= 5 and seen["x_w"] >= 3, seen


def test_resume_keeps_nothing_of_a_call_in_the_next(rollouts):
    """With scratch kept from call to call, every result owns its x, z and working set."""
    qp = rollouts("variable-perturbed").windows[40].qp
    nf = qp.layout.n_fixed if qp.A is not None else 0
    scratch = resume_scratch(qp.precomputed.Hinv_block.shape[0], qp.h.shape[0], nf)
    active = np.unique(np.asarray(rollouts("variable-perturbed").windows[40].active, dtype=np.intp))
    a, _ = resume(qp, active[:-1], qp.geometry, scratch=scratch)
    snap = (a.x.copy(), a.z.copy(), a.working_set.copy())
    resume(qp, np.zeros(0, dtype=np.intp), qp.geometry, scratch=scratch)
    assert np.array_equal(a.x, snap[0]) and np.array_equal(a.z, snap[1])
    assert np.array_equal(a.working_set, snap[2])


def test_resume_refuses_unsorted_rows_and_scratch_of_other_sizes(rollouts):
    qp = rollouts("nominal").windows[10].qp
    assert resume(qp, np.array([5, 3]), qp.geometry) is None  # the caller takes the two steps
    with pytest.raises(ValueError, match="scratch"):
        resume(qp, np.zeros(0, dtype=np.intp), qp.geometry, scratch=resume_scratch(4, 10, 0))


def test_incremental_independence_takes_the_decisions_of_the_full_test(rollouts):
    """Rows of three edges at one sample are dependent (three normals in the plane):
    the grown factor must refuse the third as the from-scratch test does, and stay
    the Cholesky factor of S on the rows it accepted."""
    rng = np.random.default_rng(5)
    thr = threshold(1e-10)  # the kernels take the rule's threshold, not dep_tol
    for name in ("nominal", "fast", "variable"):
        for w in rollouts(name).windows[::25]:
            qp = w.qp
            st, pre = qp.structure, qp.precomputed
            B, R, Q = pre.Hinv_block, pre.Pzu_Hinv, pre.Pzu_Hinv_Pzu
            ks, nrm = st.row_sample, st.normals
            nf = qp.layout.n_fixed if qp.A is not None else 0
            me = 2 * nf
            N, m = B.shape[0], ks.shape[0]
            k0 = int(rng.integers(N))
            same = np.flatnonzero(ks == k0)[:3]  # three edges of one sample
            cands = np.concatenate([same, rng.choice(m, 10, replace=False), same[:1]])
            cap = structured.capacity(N, m, nf)
            kt = me + cap + 1
            W_ref = np.empty(cap + 1, dtype=np.intp)
            S, wx, wy, idx = np.empty((kt, kt)), np.empty(kt), np.empty(kt), np.empty(kt, np.int64)
            L, lx, ly, lidx = np.empty((kt, kt)), np.empty(kt), np.empty(kt), np.empty(kt, np.int64)
            compiled._assemble(B, R, Q, ks, nrm, W_ref, 0, nf, L, lx, ly, lidx)
            assert compiled._cholesky(L, me, 0.0)
            kw = 0
            refused = 0
            for c in cands:
                c = int(c)
                full = structured._independent(
                    B, R, Q, ks, nrm, W_ref, kw, nf, c, thr, S, wx, wy, idx
                )
                grown = structured._append_row(
                    B, R, Q, ks, nrm, me + kw, nf, c, thr, L, lx, ly, lidx
                )
                assert full == grown, (name, qp.index, c)
                if full:
                    W_ref[kw] = c
                    kw += 1
                else:
                    refused += 1
            assert refused >= 2  # the third edge and the repeated row
            k = me + kw
            Sw = np.empty((k, k))
            compiled._assemble(B, R, Q, ks, nrm, W_ref, kw, nf, Sw, wx, wy, idx)
            Sfull = np.tril(Sw) + np.tril(Sw, -1).T
            Lk = np.tril(L[:k, :k])
            assert np.allclose(Lk @ Lk.T, Sfull, rtol=1e-10, atol=1e-12 * np.abs(Sfull).max())


def test_solve_qp_goes_on_from_x_w_when_only_a_multiplier_is_negative(rollouts):
    """The public entry point with ``hess_inv`` and a guess one row too many: phase
    ``working_set_point`` (no LP, no eq. 14), the optimum, and the extra row dropped."""
    import walkqp

    ro = rollouts("nominal")
    rng = np.random.default_rng(6)
    met = 0
    for w in ro.windows[::10]:
        qp = w.qp
        active = np.unique(np.asarray(w.active, dtype=np.intp))
        Hinv = np.linalg.inv(qp.P)
        for extra in rng.choice(np.setdiff1d(np.arange(qp.h.shape[0]), active), 4, replace=False):
            guess = np.sort(np.append(active, extra))
            sol = walkqp.solve_qp(qp.P, qp.q, qp.G, qp.h, working_set=guess, hess_inv=Hinv)
            assert sol.found and np.max(np.abs(sol.x - w.x)) < 1e-8
            if sol.extras["phase1"] == "working_set_point":
                assert sol.extras["removed"] >= 1
                assert extra not in set(sol.extras["working_set"].tolist())
                met += 1
    assert met >= 3
