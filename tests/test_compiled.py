"""The compiled first subproblem (walkqp.solver.compiled) against the Python reference.

:func:`first_subproblem` must say "optimal" exactly when
:func:`walkqp.solver.equality.solve_working_set` returns a result, with the
same x, multipliers and objective, on every window of every built-in scenario,
for the true active set and for sets that are wrong in each way the hot start
can be wrong (a row missing, a row too many, a row of the wrong edge).  With
``check=False`` it is :func:`walkqp.solver.equality.solve_equality`.
"""

from __future__ import annotations

import numpy as np
import pytest

from walkqp.backends.isolation import IsolatedAdapter
from walkqp.backends.walkqp import make_adapter
from walkqp.solver import compiled, solve_equality, solve_working_set
from walkqp.solver.sampled import SampledRows

SCENARIOS = ["nominal", "perturbed", "variable", "variable-perturbed", "fast"]


def _candidates(qp, active, rng):
    m = qp.h.shape[0]
    yield active
    if len(active):
        yield active[:-1]  # a row missing: a negative-free but infeasible x_W
    extra = rng.choice(np.setdiff1d(np.arange(m), active), 2, replace=False)
    yield np.sort(np.concatenate([active, extra[:1]]))  # a row too many: a negative multiplier
    yield np.sort(np.concatenate([active, extra]))
    yield np.zeros(0, dtype=np.intp)


@pytest.mark.parametrize("name", SCENARIOS)
def test_first_subproblem_is_solve_working_set_on_every_window(rollouts, name):
    ro = rollouts(name)
    rng = np.random.default_rng(1)
    outcomes = {True: 0, False: 0}
    for w in ro.windows:
        qp, st, pre = w.qp, w.qp.structure, w.qp.precomputed
        G = SampledRows(st.Pzu, st.row_sample, st.normals)
        nf = qp.layout.n_fixed if qp.A is not None else 0
        active = np.unique(np.asarray(w.active, dtype=np.intp))
        for W in _candidates(qp, active, rng):
            W = np.asarray(W, dtype=np.intp)
            where = f"{name} window {qp.index}, W = {W.tolist()}"
            ref = solve_working_set(
                qp.q, G, qp.h, qp.A, qp.b, working_set=W, hess_inv=pre.Hinv_block
            )
            code, x, lam, z, obj = compiled.first_subproblem(qp.q, qp.h, qp.b, nf, st, pre, W)
            assert (code == compiled.OPTIMAL) == (ref is not None), (where, code)
            outcomes[ref is not None] += 1
            if ref is not None:
                assert np.allclose(x, ref.x, rtol=0, atol=1e-10), where
                assert np.allclose(z, ref.z, rtol=1e-8, atol=1e-9), where
                assert abs(obj - ref.objective) <= 1e-9 * max(1.0, abs(ref.objective)), where
                if nf:
                    assert np.allclose(lam[: 2 * nf], ref.y, rtol=1e-8, atol=1e-9), where
            eq = solve_equality(qp.q, G, qp.h, qp.A, qp.b, W, pre.Hinv_block)
            code, x, lam, z, obj = compiled.first_subproblem(
                qp.q, qp.h, qp.b, nf, st, pre, W, check=False
            )
            if W is active:  # well conditioned: both solve it
                assert code == compiled.OPTIMAL and eq is not None, where
            # a dependent set (three edges of one sample) may pass LAPACK's test with a
            # garbage x (|x| ~ 1e18) and fail the kernel's, or the reverse: compare the
            # well-conditioned answers
            C = G[W] if qp.A is None else np.vstack([qp.A, G[W]])
            well = len(W) == 0 or np.linalg.cond(C @ pre.Hinv @ C.T) < 1e10
            if code == compiled.OPTIMAL and eq is not None and well:
                assert np.allclose(x, eq[0], rtol=0, atol=1e-10), where
                assert np.allclose(lam, eq[1], rtol=1e-8, atol=1e-9), where
    # both answers occur: the test exercises the optimality test, not one branch of it
    assert outcomes[True] >= len(ro.windows) and outcomes[False] >= len(ro.windows)


def test_first_subproblem_rejects_bad_sets(rollouts):
    w = rollouts("nominal").windows[50]
    qp, st, pre = w.qp, w.qp.structure, w.qp.precomputed
    active = np.unique(np.asarray(w.active, dtype=np.intp))
    code = compiled.first_subproblem(qp.q, qp.h, None, 0, st, pre, np.r_[active, active[:1]])[0]
    assert code == compiled.SINGULAR  # a repeated row: S is singular
    code = compiled.first_subproblem(qp.q, qp.h, None, 0, st, pre, np.array([len(qp.h)]))[0]
    assert code == compiled.OUT_OF_RANGE
    with pytest.raises(ValueError, match="out of range"):
        make_adapter("oracle")._first(qp, np.array([-1], dtype=np.intp), check=True)
    h = qp.h.copy()
    h[active[0]] = np.nan
    code = compiled.first_subproblem(qp.q, h, None, 0, st, pre, active)[0]
    assert code != compiled.OPTIMAL  # a NaN never passes as optimal


def test_fixes_leading_jerks(rollouts):
    ro = rollouts("fast")
    qp = next(w.qp for w in ro.windows if w.qp.A is not None)
    nf = qp.layout.n_fixed
    assert compiled.fixes_leading_jerks(qp.A, nf)
    A = qp.A.copy()
    A[0, 0], A[0, 1] = 0.0, 1.0  # fixes another jerk
    assert not compiled.fixes_leading_jerks(A, nf)
    assert not compiled.fixes_leading_jerks(qp.A, nf + 1)
    ad = make_adapter("guess")
    qp2 = type(qp)(**{**qp.__dict__, "A": A}) if hasattr(qp, "__dict__") else None
    if qp2 is not None:
        assert not ad._kernel_ok(qp2)  # then the Python path runs
    assert ad._kernel_ok(qp)


@pytest.mark.parametrize("variant", ["floor", "oracle", "guess", "cold"])
def test_compiled_and_python_variants_agree(rollouts, variant):
    """The adapter with the kernels and pair maps, and with neither (the Python reference):
    same statuses, iterations, working sets, x; and every outcome keeps its own arrays
    (the guess's scratch buffers are reused from window to window, its answers are not)."""
    for name in SCENARIOS:
        ro = rollouts(name)
        a = make_adapter(variant, {"compiled": True})
        b = make_adapter(variant, {"compiled": False, "pair_maps": False})
        assert a.compiled and a.pair_maps and not b.compiled and not b.pair_maps
        pa = pb = prev_qp = None
        kept = []
        for w in ro.windows:
            oa, ob = a.solve(w.qp, pa, prev_qp), b.solve(w.qp, pb, prev_qp)
            kept.append((oa, ob, w.qp.index))
            where = f"{name} window {w.qp.index} ({variant})"
            assert (oa.status, oa.iterations, oa.active_set_changes) == (
                ob.status,
                ob.iterations,
                ob.active_set_changes,
            ), where
            assert np.array_equal(np.sort(oa.working_set), np.sort(ob.working_set)), where
            assert np.allclose(oa.x, ob.x, rtol=0, atol=1e-10), where
            pa, pb, prev_qp = oa, ob, w.qp
        for oa, ob, i in kept:  # after the whole run: nothing was overwritten
            where = f"{name} window {i} ({variant}), at the end"
            assert np.array_equal(np.sort(oa.working_set), np.sort(ob.working_set)), where
            assert np.allclose(oa.z, ob.z, rtol=1e-8, atol=1e-9), where
            if ob.y is not None:
                assert np.allclose(oa.y, ob.y, rtol=1e-8, atol=1e-9), where


def test_a_worker_gets_the_structure_with_shared_matrices(rollouts):
    """Isolated workers receive qp.structure, its Pzu/Pzs restored from the sampling data."""
    ro = rollouts("nominal")
    with IsolatedAdapter("fake_backends:structure_probe", "cold", time_limit=5.0) as ad:
        for w in ro.windows[:3]:
            out = ad.solve(w.qp, None, None)
            assert out.reason == f"structure m={w.qp.structure.m} shared=True"


@pytest.mark.parametrize("name", SCENARIOS)
def test_compiled_feasible_point_is_eq_14(rollouts, name):
    """walkqp.solver.feasible: the same U0 and kept rows as hotstart.feasible_point (III-D)."""
    from walkqp.solver import feasible
    from walkqp.solver.hotstart import feasible_point

    ro = rollouts(name)
    rng = np.random.default_rng(2)
    for w in ro.windows[::3]:
        qp = w.qp
        active = np.unique(np.asarray(w.active, dtype=np.intp))
        m = qp.h.shape[0]
        many = np.unique(np.concatenate([active, rng.choice(m, 12, replace=False)]))
        for rows in (active, many, np.zeros(0, dtype=np.intp)):
            x_ref, kept_ref = feasible_point(qp, rows, qp.geometry)
            x, kept = feasible.feasible_point(qp, rows, qp.geometry)
            where = f"{name} window {qp.index}, rows {rows.tolist()}"
            assert np.array_equal(kept, kept_ref), where
            assert np.allclose(x, x_ref, rtol=1e-12, atol=1e-12), where
    assert feasible.feasible_point(qp, np.array([5, 3]), qp.geometry) is None  # not sorted


def test_chunked_time_limited_run_equals_one_call(rollouts):
    """With a time limit the compiled method runs in chunks of iterations, resumed
    between clock reads: the same iterates as one uninterrupted call."""
    ro = rollouts("perturbed")
    a = make_adapter("cold", {"time_limit": 60.0})
    b = make_adapter("cold")
    assert a.time_limit == 60.0 and b.time_limit is None
    long = 0
    for w in ro.windows[::10]:
        oa, ob = a.solve(w.qp, None, None), b.solve(w.qp, None, None)
        assert (oa.status, oa.iterations, oa.active_set_changes) == (
            ob.status,
            ob.iterations,
            ob.active_set_changes,
        )
        assert np.array_equal(oa.working_set, ob.working_set)
        assert np.allclose(oa.x, ob.x, rtol=0, atol=1e-12)
        long += oa.iterations > 8  # more than one chunk (structured._CHUNK)
    assert long > 0
    # an iteration budget stops the compiled method where the Python one stops
    c = make_adapter("cold", {"max_iter": 5, "time_limit": 60.0})
    d = make_adapter("cold", {"max_iter": 5, "compiled": False})
    w = ro.windows[40]
    oc, od = c.solve(w.qp, None, None), d.solve(w.qp, None, None)
    assert oc.status == od.status == "iteration_limit" and oc.iterations == od.iterations == 5
    assert np.array_equal(np.sort(oc.working_set), np.sort(od.working_set))
    assert np.allclose(oc.x, od.x, rtol=0, atol=1e-10)
    assert np.allclose(oc.z, od.z, rtol=1e-8, atol=1e-9)  # least-squares multipliers at x
