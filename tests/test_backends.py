"""Tests of walkqp.backends (adapters, registry) and walkqp.backends.isolation."""

from __future__ import annotations

import os
import time
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.linalg as sla

from walkqp import backends as B
from walkqp.backends import SolveOutcome
from walkqp.backends.isolation import IsolatedAdapter
from walkqp.bench.metrics import evaluate
from walkqp.mpc.qp import WindowLayout, WindowQP

# --------------------------------------------------------------------------
# A small closed-loop walking-like sequence generator
# --------------------------------------------------------------------------


def _reference_solve(P, q, G, h, A=None, b=None) -> np.ndarray:
    import quadprog

    if A is None:
        C, bb, meq = -G.T, -h, 0
    else:
        C, bb, meq = np.hstack([A.T, -G.T]), np.concatenate([b, -h]), A.shape[0]
    return quadprog.solve_qp(np.array(P), -q, np.array(C), np.array(bb), meq)[0]


def make_sequence(
    n_samples: int = 16,
    n_windows: int = 6,
    n_fixed: int = 0,
    T: float = 0.1,
    sampling_id: int = 0,
) -> tuple[list[WindowQP], list[np.ndarray]]:
    """Receding-horizon ZMP-like QPs: fixed P, slowly varying q/h, m varying.

    Triple-integrator CoM per axis, jerk inputs ``x = [Ux; Uy]``, cost
    ``1e-6 |U|^2 + |Z - Zref|^2``, ZMP samples constrained in a support
    polygon that changes every 8 samples (4-edge "feet", 5-edge "double
    support" pentagons), so the row count varies by a few rows from window to
    window.  The loop is closed with a reference (quadprog) solution.  With
    ``n_fixed`` the first jerks of each axis are fixed by equality rows to a
    strictly feasible value.  Returns the windows and the reference x.
    """
    hg = 0.8 / 9.81
    Ad = np.array([[1, T, T * T / 2], [0, 1, T], [0, 0, 1]])
    Bd = np.array([T**3 / 6, T * T / 2, T])
    Cd = np.array([1.0, 0.0, -hg])
    N = n_samples
    Pu = np.zeros((N, N))
    Ps = np.zeros((N, 3))
    powers = [np.eye(3)]
    for _ in range(N):
        powers.append(Ad @ powers[-1])
    for i in range(N):
        Ps[i] = Cd @ powers[i + 1]
        for j in range(i + 1):
            Pu[i, j] = Cd @ powers[i - j] @ Bd
    Q = 1e-6 * np.eye(N) + Pu.T @ Pu
    P = sla.block_diag(Q, Q)
    pre = SimpleNamespace(chol=np.linalg.cholesky(P), Pu=Pu, Ps=Ps)

    def polygon(j: int):
        ph = j // 8
        centre = np.array([0.1 * ph, 0.1 if ph % 2 else -0.1])
        if ph % 3 == 2:
            ang = np.linspace(0, 2 * np.pi, 6)[:-1] + 0.3
            d = np.full(5, 0.06)
        else:
            ang = np.array([0, np.pi / 2, np.pi, 3 * np.pi / 2])
            d = np.array([0.1, 0.05, 0.1, 0.05])
        return centre, np.stack([np.cos(ang), np.sin(ang)], axis=1), d, ph

    state = np.array([[0.0, -0.05], [0.0, 0.0], [0.0, 0.0]])
    windows, refs = [], []
    for w in range(n_windows):
        rows, hs, rs, re, rp, rps, sp = [], [], [], [], [], [], []
        zref = np.zeros((N, 2))
        free = Ps @ state
        for k in range(N):
            c, nrm, d, ph = polygon(w + k + 1)
            zref[k] = [c[0], 1.6 * c[1]]
            sp.append(ph)
            rps.append(len(d))
            for e in range(len(d)):
                rows.append(np.concatenate([nrm[e, 0] * Pu[k], nrm[e, 1] * Pu[k]]))
                hs.append(d[e] + nrm[e] @ c - nrm[e] @ free[k])
                rs.append(k)
                re.append(e)
                rp.append(ph)
        G, h = np.array(rows), np.array(hs)
        q = np.concatenate([Pu.T @ (free[:, 0] - zref[:, 0]), Pu.T @ (free[:, 1] - zref[:, 1])])
        A = b = None
        if n_fixed:
            xt = _reference_solve(P, q, G, h - 1e-4)
            A = np.zeros((2 * n_fixed, 2 * N))
            for a in range(2):
                for i in range(n_fixed):
                    A[a * n_fixed + i, a * N + i] = 1.0
            b = A @ xt
        layout = WindowLayout(
            intervals=np.full(N, T),
            sample_times=w * T + T * np.arange(1, N + 1),
            rows_per_sample=np.array(rps),
            row_sample=np.array(rs),
            row_edge=np.array(re),
            row_polygon=np.array(rp),
            sample_phase=tuple("left" if p % 2 else "right" for p in sp),
            sample_polygon=np.array(sp),
            n_fixed=n_fixed,
        )
        qp = WindowQP(
            P=P, q=q, G=G, h=h, A=A, b=b, layout=layout, index=w, t=w * T,
            state=state.copy(), sampling_id=sampling_id, precomputed=pre, name=f"seq_w{w}",
        )  # fmt: skip
        x = _reference_solve(P, q, G, h, A, b)
        windows.append(qp)
        refs.append(x)
        state = Ad @ state + np.outer(Bd, [x[0], x[N]])
    return windows, refs


@pytest.fixture(scope="module")
def seq():
    return make_sequence(16, 6)


@pytest.fixture(scope="module")
def seq_eq():
    return make_sequence(16, 6, n_fixed=2)


def run_sequence(adapter, windows, repeats: int = 1):
    """Runner loop: solve R times with the same previous, commit the last."""
    adapter.reset()
    prev = prev_qp = None
    outs = []
    for qp in windows:
        reps = [adapter.solve(qp, prev, prev_qp) for _ in range(repeats)]
        adapter.commit(qp, reps[-1])
        outs.append(reps)
        prev, prev_qp = reps[-1], qp
    return outs


#: backends that read the window's OCP description (walkqp.mpc.ocp), which the synthetic
#: windows of make_sequence do not have (their own tests use real windows: test_hpipm.py)
OCP_BACKENDS = {"hpipm"}


def _pairs() -> list[tuple[str, str]]:
    return [(b, v) for b, v in B.available() if b != "walkqp" and b not in OCP_BACKENDS]


PAIRS = _pairs()
WARM_HOT = [(b, v) for b, v in PAIRS if v != "cold"]


# --------------------------------------------------------------------------
# Accuracy of every backend x variant
# --------------------------------------------------------------------------


def test_all_qpsolvers_backends_registered():
    import qpsolvers

    pairs = set(B.available())
    for name in qpsolvers.available_solvers:
        if name in B.QPSOLVERS_BACKENDS:
            assert (name, "cold") in pairs
            assert ((name, "warm") in pairs) == B.WARM_START_EVIDENCE[name][0]
    for name in ("quadprog", "pyqpmad", "osqp", "proxqp", "daqp"):
        if name in qpsolvers.available_solvers:
            assert (name, "hot") in pairs


@pytest.mark.parametrize("fixture", ["seq", "seq_eq"])
@pytest.mark.parametrize("backend,variant", PAIRS)
def test_high_accuracy_against_reference(backend, variant, fixture, request):
    windows, refs = request.getfixturevalue(fixture)
    adapter = B.make_adapter(backend, variant, "high_accuracy", time_limit=10.0)
    outs = run_sequence(adapter, windows)
    for qp, xr, (out,) in zip(windows, refs, outs, strict=True):
        assert out.found, (qp.name, out.status, out.reason)
        assert out.status == "optimal"
        m = evaluate(qp, out, reference_x=xr, settings_profile="high_accuracy")
        assert m.objective_error < 1e-6, (qp.name, m)
        assert m.primal_residual < 1e-6, (qp.name, m)
        assert out.solve_s > 0 and out.wall_s >= out.solve_s
        if not (np.isnan(m.dual_residual)):
            assert m.dual_residual < 1e-3, (qp.name, m)
        if out.z is not None:
            assert out.z.shape == (qp.n_ineq,)
            assert np.all(out.z >= -1e-6)
    if variant != "cold":
        key = (backend, fixture)
        cold = run_sequence(B.make_adapter(backend, "cold", "high_accuracy"), windows)
        for qp, (c,), (o,) in zip(windows, cold, outs, strict=True):
            fc = 0.5 * c.x @ qp.P @ c.x + qp.q @ c.x
            fo = 0.5 * o.x @ qp.P @ o.x + qp.q @ o.x
            assert abs(fo - fc) / max(1.0, abs(fc)) < 1e-6, key
            assert np.max(np.abs(o.x - c.x)) < 1e-3, key


def test_default_profile_all_found(seq):
    windows, refs = seq
    for backend, variant in PAIRS:
        outs = run_sequence(B.make_adapter(backend, variant, "default"), windows)
        for qp, xr, (out,) in zip(windows, refs, outs, strict=True):
            assert out.found, (backend, variant, qp.name, out.reason)
            assert evaluate(qp, out, reference_x=xr).success


# --------------------------------------------------------------------------
# Repeatability and hot-start reuse
# --------------------------------------------------------------------------


@pytest.mark.parametrize("backend,variant", WARM_HOT)
def test_repeatable(backend, variant, seq_eq):
    windows, _ = seq_eq
    adapter = B.make_adapter(backend, variant, "default")
    for reps in run_sequence(adapter, windows, repeats=3):
        first = reps[0]
        for r in reps[1:]:
            assert r.iterations == first.iterations
            assert r.status == first.status
            # OSQP's update() re-equilibrates the data: ~1e-12 round-off only.
            np.testing.assert_allclose(r.x, first.x, rtol=0, atol=1e-9)


def _iterations(backend, variant, windows, profile):
    outs = run_sequence(B.make_adapter(backend, variant, profile), windows)
    return [o[0].iterations for o in outs], [o[0] for o in outs]


@pytest.fixture(scope="module")
def seq40():
    return make_sequence(40, 6)


@pytest.fixture(scope="module")
def seq75():
    return make_sequence(75, 5)


def test_osqp_hot_reuses_state(seq40):
    windows, _ = seq40
    cold, _ = _iterations("osqp", "cold", windows, "default")
    hot, outs = _iterations("osqp", "hot", windows, "default")
    assert sum(hot[1:]) < sum(cold[1:]), (hot, cold)
    assert [o.info["setup"] for o in outs] == [True] + [False] * (len(outs) - 1)


def test_proxqp_hot_reuses_state(seq75):
    windows, _ = seq75
    cold, _ = _iterations("proxqp", "cold", windows, "high_accuracy")
    hot, outs = _iterations("proxqp", "hot", windows, "high_accuracy")
    assert sum(hot[1:]) < 0.5 * sum(cold[1:]), (hot, cold)
    assert [o.info["setup"] for o in outs] == [True] + [False] * (len(outs) - 1)


def test_daqp_hot_reuses_working_set(seq40):
    windows, _ = seq40
    hot, outs = _iterations("daqp", "hot", windows, "default")
    assert all(k < hot[0] / 2 for k in hot[1:]), hot
    assert all(o.info["warm_active"] > 0 for o in outs[1:])


@pytest.mark.parametrize("backend", ["quadprog", "pyqpmad"])
def test_factorized_hot_matches_cold(backend, seq_eq):
    windows, _ = seq_eq
    cold = run_sequence(B.make_adapter(backend, "cold"), windows)
    hot = run_sequence(B.make_adapter(backend, "hot"), windows)
    for (c,), (h,) in zip(cold, hot, strict=True):
        np.testing.assert_allclose(h.x, c.x, rtol=0, atol=1e-9)
        # (quadprog's iteration count with equality rows differs by a couple
        # between the factorized and plain paths; the working set does not)
        np.testing.assert_array_equal(h.working_set, np.flatnonzero(c.z))
    assert [o[0].info["setup"] for o in hot][1:] == [False] * (len(hot) - 1)


def test_quadprog_factorized_argument_is_inverse_upper_factor(seq):
    windows, _ = seq
    qp = windows[0]
    Rinv = B._inverse_upper_factor(qp)
    assert np.allclose(np.tril(Rinv, -1), 0.0)
    R = np.linalg.inv(Rinv)
    np.testing.assert_allclose(R.T @ R, qp.P, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("backend", ["osqp", "proxqp", "daqp"])
def test_capacity_growth_and_sampling_change(backend, seq, seq_eq):
    windows, refs = seq
    windows_eq, refs_eq = seq_eq
    # zero margin: every window with more rows than any before triggers a re-setup
    adapter = B.make_adapter(backend, "hot", "high_accuracy", extra_settings={"row_margin": 0})
    m = [qp.n_ineq for qp in windows]
    outs = run_sequence(adapter, windows)
    expected = [True] + [m[k] > max(m[:k]) for k in range(1, len(m))]
    assert [o[0].info["setup"] for o in outs] == expected
    for qp, xr, (o,) in zip(windows, refs, outs, strict=True):
        assert evaluate(qp, o, reference_x=xr).objective_error < 1e-6
    # equality rows appear (same P, same sampling id): ProxQP has no room for
    # them (separate equality block), OSQP/DAQP only if the rows do not fit
    # (no warm start: the previous window belongs to another sequence)
    cap = outs[-1][0].info["capacity"]
    qe = windows_eq[1]
    o = adapter.solve(qe, None, None)
    assert o.found
    if backend == "proxqp":
        assert o.info["setup"] and o.info["eq_capacity"] >= qe.n_eq
    else:
        assert o.info["setup"] == (qe.n_ineq + qe.n_eq > cap)
    assert evaluate(windows_eq[1], o, reference_x=refs_eq[1]).objective_error < 1e-6
    # a new sampling sequence (other P) forces a fresh setup
    other, other_refs = make_sequence(12, 2, sampling_id=7)
    o = adapter.solve(other[0], None, None)
    assert o.found and o.info["setup"]
    assert evaluate(other[0], o, reference_x=other_refs[0]).objective_error < 1e-6


def test_osqp_hot_sparsity_pattern(seq_eq):
    import dataclasses

    windows, refs = seq_eq
    dense = run_sequence(
        B.make_adapter("osqp", "hot", "high_accuracy", extra_settings={"osqp_pattern": "dense"}),
        windows,
    )
    adapter = B.make_adapter("osqp", "hot", "high_accuracy")
    prefix = run_sequence(adapter, windows)
    assert prefix[0][0].info["pattern_nnz"] < dense[0][0].info["pattern_nnz"]
    for (d,), (p,) in zip(dense, prefix, strict=True):
        np.testing.assert_allclose(p.x, d.x, rtol=0, atol=1e-6)
    assert [o[0].info["setup"] for o in prefix] == [True] + [False] * (len(prefix) - 1)
    # a nonzero outside the stored pattern forces a re-setup on the union
    qp = windows[2]
    G = qp.G.copy()
    G[0, :] += 1e-3
    qp2 = dataclasses.replace(qp, G=G)
    out = adapter.solve(qp2, prefix[1][0], windows[1])
    assert out.found and out.info["setup"] and out.info["setup_reason"] == "pattern"
    x_ref = _reference_solve(qp2.P, qp2.q, qp2.G, qp2.h, qp2.A, qp2.b)
    assert evaluate(qp2, out, reference_x=x_ref).objective_error < 1e-6


# --------------------------------------------------------------------------
# Helpers, settings and registry
# --------------------------------------------------------------------------


def test_shift_primal_and_row_map(seq):
    windows, refs = seq
    qp0, qp1 = windows[0], windows[1]
    N = qp0.layout.n_samples
    x = np.arange(2 * N, dtype=float)
    prev = SolveOutcome.failure("optimal")
    prev.x, prev.found = x, True
    s = B.shift_primal(qp1, prev, qp0)
    np.testing.assert_array_equal(s[: N - 1], x[1:N])
    assert s[N - 1] == x[N - 1]
    np.testing.assert_array_equal(s[N : 2 * N - 1], x[N + 1 :])
    assert s[-1] == x[-1]
    # other n_samples: no shift; failed previous: nothing
    short = make_sequence(12, 1)[0][0]
    assert np.array_equal(B.shift_primal(qp1, prev, short), x)
    prev.found = False
    assert B.shift_primal(qp1, prev, qp0) is None
    rmap = B.row_shift_map(qp0.layout, qp1.layout)
    ok = rmap >= 0
    assert ok.sum() >= qp1.n_ineq - 5  # only the new last sample is unmatched
    l0, l1 = qp0.layout, qp1.layout
    np.testing.assert_array_equal(l0.row_sample[rmap[ok]], l1.row_sample[ok] + 1)
    np.testing.assert_array_equal(l0.row_polygon[rmap[ok]], l1.row_polygon[ok])
    np.testing.assert_array_equal(l0.row_edge[rmap[ok]], l1.row_edge[ok])


def test_solver_settings_mapping():
    s = B.solver_settings("osqp", "high_accuracy", 2.0)
    assert s["eps_abs"] == 1e-9 and s["eps_rel"] == 0.0 and s["time_limit"] == 2.0
    assert B.solver_settings("scs", "default", 3.0) == {"time_limit_secs": 3.0}
    assert B.solver_settings("quadprog", "high_accuracy", 3.0) == {}
    assert B.solver_settings("clarabel", "high_accuracy")["tol_gap_abs"] == 1e-9
    assert B.solver_settings("highs", "high_accuracy")["dual_feasibility_tolerance"] == 1e-9
    assert B.solver_settings("daqp", "mid_accuracy")["primal_tol"] == 1e-6
    assert B.solver_settings("osqp", "default", float("inf")) == {}
    assert B.solver_settings("osqp", "high_accuracy", None, {"eps_abs": 1e-7})["eps_abs"] == 1e-7
    assert B.has_native_time_limit("highs") and not B.has_native_time_limit("quadprog")
    with pytest.raises(ValueError, match="high_accuracy"):
        B.solver_settings("osqp", "ultra")


def test_unknown_names_list_valid_ones():
    with pytest.raises(KeyError) as exc:
        B.make_adapter("nosuchsolver", "cold")
    assert "osqp" in str(exc.value) and "quadprog" in str(exc.value)
    with pytest.raises(ValueError) as exc2:
        B.make_adapter("osqp", "tepid")
    assert "cold" in str(exc2.value) and "hot" in str(exc2.value)
    with pytest.raises(ValueError) as exc3:
        B.make_adapter("osqp", "cold", "ultra")
    assert "high_accuracy" in str(exc3.value)
    with pytest.raises(ValueError):
        B.make_adapter("qpalm", "warm")  # the wrapper drops initvals: not registered
    with pytest.raises(ValueError, match="module:function"):
        B.resolve_callable("no_colon_here")


def test_register_and_skipped_backends():
    B.register("fake_missing", "cold", make_fake, requires=lambda: "package 'fake' not installed")
    B.register("fake_lazy", "ok", f"{__name__}:make_fake")
    try:
        ok, skipped = B.list_backends()
        assert ("fake_missing", "cold", "package 'fake' not installed") in skipped
        assert ("fake_missing (cold)", "package 'fake' not installed") in B.skipped()
        assert ("fake_lazy", "ok") in ok
        with pytest.raises(B.BackendUnavailableError, match="not installed"):
            B.make_adapter("fake_missing", "cold")
        ad = B.make_adapter("fake_lazy", "ok", "high_accuracy", 1.5, {"foo": 1})
        assert ad.settings == {"foo": 1, "settings_profile": "high_accuracy", "time_limit": 1.5}
    finally:
        B._REGISTRY.pop(("fake_missing", "cold"), None)
        B._REGISTRY.pop(("fake_lazy", "ok"), None)


def test_user_callable_and_error_handling(seq):
    windows, _ = seq
    ad = B.make_adapter(f"{__name__}:make_fake", "ok")
    assert (ad.backend, ad.variant, ad.settings_profile) == ("fake", "ok", "default")
    # BaseAdapter turns exceptions into "error" outcomes, NaN into "nan"
    raising = B.make_adapter(f"{__name__}:make_base_fake", "raise")
    out = raising.solve(windows[2], None, None)
    assert (out.status, out.found) == ("error", False) and "boom" in out.reason
    nan = B.make_adapter(f"{__name__}:make_base_fake", "nan")
    out = nan.solve(windows[2], None, None)
    assert (out.status, out.found) == (B.STATUS_NAN, False)


# --------------------------------------------------------------------------
# Fake backends and isolation
# --------------------------------------------------------------------------


class FakeAdapter:
    """Misbehaves on window 2 according to its variant; contract-breaking."""

    def __init__(self, variant: str, settings: dict) -> None:
        self.backend, self.variant = "fake", variant
        self.settings_profile = settings["settings_profile"]
        self.settings = settings
        self.calls = 0

    def reset(self) -> None:
        self.calls = 0

    def commit(self, qp, outcome) -> None:
        pass

    def solve(self, qp, previous, previous_qp) -> SolveOutcome:
        self.calls += 1
        x = np.zeros(qp.n_vars)
        if qp.index == 2:
            if self.variant == "raise":
                raise RuntimeError("boom")
            if self.variant == "nan":
                x = np.full(qp.n_vars, np.nan)
            if self.variant == "hang":
                time.sleep(30)
            if self.variant == "crash":
                import resource
                import signal

                resource.setrlimit(resource.RLIMIT_CORE, (0, 0))  # no core file
                os.kill(os.getpid(), signal.SIGSEGV)
        out = SolveOutcome.failure("optimal", solve_s=1e-6, wall_s=1e-6)
        out.x, out.found, out.iterations = x, True, self.calls
        return out


def make_fake(variant: str, settings: dict) -> FakeAdapter:
    return FakeAdapter(variant, settings)


class BaseFake(B.BaseAdapter):
    def _solve(self, qp, previous, previous_qp):
        return FakeAdapter(self.variant, {"settings_profile": "default"}).solve(
            qp, previous, previous_qp
        )


def make_base_fake(variant: str, settings: dict) -> BaseFake:
    return BaseFake("basefake", variant, settings)


@pytest.mark.parametrize(
    "variant,status",
    [("raise", "error"), ("nan", B.STATUS_NAN), ("hang", "timeout"), ("crash", "crash")],
)
def test_isolated_failures(variant, status, seq):
    windows, _ = seq
    time_limit, margin, repeats = 0.3, 0.7, 2
    with IsolatedAdapter(
        f"{__name__}:make_fake", variant, time_limit=time_limit, margin_s=margin
    ) as ad:
        pid0 = ad.pid
        prev = prev_qp = None
        for qp in windows[:4]:
            t0 = time.monotonic()
            outs = ad.solve_many(qp, prev, prev_qp, repeats)
            elapsed = time.monotonic() - t0
            # a failed solve is not repeated (the repeat budget); a timeout or crash
            # fills the missing repeats with failed outcomes
            failed_in_worker = qp.index == 2 and status not in ("timeout", "crash")
            assert len(outs) == (1 if failed_in_worker else repeats)
            assert elapsed < time_limit * repeats + margin + 1.5
            if qp.index == 2:
                assert all(o.status == status and not o.found for o in outs), outs
                assert all(o.x is None or not np.all(np.isfinite(o.x)) for o in outs)
            else:
                assert all(o.found and o.status == "optimal" for o in outs), outs
            if qp.index == 3 and status in ("timeout", "crash"):
                assert outs[0].info["worker_restarted"]
                assert ad.pid != pid0 and ad.restarts == 1
            ad.commit(qp, outs[-1])
            prev, prev_qp = outs[-1], qp
        pid = ad.pid
    assert ad.pid is None
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)  # stopped and reaped: no zombie


def test_isolated_hot_adapter_matches_in_process(seq):
    windows, _ = seq
    local = run_sequence(B.make_adapter("daqp", "hot"), windows)
    with IsolatedAdapter("daqp", "hot", time_limit=5.0) as ad:
        prev = prev_qp = None
        for qp, (lo,) in zip(windows, local, strict=True):
            outs = ad.solve_many(qp, prev, prev_qp, 2)
            assert [o.iterations for o in outs] == [lo.iterations] * 2
            np.testing.assert_allclose(outs[0].x, lo.x, atol=1e-12)
            ad.commit(qp, outs[-1])
            prev, prev_qp = outs[-1], qp
        assert ad.restarts == 0
        ad.reset()
        out = ad.solve(windows[1], None, None)
        assert out.info["setup"]


@pytest.mark.parametrize(
    "variant,status",
    [("raise", "error"), ("nan", B.STATUS_NAN), ("hang", "timeout"), ("crash", "crash")],
)
def test_isolated_chain_failures(variant, status, seq):
    """A run of windows in one message: window 2 fails, the windows before it keep their
    outcomes; after a timeout or crash the run stops there (the worker is dropped) and the
    caller's next run starts a fresh worker, whose first outcome says the state was lost."""
    windows, _ = seq
    time_limit, margin, repeats = 0.3, 0.7, 2
    with IsolatedAdapter(
        f"{__name__}:make_fake", variant, time_limit=time_limit, margin_s=margin
    ) as ad:
        pid0 = ad.pid
        t0 = time.monotonic()
        got = list(ad.solve_chain(windows[:5], None, None, repeats))
        assert time.monotonic() - t0 < 5 * (time_limit * repeats) + margin + 1.5
        fatal = status in ("timeout", "crash")
        assert len(got) == (3 if fatal else 5)
        for i, outs in enumerate(got):
            if i == 2:
                assert all(o.status == status and not o.found for o in outs), outs
                assert len(outs) == (repeats if fatal else 1)
            else:
                assert len(outs) == repeats and all(o.found for o in outs), outs
        if fatal:
            rest = list(ad.solve_chain(windows[3:5], None, None, repeats))
            assert len(rest) == 2 and all(o.found for outs in rest for o in outs)
            assert rest[0][0].info["worker_restarted"] and ad.pid != pid0
        else:
            assert ad.pid == pid0 and ad.restarts == 0


def test_isolated_chain_matches_window_by_window(seq):
    """solve_chain gives what solve_many + commit give window by window (a hot adapter whose
    iterations depend on the committed previous window), and leaves the worker usable."""
    windows, _ = seq
    with IsolatedAdapter("daqp", "hot", time_limit=5.0) as ad:
        one = []
        prev = prev_qp = None
        for qp in windows:
            outs = ad.solve_many(qp, prev, prev_qp, 2)
            ad.commit(qp, outs[-1])
            one.append(outs)
            prev, prev_qp = outs[-1], qp
        ad.reset()
        chained = list(ad.solve_chain(windows, None, None, 2))
        assert len(chained) == len(one)
        for a, b in zip(one, chained, strict=True):
            assert [o.iterations for o in a] == [o.iterations for o in b]
            np.testing.assert_allclose(a[-1].x, b[-1].x, atol=1e-12)
        # a chain stopped early drops its worker: the next call is served by a fresh one
        gen = ad.solve_chain(windows, None, None, 1)
        next(gen)
        gen.close()
        out = ad.solve(windows[1], None, None)
        assert out.found and out.info.get("worker_restarted")


def test_isolated_unknown_names():
    with pytest.raises(KeyError, match="osqp"):
        IsolatedAdapter("nosuchsolver", "cold")
    with pytest.raises(ValueError, match="cold"):
        IsolatedAdapter("osqp", "tepid")
