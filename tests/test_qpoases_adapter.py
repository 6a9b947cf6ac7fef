"""qpOASES adapters (walkqp.backends.qpoases) on real walking sequences.

Skipped when the qpOASES binding (native/qpoases_shim) is not installed.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("walkqp_qpoases")

from walkqp.backends.qpoases import make_adapter  # noqa: E402
from walkqp.mpc.closedloop import rollout  # noqa: E402
from walkqp.mpc.scenario import load_scenario  # noqa: E402


def _rollout(name: str, windows: int):
    return rollout(load_scenario(name).replace_run(windows=windows))


@pytest.fixture(scope="module")
def nominal():
    return _rollout("nominal", 20)


def run_sequence(adapter, ro, repeats: int = 1):
    """Feed the windows in order as the runner does; returns the outcomes."""
    adapter.reset()
    prev = prev_qp = None
    outs = []
    for w in ro.windows:
        reps = [adapter.solve(w.qp, prev, prev_qp) for _ in range(repeats)]
        out = reps[-1]
        adapter.commit(w.qp, out)
        outs.append(reps)
        prev, prev_qp = (out, w.qp) if out.found else (None, None)
    return outs


@pytest.fixture(scope="module")
def nominal_outcomes(nominal):
    hot = run_sequence(make_adapter("hot"), nominal, repeats=2)
    cold = run_sequence(make_adapter("cold"), nominal)
    return hot, cold


def kkt_residual(qp, out) -> float:
    r = qp.P @ out.x + qp.q + qp.G.T @ out.z
    if qp.n_eq:
        r = r + qp.A.T @ out.y
    return float(np.max(np.abs(r)))


def test_hot_matches_reference_every_window(nominal, nominal_outcomes):
    hot, _cold = nominal_outcomes
    assert len(hot) == len(nominal.windows) == 20
    for w, reps in zip(nominal.windows, hot, strict=True):
        out = reps[-1]
        assert out.found and out.status == "optimal", (w.qp.index, out.reason)
        np.testing.assert_allclose(out.x, w.x, rtol=0, atol=1e-6)
    # only the first window is an init; every later one a matrix hot start
    assert hot[0][-1].info["setup"] is True
    assert all(reps[-1].info["setup"] is False for reps in hot[1:])


def test_hot_needs_far_fewer_working_set_recalculations_than_cold(nominal, nominal_outcomes):
    hot, cold = nominal_outcomes
    total_hot = sum(reps[-1].iterations for reps in hot)
    total_cold = sum(reps[-1].iterations for reps in cold)
    assert total_hot < total_cold / 5, (total_hot, total_cold)
    for w, reps in zip(nominal.windows, cold, strict=True):
        np.testing.assert_allclose(reps[-1].x, w.x, rtol=0, atol=1e-6)


def test_solve_is_repeatable(nominal_outcomes):
    hot, _cold = nominal_outcomes
    for first, second in hot:
        np.testing.assert_array_equal(first.x, second.x)
        np.testing.assert_array_equal(first.z, second.z)
        np.testing.assert_array_equal(first.working_set, second.working_set)
        assert first.iterations == second.iterations
        assert first.active_set_changes == second.active_set_changes


def test_outcome_conventions(nominal, nominal_outcomes):
    hot, cold = nominal_outcomes
    for outs in (hot, cold):
        for w, reps in zip(nominal.windows, outs, strict=True):
            qp, out = w.qp, reps[-1]
            assert out.z.shape == (qp.n_ineq,) and out.y is None
            assert out.z.min() >= -1e-12  # qpsolvers sign: z >= 0 for G x <= h
            assert kkt_residual(qp, out) < 1e-8
            np.testing.assert_array_equal(out.working_set, np.sort(w.active))
            assert out.n_active == out.working_set.size
            # multipliers vanish off the working set, rows are tight on it
            off = np.setdiff1d(np.arange(qp.n_ineq), out.working_set)
            assert np.all(out.z[off] == 0.0)
            np.testing.assert_allclose(
                (qp.G @ out.x)[out.working_set], qp.h[out.working_set], atol=1e-9
            )
            assert out.active_set_changes is not None and out.active_set_changes >= 0
            assert out.solve_s > 0 and out.build_s >= 0


@pytest.mark.parametrize("name", ["fast", "variable"])
def test_hot_with_equalities_and_changing_hessian(name):
    # fast: 0/2/4/6 equality rows and rows leaving inside one interval;
    # variable: a new sampling sequence (new H) every window
    ro = _rollout(name, 12)
    outs = run_sequence(make_adapter("hot"), ro)
    for w, reps in zip(ro.windows, outs, strict=True):
        out = reps[-1]
        assert out.found, (name, w.qp.index, out.reason)
        np.testing.assert_allclose(out.x, w.x, rtol=0, atol=1e-6)
        assert kkt_residual(w.qp, out) < 1e-8
        if w.qp.n_eq:
            assert out.y.shape == (w.qp.n_eq,)
            np.testing.assert_allclose(w.qp.A @ out.x, w.qp.b, atol=1e-9)
        assert not out.info.get("fallback")
    assert all(not reps[-1].info["setup"] for reps in outs[1:])
    if name == "variable":
        assert all(reps[-1].info["new_hessian"] for reps in outs[1:])
    else:
        assert any(w.qp.n_eq for w in ro.windows)


def test_failed_commit_restarts_with_init_and_limits(nominal):
    w0, w1, w2 = nominal.windows[:3]
    ad = make_adapter("hot", max_iter=1)
    out = ad.solve(w0.qp, None, None)
    assert out.status == "iteration_limit" and not out.found and out.iterations == 1
    ad.commit(w0.qp, out)
    ad = make_adapter("hot", settings={"settings_profile": "default"})
    assert ad.settings_profile == "default"
    o0 = ad.solve(w0.qp, None, None)
    ad.commit(w0.qp, o0)
    o1 = ad.solve(w1.qp, o0, w0.qp)
    assert o1.info["setup"] is False
    failed = type(o1).failure("failed", "pretend")
    ad.commit(w1.qp, failed)
    o2 = ad.solve(w2.qp, None, None)
    assert o2.info["setup"] is True and o2.info["init_reason"] == "first window"
    np.testing.assert_allclose(o2.x, w2.x, rtol=0, atol=1e-6)
    with pytest.raises(ValueError):
        make_adapter("warm")
    with pytest.raises(ValueError):
        make_adapter("hot", notAqpOASESOption=1)
