"""Automatic footstep placement (walkqp.mpc.freesteps): assembly, closed loop, hot start."""

from __future__ import annotations

import numpy as np
import pytest

from walkqp.backends.walkqp import make_adapter
from walkqp.mpc.closedloop import StepResult, make_builder, quadprog_solver, rollout
from walkqp.mpc.footplan import Foot, rotation
from walkqp.mpc.freesteps import (
    ROW_STEP,
    ROW_ZMP,
    FreeStepBuilder,
    step_violation,
    zmp_violation,
)
from walkqp.mpc.model import step, zmp
from walkqp.mpc.scenario import ScenarioError, load_scenario, parse_scenario
from walkqp.solver.hotstart import free_feasible_point, guess_free_steps

H, GRAV = 0.814, 9.81


@pytest.fixture(scope="module")
def sc():
    return load_scenario("free-steps")


@pytest.fixture(scope="module")
def builder(sc) -> FreeStepBuilder:
    b = make_builder(sc)
    assert isinstance(b, FreeStepBuilder)
    return b


def _window(builder: FreeStepBuilder, t: float, seed: int = 0):
    """A window in single support with a placed stance foot off the origin and 2 free steps."""
    rng = np.random.default_rng(seed)
    plan = builder.plan
    placed = plan.initial_feet()
    # foot 2 (the first landing, at 1.5 s) placed with a yaw, as a touchdown would
    placed[2] = Foot(2, plan.side[2], 0.17, 0.11, 0.1)
    state = np.zeros((3, 2))
    state[0] = [0.1, 0.02]
    state[1:] = rng.normal(scale=0.1, size=(2, 2))
    return builder.build(t, state, placed, name="w")


def _simulate(qp, x):
    """ZMP z_1..z_N and CoM velocities by integrating eq. (3) with the jerks of x."""
    N = qp.layout.n_samples
    s = np.array(qp.state, dtype=float)
    Z, V = [], []
    for k, T in enumerate(qp.layout.intervals):
        s = step(s, np.array([x[k], x[N + k]]), float(T))
        Z.append(zmp(s, H, GRAV))
        V.append(s[1].copy())
    return np.array(Z), np.array(V)


def _feet(qp, x):
    lay = qp.layout
    N, m = lay.n_samples, lay.n_steps
    pos = {int(r[0]): np.array(r[1:3]) for r in lay.placed}
    for j, f in enumerate(lay.step_foot):
        pos[f] = np.array([x[2 * N + j], x[2 * N + m + j]])
    return pos


def test_window_layout_and_variables(builder):
    qp = _window(builder, 1.62)
    lay = qp.layout
    N = lay.n_samples
    assert lay.step_foot == (3, 4)  # the swing foot landing at 2.3 s and the next at 3.1 s
    assert qp.n_vars == 2 * N + 2 * lay.n_steps == qp.P.shape[0]
    assert qp.structure is None and qp.precomputed.n_steps == 2
    zmp_rows = np.flatnonzero(lay.row_kind == ROW_ZMP)
    assert np.array_equal(zmp_rows, np.arange(int(lay.rows_per_sample.sum())))
    assert np.all(lay.row_kind[len(zmp_rows) :] == ROW_STEP)
    assert np.allclose(np.linalg.norm(lay.row_normal, axis=1), 1.0)
    np.linalg.cholesky(qp.P)  # positive definite


def test_objective_equals_its_stage_wise_definition(builder, sc):
    qp = _window(builder, 1.62, seed=1)
    lay = qp.layout
    rng = np.random.default_rng(3)
    plan = builder.plan
    alpha, beta = sc.mpc.alpha, sc.mpc.beta
    vref = np.asarray(sc.mpc.velocity_ref)
    N = lay.n_samples
    supports = [
        plan.support(int(p), {int(r[0]): None for r in lay.placed}) for p in lay.sample_polygon
    ]
    vals = []
    for _ in range(3):
        x = rng.normal(size=qp.n_vars)
        Z, V = _simulate(qp, x)
        feet = _feet(qp, x)
        ref = np.array(
            [feet[rf] if rf >= 0 else (feet[0] + feet[1]) / 2 for (_p, rf, _o) in supports]
        )
        U = x[: 2 * N]
        stage = 0.5 * (U @ U + alpha * np.sum((V - vref) ** 2) + beta * np.sum((Z - ref) ** 2))
        vals.append(stage - (0.5 * x @ qp.P @ x + qp.q @ x))
    # equal up to the constant the QP drops (the same for every x)
    assert np.ptp(vals) < 1e-7 * max(1.0, abs(vals[0]))


def test_zmp_rows_are_the_polygon_test_of_the_foot(builder):
    qp = _window(builder, 1.62, seed=2)
    lay = qp.layout
    plan = builder.plan
    rng = np.random.default_rng(4)
    x = rng.normal(scale=0.01, size=qp.n_vars)
    Z, _ = _simulate(qp, x)
    feet = _feet(qp, x)
    res = qp.G @ x - qp.h
    rows = np.flatnonzero(lay.row_kind == ROW_ZMP)
    for r in rows:
        k, f, e = int(lay.row_sample[r]), int(lay.row_foot[r]), int(lay.row_edge[r])
        if f < 0:
            continue  # a hull: the window at 1.62 s has none
        foot = Foot(f, plan.side[f], *feet[f], plan.yaw(f) if f != 2 else 0.1)
        poly = plan.foot_polygon(foot)
        want = poly.normals[e] @ Z[k] - poly.offsets[e]
        assert res[r] == pytest.approx(want, abs=1e-9)
    # linear in (U, F): G (x1 + x2) - h = (G x1 - h) + G x2
    x2 = rng.normal(size=qp.n_vars)
    assert np.allclose(qp.G @ (x + x2) - qp.h, res + qp.G @ x2)


def test_kinematic_rows_are_the_reach_polygon(builder):
    qp = _window(builder, 1.62, seed=5)
    lay = qp.layout
    plan = builder.plan
    rng = np.random.default_rng(6)
    x = rng.normal(scale=0.2, size=qp.n_vars)
    feet = _feet(qp, x)
    res = qp.G @ x - qp.h
    rows = np.flatnonzero(lay.row_kind == ROW_STEP)
    assert len(rows) == 2 * plan.reach["left"].n_edges
    for r in rows:
        f, e = int(lay.row_foot[r]), int(lay.row_edge[r])
        p = plan.prev_of[f]
        yaw = 0.1 if p == 2 else plan.yaw(p)
        K = plan.reach[plan.side[f]]
        local = rotation(yaw).T @ (feet[f] - feet[p])
        assert res[r] == pytest.approx(K.normals[e] @ local - K.offsets[e], abs=1e-12)
    # the reach polygon keeps the feet 0.2 m apart sideways (jrl-walkgen)
    assert min(plan.reach["left"].vertices[:, 1]) == pytest.approx(0.2)
    assert max(plan.reach["right"].vertices[:, 1]) == pytest.approx(-0.2)


FREE = '[mpc]\nfootsteps = "free"\n'


@pytest.mark.parametrize(
    "text, key, words",
    [
        ('[mpc]\nfootsteps = "auto"\n', "mpc.footsteps", "must be one of"),
        (FREE + "velocity_ref = 0.2\n", "mpc.velocity_ref", "two numbers"),
        (FREE + "yaw_rate_ref = 'left'\n", "mpc.yaw_rate_ref", "number"),
        (FREE + "reach = [[0, 0.2], [0.1, 0.3]]\n", "mpc.reach", "three points"),
        (
            FREE + "reach = [[-0.2, 0.2], [0.2, 0.4], [0.0, 0.3], [0.2, 0.2]]\n",
            "mpc.reach",
            "convex",
        ),
        (
            FREE + "reach = [[-0.2, 0.1], [0.2, 0.1], [0.0, 0.4]]\n",
            "mpc.reach",
            "overlap",
        ),
        (FREE + '[sampling]\nscheme = "variable"\n', "sampling.scheme", "constant"),
    ],
)
def test_scenario_keys_are_validated(text, key, words):
    import tomllib

    with pytest.raises(ScenarioError) as err:
        parse_scenario(tomllib.loads(text), "bad.toml")
    assert err.value.key == key and words in str(err.value)
    assert str(err.value).startswith("bad.toml: " + key)


def test_builtin_free_scenarios(sc):
    assert sc.mpc.footsteps == "free" and sc.mpc.velocity_ref == (0.2, 0.0)
    pert = load_scenario("free-steps-perturbed")
    assert pert.pushes == load_scenario("perturbed").pushes
    assert load_scenario("nominal").mpc.footsteps == "fixed"


@pytest.fixture(scope="module", params=["free-steps", "free-steps-perturbed"])
def reference(request):
    """The quadprog closed loop of a built-in free-step scenario, all its windows (the
    perturbed one's push at window 132 included)."""
    return rollout(load_scenario(request.param))


def test_walkqp_reaches_the_reference_on_free_windows(reference):
    ad = make_adapter("guess")
    prev = prev_qp = None
    zero = 0
    for w in reference.windows:
        out = ad.solve(w.qp, prev, prev_qp)
        assert out.found, (w.qp.name, out.status, out.reason)
        assert np.max(np.abs(out.x - w.x)) <= 1e-8, w.qp.name
        assert set(out.working_set.tolist()) == set(w.active.tolist()), w.qp.name
        zero += out.active_set_changes == 0
        prev, prev_qp = out, w.qp
    assert zero >= 0.95 * len(reference.windows)


@pytest.mark.parametrize("name", ["free-steps", "free-steps-perturbed"])
def test_closed_loop_walkqp_keeps_zmp_and_feet_feasible(name):
    sc = load_scenario(name)
    ad = make_adapter("guess")
    last: dict = {}

    def solve(qp):
        out = ad.solve(qp, last.get("out"), last.get("qp"))
        last.update(out=out, qp=qp)
        return StepResult(out.x, out.status, out.working_set)

    ro = rollout(sc, solve)
    assert ro.ok, ro.message
    assert max(zmp_violation(w.qp, w.x) for w in ro.windows) <= 1e-9
    assert max(step_violation(w.qp, w.x) for w in ro.windows) <= 1e-9
    # placed feet: each one in the reach polygon of the foot it stepped from
    plan = ro.builder.plan
    pos = {r["step"]: r for r in ro.footsteps if not np.isnan(r["x"])}
    assert len(pos) >= 10  # two initial feet and a touchdown every 0.8 s from 1.5 s
    for f, r in pos.items():
        p = plan.prev_of.get(f)
        if p is None:
            continue
        K = plan.reach[r["side"]]
        local = rotation(pos[p]["yaw"]).T @ (
            np.array([r["x"], r["y"]]) - [pos[p]["x"], pos[p]["y"]]
        )
        assert np.max(K.normals @ local - K.offsets) <= 1e-9
    # the recorded trajectory's ZMP lies in the walk's polygons (the placed feet)
    t = np.array(ro.trajectory["t"])
    z = np.column_stack([ro.trajectory["zmp_x"], ro.trajectory["zmp_y"]])
    for k in range(1, len(t)):
        poly = ro.timeline.phases[int(ro.timeline.phase_index(t[k]))].polygon
        assert poly.distance_outside(z[k]) <= 1e-9
    # the walk tracks the reference velocity
    assert np.mean(ro.trajectory["com_vx"][-40:]) == pytest.approx(0.2, abs=0.03)


def test_touchdown_places_the_last_plan(reference):
    rows = {r["step"]: r for r in reference.footsteps}
    landed = [i for i, w in enumerate(reference.windows) if 3 in w.qp.layout.step_foot]
    last = reference.windows[landed[-1]]
    j = last.qp.layout.step_foot.index(3)
    N, m = last.qp.layout.n_samples, last.qp.layout.n_steps
    assert rows[3]["x"] == last.x[2 * N + j] and rows[3]["y"] == last.x[2 * N + m + j]
    after = reference.windows[landed[-1] + 1]
    assert 3 not in after.qp.layout.step_foot and 3 in after.qp.layout.placed[:, 0]
    rebuilt = reference.builder.rebuild(after.qp)
    assert np.array_equal(rebuilt.h, after.qp.h) and np.array_equal(rebuilt.q, after.qp.q)


def test_guess_across_a_support_change(reference):
    """At a touchdown the step rows of the placed step leave, the others keep their step."""
    ws = reference.windows
    changes = [
        i for i in range(1, len(ws)) if ws[i].qp.layout.step_foot != ws[i - 1].qp.layout.step_foot
    ]
    assert changes
    for i in changes:
        prev, new = ws[i - 1], ws[i]
        guess = guess_free_steps(prev.qp, prev.active, new.qp)
        assert set(guess.tolist()) == set(new.active.tolist()), new.qp.name
        lay = new.qp.layout
        for r in guess:
            if lay.row_kind[r] == ROW_STEP:
                assert lay.row_foot[r] in lay.step_foot
        # the feasible point from the previous plan is feasible with the guess active
        x0, kept = free_feasible_point(new.qp, guess, prev.qp, prev.x)
        assert np.max(new.qp.G @ x0 - new.qp.h) <= 1e-9
        assert np.max(np.abs(new.qp.G[kept] @ x0 - new.qp.h[kept]), initial=0.0) <= 1e-9


def test_other_backends_take_free_windows(reference):
    w = reference.windows[10]
    ref = quadprog_solver(w.qp)
    import qpsolvers

    x = qpsolvers.solve_qp(**w.qp.problem(), solver="clarabel")
    assert x is not None and np.max(np.abs(x - ref.x)) < 1e-5


def test_push_recovery_free_sweep_pairs_free_and_fixed():
    from walkqp.studies.sweep import load_sweep

    spec = load_sweep("push-recovery-free")
    fixed = load_sweep("push-recovery")
    axes = {a.key: a.values for a in spec.axes}
    assert axes.pop("mpc.footsteps") == ("fixed", "free")
    assert axes == {a.key: a.values for a in fixed.axes}  # same instants, directions, magnitudes
    cells = spec.cells()
    # every push of push-recovery once per footstep model, under one budget (no limit): the
    # sweep compares footstep models with one exact controller, not solvers or budgets
    assert [b.kind for b in spec.budgets] == ["none"]
    per_budget = len(fixed.cells()) // len(fixed.budgets)
    assert len(cells) == 2 * per_budget
    modes = {c.scenario.mpc.footsteps for c in cells}
    assert modes == {"fixed", "free"}


def test_sweep_report_states_free_against_fixed():
    import pandas as pd

    from walkqp.studies.sweep_report import footsteps_comparison

    rows = []
    for fs, r in (("fixed", [0.1, 0.2]), ("free", [0.3, 0.2])):
        for ang, val in zip((0, 90), r, strict=True):
            rows.append(
                dict(backend="walkqp", variant="guess", settings="high_accuracy", budget="none",
                     **{"mpc.footsteps": fs, "a": ang, "largest_recovered": val})
            )  # fmt: skip
    lines = footsteps_comparison(pd.DataFrame(rows), "a", ["mpc.footsteps"])
    text = "\n".join(lines)
    assert "recover more in 1 of 2" in text and "less in 0" in text


@pytest.mark.parametrize("variant", ["cold", "hot"])
def test_highs_hot_starts_free_windows_from_the_extended_feasible_point(reference, variant):
    """HiGHS hot starts QUASS from the paper's point (III-D), extended to the step variables
    on a free-footstep window (its eq. 14 point needs a predefined plan: every window
    crashed with an AttributeError before)."""
    from walkqp.backends import make_adapter

    adapter = make_adapter("highs", variant, "high_accuracy", None, {})
    adapter.reset()
    prev, prev_qp = None, None
    for w in reference.windows[100:106]:
        out = adapter.solve(w.qp, prev, prev_qp)
        assert out.found, out.reason
        ref = quadprog_solver(w.qp)
        assert np.max(np.abs(out.x - ref.x)) < 1e-6
        adapter.commit(w.qp, out)
        prev, prev_qp = out, w.qp
