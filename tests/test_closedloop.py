import dataclasses

import numpy as np
import pytest

from walkqp.mpc.closedloop import backward_estimate, rollout
from walkqp.mpc.model import step
from walkqp.mpc.scenario import Push, load_scenario


@pytest.mark.parametrize("name", ["nominal", "variable", "fast"])
def test_reference_zmp_inside_support_and_lip_relation(rollouts, name):
    ro = rollouts(name)
    assert ro.status == "complete"
    sc = ro.scenario
    for w in ro.windows:
        qp = w.qp
        # every predicted sample of the optimal solution is inside its polygon (rows are metric)
        assert np.max(qp.G @ w.x - qp.h) <= 1e-9
    tr = ro.trajectory
    t = np.array(tr["t"])
    z = np.column_stack([tr["zmp_x"], tr["zmp_y"]])
    c = np.column_stack([tr["com_x"], tr["com_y"]])
    a = np.column_stack([tr["com_ax"], tr["com_ay"]])
    np.testing.assert_allclose(z, c - sc.robot.com_height / sc.robot.gravity * a, atol=1e-12)
    for k in range(1, len(t)):
        poly = ro.timeline.phases[int(ro.timeline.phase_index(t[k]))].polygon
        assert poly.distance_outside(z[k]) <= 1e-9


def test_active_constraints_without_and_with_push(rollouts):
    nominal = [len(w.active) for w in rollouts("nominal").windows]
    perturbed = [len(w.active) for w in rollouts("perturbed").windows]
    assert np.median(nominal) == 5
    assert nominal[132] == 5 and perturbed[132] == 12
    assert perturbed[:132] == nominal[:132]


def test_backward_estimate_inverts_forward_steps():
    rng = np.random.default_rng(0)
    s0 = rng.normal(size=(3, 2))
    U = rng.normal(size=(3, 2))
    s = s0
    for u in U:
        s = step(s, u, 0.005)
    np.testing.assert_allclose(backward_estimate(s, U, 0.005), s0, atol=1e-12)


def test_too_strong_push_ends_cleanly():
    sc = load_scenario("perturbed")
    sc = dataclasses.replace(sc, pushes=(Push(20, (0.0, 3.0)),)).replace_run(windows=60)
    ro = rollout(sc)
    assert ro.status in {"infeasible", "fall"}
    assert len(ro.windows) >= 20 and all(w.status == "optimal" for w in ro.windows[:20])
    assert ro.windows[-1].status in {"infeasible", "fall"} and "window" in ro.message


def test_an_infeasible_window_ends_the_rollout_there():
    """With unbounded jerk a push never makes a window infeasible (z_1 is reachable), so the
    infeasible path is driven by a window whose constraints contradict each other."""
    import dataclasses as dc

    from walkqp.mpc.closedloop import StepResult, quadprog_solver

    sc = load_scenario("nominal").replace_run(windows=12)

    def solver(qp):
        if qp.index == 7:  # two opposite edges pushed past each other: G x <= h and -G x <= -h - 1
            bad = dc.replace(
                qp, G=np.vstack([qp.G, -qp.G[:1]]), h=np.concatenate([qp.h, -qp.h[:1] - 1.0])
            )
            res = quadprog_solver(bad)
            assert res.status == "infeasible" and res.x is None
            return res
        return quadprog_solver(qp)

    ro = rollout(sc, solver)
    assert ro.status == "infeasible" and "window 7" in ro.message
    assert [w.status for w in ro.windows] == ["optimal"] * 7 + ["infeasible"]
    assert isinstance(quadprog_solver(ro.windows[0].qp), StepResult)
