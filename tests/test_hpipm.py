"""HPIPM on the window's stages: agreement with the reference, statuses, warm start, budgets."""

from __future__ import annotations

import numpy as np
import pytest

from walkqp import backends as B
from walkqp.backends import hpipm_c
from walkqp.backends.budget import Budget, budget_ignored, honours
from walkqp.bench.metrics import evaluate
from walkqp.bench.plan import Combination, for_scenario
from walkqp.mpc.scenario import builtin_scenarios, load_scenario

AVAILABLE = ("hpipm", "cold") in B.available()
needs_hpipm = pytest.mark.skipif(not AVAILABLE, reason="libhpipm.so (casadi wheel) not loadable")

#: a chain of consecutive windows per scenario: starts the warm variant from a previous one
FIRST, COUNT = 120, 8
#: and single windows spread over each scenario's run (cold)
SPREAD = (0, 45, 90, 135, 180, 225, 270, 299)


def hp(variant: str, profile: str = "high_accuracy", **extra):
    """An HPIPM adapter, on its natural (sparse) form unless ``formulation`` says otherwise."""
    return B.make_adapter("hpipm", variant, profile,
                          extra_settings={"formulation": "sparse", **extra})  # fmt: skip


def objective(qp, x) -> float:
    return float(0.5 * x @ qp.P @ x + qp.q @ x)


def assert_matches(w, out, tag) -> None:
    """The project's high_accuracy target: ZMP violation <= 1e-6 m, relative objective <= 1e-6."""
    qp = w.qp
    assert out.found and out.status == "optimal", (tag, qp.index, out.status, out.reason)
    fr = objective(qp, w.x)
    assert abs(objective(qp, out.x) - fr) <= 1e-6 * max(1.0, abs(fr)), (tag, qp.index)
    assert np.max(qp.G @ out.x - qp.h) <= 1e-6, (tag, qp.index)
    np.testing.assert_allclose(out.x, w.x, rtol=0, atol=1e-6, err_msg=str((tag, qp.index)))
    if qp.n_eq:
        np.testing.assert_allclose(qp.A @ out.x, qp.b, rtol=0, atol=1e-12)
        # y from stationarity of (12): P x + q + G'z + A'y = 0
        r = qp.P @ out.x + qp.q + qp.G.T @ out.z + qp.A.T @ out.y
        assert np.max(np.abs(r)) < 1e-6, (tag, qp.index)
    assert out.z.shape == (qp.n_ineq,) and np.all(out.z >= -1e-9)
    # and the benchmark's own rule: primal, dual residuals and duality gap under 1e-9
    m = evaluate(qp, out, reference_x=w.x, settings_profile="high_accuracy")
    assert m.success and m.success_rule == "kkt", (tag, qp.index, m)
    assert out.iterations and out.iterations > 0
    assert 0 < out.solve_s <= out.wall_s and out.build_s > 0


def chain(adapter, windows, repeats: int = 2):
    adapter.reset()
    prev = prev_qp = None
    outs = []
    for w in windows:
        reps = [adapter.solve(w.qp, prev, prev_qp) for _ in range(repeats)]
        adapter.commit(w.qp, reps[-1])
        outs.append(reps)
        prev, prev_qp = (reps[-1], w.qp) if reps[-1].found else (None, None)
    return outs


#: the built-in scenarios on a predefined plan: a free-footstep window has no stage form
FIXED_PLAN = [s for s in builtin_scenarios() if load_scenario(s).mpc.footsteps == "fixed"]


def test_free_step_scenarios_leave_out_every_stage_form_with_a_note():
    sc = load_scenario("free-steps")
    combos = [
        Combination("hpipm", "cold", "high_accuracy", formulation="sparse"),
        Combination("piqp", "cold", "high_accuracy", formulation="partial:5"),
        Combination("quadprog", "hot", "high_accuracy"),
        Combination("walkqp", "guess", "high_accuracy"),
    ]
    keep, notes = for_scenario(combos, sc)
    assert [c.backend for c in keep] == ["quadprog", "walkqp"]
    assert len(notes) == 2 and all("condensed form only" in n for n in notes)
    # a predefined plan keeps them all
    assert for_scenario(combos, load_scenario("nominal")) == (combos, [])


@needs_hpipm
def test_a_free_step_window_is_a_failed_outcome_that_says_why(rollouts):
    w = rollouts("free-steps").windows[10]
    out = hp("cold").solve(w.qp, None, None)
    assert not out.found and out.reason


@needs_hpipm
@pytest.mark.parametrize("scenario", FIXED_PLAN)
def test_agrees_with_the_reference_on_every_builtin_scenario(scenario, rollouts):
    ro = rollouts(scenario)
    cold = hp("cold")
    spread = [ro.windows[i] for i in SPREAD if i < len(ro.windows)]
    for w in spread:
        assert_matches(w, cold.solve(w.qp, None, None), "cold")
    windows = ro.windows[FIRST : FIRST + COUNT]
    warm = hp("warm")
    outs = chain(warm, windows, repeats=3)
    for w, reps in zip(windows, outs, strict=True):
        assert_matches(w, reps[-1], "warm")
        # repeatable: every repeat starts from the same previous window
        for r in reps[:-1]:
            assert r.iterations == reps[-1].iterations
            np.testing.assert_array_equal(r.x, reps[-1].x)
    assert all(reps[-1].info["warm_start"] for reps in outs[1:])
    assert not outs[0][-1].info["warm_start"]


@needs_hpipm
def test_variable_and_fast_sampling_shapes(rollouts):
    """Variable sampling: time-varying A_k, B_k; fast: the fixed jerks come back as given."""
    wv = rollouts("variable").windows[10]
    assert np.ptp(wv.qp.layout.intervals) > 0
    wf = rollouts("fast").windows[10]
    nf = wf.qp.layout.n_fixed
    assert nf > 0
    ad = hp("cold")
    out = ad.solve(wf.qp, None, None)
    N = wf.qp.layout.n_samples
    np.testing.assert_array_equal(out.x[:nf], wf.qp.b[:nf])
    np.testing.assert_array_equal(out.x[N : N + nf], wf.qp.b[nf : 2 * nf])
    assert out.y.shape == (wf.qp.n_eq,)
    assert_matches(wv, ad.solve(wv.qp, None, None), "variable")


@needs_hpipm
def test_warm_start_is_used(rollouts):
    """The warm start changes HPIPM's iterations on some window (its start is not ignored)."""
    windows = rollouts("nominal").windows[FIRST : FIRST + COUNT]
    cold = chain(hp("cold"), windows, repeats=1)
    warm = chain(hp("warm"), windows, repeats=1)
    assert [c[0].iterations for c in cold] != [w[0].iterations for w in warm]


@needs_hpipm
@pytest.mark.parametrize("k", [1, 2, 3])
def test_iteration_budget_is_honoured(k, rollouts):
    assert honours("hpipm") == {"iterations"}
    windows = rollouts("perturbed").windows[130:136]
    for variant in ("cold", "warm"):
        ad = hp(variant, budget=Budget("iterations", k))
        for reps in chain(ad, windows, repeats=1):
            out = reps[0]
            assert out.iterations is not None and out.iterations <= k
            assert not budget_ignored(Budget("iterations", k), out.iterations, out.solve_s)
            # a stopped IPM is an iteration limit with its last iterate, not an optimum
            assert out.status == "iteration_limit" and not out.found
            assert out.x is not None and out.x.shape == (windows[0].qp.n_vars,)


@needs_hpipm
def test_status_mapping():
    from walkqp.backends.hpipm import _STATUS

    assert {hpipm_c.STATUS[i] for i in range(5)} == set(_STATUS)
    assert _STATUS["success"] == "optimal" and _STATUS["max_iter"] == "iteration_limit"
    assert _STATUS["incons_eq"] == "infeasible" and _STATUS["nan_sol"] == "non_finite"


@needs_hpipm
def test_a_violated_row_on_a_fixed_state_is_infeasible(rollouts):
    """Rows on x_1..x_{n_fixed} are constant (their jerks are fixed): checked, not passed.

    The window builder leaves no row there; one moved to sample 0 with its edge
    1 m inside the ZMP of x_1 makes the window infeasible, and back where it
    was it changes nothing.
    """
    import dataclasses

    w = rollouts("fast").windows[10]
    st = w.qp.structure
    assert w.qp.layout.n_fixed > 0 and np.min(st.row_sample) >= w.qp.layout.n_fixed
    ad = hp("cold")
    rs = np.array(st.row_sample)
    rs[0] = 0
    for shift, status in ((-1.0, "infeasible"), (1.0, "optimal")):
        offsets = np.array(st.offsets, dtype=float)
        z1 = ad.solve(w.qp, None, None)  # x_1 is fixed: any solve gives its ZMP
        N, pred = w.qp.layout.n_samples, w.qp.precomputed.pred
        zx = pred.Pzs[0] @ st.state[:, 0] + pred.Pzu[0] @ z1.x[:N]
        zy = pred.Pzs[0] @ st.state[:, 1] + pred.Pzu[0] @ z1.x[N:]
        offsets[0] = st.normals[0, 0] * zx + st.normals[0, 1] * zy + shift
        qp = dataclasses.replace(
            w.qp, structure=dataclasses.replace(st, offsets=offsets, row_sample=rs)
        )
        out = ad.solve(qp, None, None)
        assert out.status == status, (shift, out.status, out.reason)
        if status == "infeasible":
            assert not out.found and out.info["fixed_row_violation"] > 0.5


@needs_hpipm
def test_bad_settings_and_formulations_are_refused():
    with pytest.raises(ValueError, match="unknown HPIPM setting"):
        hp("cold", tol_everything=1e-9)
    with pytest.raises(ValueError, match="unknown formulation 'dense'"):
        hp("cold", formulation="dense")
    with pytest.raises(ValueError, match="unknown HPIPM mode"):
        hp("cold", mode="fastest")
    with pytest.raises(ValueError, match="valid variants: cold, warm"):
        B.make_adapter("hpipm", "hot")


def test_missing_or_broken_library_is_a_skipped_backend(monkeypatch, tmp_path):
    monkeypatch.setenv(hpipm_c.LIBDIR_ENV, str(tmp_path))
    assert "no libhpipm.so" in hpipm_c.hpipm_unavailable()
    notes = dict(B.skipped())
    assert "no libhpipm.so" in notes["hpipm (cold)"]
    assert ("hpipm", "cold") not in B.available()
    with pytest.raises(B.BackendUnavailableError, match="no libhpipm.so"):
        B.make_adapter("hpipm", "cold")
    (tmp_path / "libhpipm.so").write_bytes(b"not an ELF file")
    (tmp_path / "libblasfeo.so").write_bytes(b"not an ELF file")
    assert "does not load" in hpipm_c.hpipm_unavailable()


@needs_hpipm
@pytest.mark.parametrize("form", ["partial:5", "partial:15", "partial:25"])
@pytest.mark.parametrize("scenario", ["nominal", "variable", "fast"])
def test_partial_condensing_agrees_with_the_reference(form, scenario, rollouts):
    """HPIPM's own partial condensing (d_part_cond_qp) into blocks of about K stages."""
    windows = rollouts(scenario).windows[FIRST : FIRST + 4]
    ad = hp("warm", formulation=form)
    outs = chain(ad, windows, repeats=2)
    K = int(form.split(":")[1])
    for w, reps in zip(windows, outs, strict=True):
        out = reps[-1]
        assert_matches(w, out, form)
        M = w.qp.layout.n_samples - w.qp.layout.n_fixed
        assert out.info["blocks"] == -(-M // K) and out.info["formulation"] == form
        np.testing.assert_array_equal(reps[0].x, out.x)
    assert outs[-1][-1].info["warm_start"]


def test_formulation_names():
    from walkqp.backends.formulations import mode, why_not
    from walkqp.backends.hpipm import blocks_of

    assert blocks_of("sparse", 75) is None and blocks_of("partial:15", 75) == 5
    assert blocks_of("partial:16", 75) == 5 and blocks_of("condensed", 75) == 1
    for bad in ("partial:0", "partial:", "partial:x", "dense"):
        with pytest.raises(ValueError, match="formulation"):
            blocks_of(bad, 75)
    # the runner hands HPIPM the condensed window and the name: it assembles its own stages
    for v in ("cold", "warm"):
        assert mode("hpipm", v) == "own"
        assert all(why_not("hpipm", v, f) is None for f in ("sparse", "partial:5", "condensed"))


@needs_hpipm
@pytest.mark.parametrize("scenario", ["nominal", "fast"])
def test_condensed_is_one_block(scenario, rollouts):
    """Without a formulation (as every backend) HPIPM solves (12): the window as one block."""
    w = rollouts(scenario).windows[FIRST]
    ad = B.make_adapter("hpipm", "cold", "high_accuracy")
    out = ad.solve(w.qp, None, None)
    assert out.info["formulation"] == "condensed" and out.info["blocks"] == 1
    assert_matches(w, out, "condensed")
