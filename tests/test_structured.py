"""The structured on-line path (G = E Pzu through qp.structure) against the dense G.

Both must give the same iterates, working sets and statuses on every window of
every built-in scenario, for every variant of the home-grown backend, in the
hot chain the benchmark runs.
"""

from __future__ import annotations

import numpy as np
import pytest

from walkqp.backends.walkqp import make_adapter
from walkqp.mpc.lazy import is_built
from walkqp.solver import solve_active_set, solve_working_set
from walkqp.solver.sampled import SampledRows

SCENARIOS = ["nominal", "perturbed", "variable", "variable-perturbed", "fast"]


def test_sampled_rows_is_the_dense_g(rollouts):
    rng = np.random.default_rng(0)
    for name in ("nominal", "fast", "variable"):
        for w in rollouts(name).windows[::37]:
            st = w.qp.structure
            S = SampledRows(st.Pzu, st.row_sample, st.normals)
            G = w.qp.G
            assert S.shape == G.shape and len(S) == G.shape[0]
            x = rng.standard_normal(G.shape[1])
            assert np.allclose(S.dot(x), G.dot(x), rtol=0, atol=1e-12)
            assert np.allclose(S @ x, G @ x, rtol=0, atol=1e-12)
            rows = rng.choice(G.shape[0], 7, replace=False)
            assert np.array_equal(S[rows], G[rows])
            assert np.array_equal(S[list(rows)], G[list(rows)])
            assert np.array_equal(S[int(rows[0])], G[rows[0]])
            assert np.array_equal(S[-1], G[-1])
            mask = np.zeros(G.shape[0], bool)
            mask[rows] = True
            assert np.array_equal(S[mask], G[mask])
            out = np.empty((7, G.shape[1]))
            S.take(rows, axis=0, out=out)
            assert np.array_equal(out, G[rows])
            assert np.array_equal(np.asarray(S), G)


@pytest.mark.parametrize("name", SCENARIOS)
@pytest.mark.parametrize("variant", ["guess", "cold", "oracle"])
def test_structured_and_dense_paths_agree_on_every_window(rollouts, name, variant):
    ro = rollouts(name)
    dense = make_adapter(variant, {"structured": False})
    struct = make_adapter(variant, {"structured": True})
    prev = {"d": None, "s": None}
    prev_qp = None
    for w in ro.windows:
        qp = w.qp
        od = dense.solve(qp, prev["d"], prev_qp)
        os_ = struct.solve(qp, prev["s"], prev_qp)
        where = f"{name} window {qp.index} ({variant})"
        assert od.status == os_.status, where
        assert od.iterations == os_.iterations, where
        assert od.active_set_changes == os_.active_set_changes, where
        assert np.array_equal(np.sort(od.working_set), np.sort(os_.working_set)), where
        assert np.allclose(od.x, os_.x, rtol=0, atol=1e-10), where
        prev = {"d": od, "s": os_}
        prev_qp = qp


def test_the_structured_guess_never_reads_the_dense_g(rollouts):
    """A window built with lazy G: the structured solve leaves G unbuilt."""
    ro = rollouts("nominal")
    ad = make_adapter("guess", {"structured": True})
    prev = prev_qp = None
    for w in ro.windows[100:130]:
        lazy = ro.builder.rebuild(w.qp, lazy_G=True)
        out = ad.solve(lazy, prev, prev_qp)
        assert out.found
        assert not is_built(lazy, "G"), f"window {w.qp.index}: the solve read the dense G"
        assert np.allclose(out.x, w.x, atol=1e-7)
        prev, prev_qp = out, lazy


def test_solver_entry_points_take_sampled_rows(rollouts):
    w = rollouts("perturbed").windows[132]
    qp, st = w.qp, w.qp.structure
    S = SampledRows(st.Pzu, st.row_sample, st.normals)
    ws = np.flatnonzero(qp.h - qp.G @ w.x < 1e-7)
    a = solve_working_set(qp.q, qp.G, qp.h, working_set=ws, hess_inv=qp.precomputed.Hinv)
    b = solve_working_set(qp.q, S, qp.h, working_set=ws, hess_inv=qp.precomputed.Hinv)
    assert a is not None and b is not None and np.allclose(a.x, b.x, atol=1e-12)
    from walkqp.solver.hotstart import feasible_point

    x0, kept = feasible_point(qp, np.zeros(0, dtype=int), qp.geometry)
    r1 = solve_active_set(qp.P, qp.q, qp.G, qp.h, x0=x0, working_set=kept, chol=qp.chol)
    r2 = solve_active_set(qp.P, qp.q, S, qp.h, x0=x0, working_set=kept, chol=qp.chol)
    assert r1.status == r2.status == "optimal"
    assert (r1.iterations, r1.added, r1.removed) == (r2.iterations, r2.added, r2.removed)
    assert np.allclose(r1.x, r2.x, atol=1e-10)
