"""The paper's hot start (Sections III-C, III-D, IV) on the built-in scenarios."""

import numpy as np
import pytest

from walkqp.backends.walkqp import make_adapter
from walkqp.mpc.closedloop import initial_state, make_builder
from walkqp.mpc.scenario import load_scenario
from walkqp.solver import kkt_residuals, solve_active_set
from walkqp.solver.hotstart import feasible_point, guess_active_set


def _sequence(ro, variant):
    """Run the home-grown adapter over a rollout's windows, primed by the settling window."""
    ad = make_adapter(variant, {"settings_profile": "high_accuracy"})
    prev = prev_qp = None
    if ro.prime is not None:
        prev = ad.solve(ro.prime.qp, None, None)
        prev_qp = ro.prime.qp
    outs = []
    for w in ro.windows:
        out = ad.solve(w.qp, prev, prev_qp)
        outs.append(out)
        prev, prev_qp = out, w.qp
    return outs


def test_paper_numerical_example_slides_by_the_rows_of_the_leaving_sample():
    """III-C: [100, 126, 266, 295, 296] -> [96, 122, 262, 291, 292] when p^1 = 4."""
    sc = load_scenario("nominal")
    b = make_builder(sc)
    s = initial_state(b)
    # a window whose first sample is single support and whose end stays in the same polygon
    for t in np.arange(1.6, 4.0, 0.02):
        prev, new = b.build(t, s), b.build(t + 0.02, s)
        pl = prev.layout
        if pl.sample_phase[0] == "double" or pl.sample_polygon[-1] != new.layout.sample_polygon[-1]:
            continue
        rows = np.array([100, 126, 266, 295, 296])
        if rows.max() >= prev.n_ineq or np.any(pl.row_sample[rows] == pl.n_samples - 1):
            continue
        # the rows must keep their polygon in the new window (not the first/last-sample rules)
        g = guess_active_set(prev, rows, new, prev.geometry)
        assert g.tolist() == [96, 122, 262, 291, 292]
        assert pl.rows_per_sample[0] == 4
        return
    pytest.fail("no suitable window found")


def test_feasible_initial_point_puts_guessed_rows_on_their_constraints(rollouts):
    ro = rollouts("perturbed")
    for i in range(1, len(ro.windows)):
        a, w = ro.windows[i - 1], ro.windows[i]
        g = guess_active_set(a.qp, a.active, w.qp, w.qp.geometry)
        x0, kept = feasible_point(w.qp, g, w.qp.geometry)
        r = w.qp.G @ x0 - w.qp.h
        assert r.max() <= 1e-9
        assert np.all(np.abs(r[kept]) <= 1e-9)
    # with no guess the point is strictly inside every polygon
    x0, kept = feasible_point(w.qp, np.zeros(0, int), w.qp.geometry)
    assert kept.size == 0 and (w.qp.G @ x0 - w.qp.h).max() < 0


def test_guess_needs_no_change_in_95_percent_of_windows_and_never_more_than_one(rollouts):
    ro = rollouts("nominal")
    guess = np.array([o.active_set_changes for o in _sequence(ro, "guess")])
    oracle = np.array([o.active_set_changes for o in _sequence(ro, "oracle")])
    cold = _sequence(ro, "cold")
    assert np.mean(guess == 0) >= 0.95
    assert guess.max() <= 1
    assert np.all(oracle == 0)
    n_active = np.array([len(w.active) for w in ro.windows])
    for o, na in zip(cold, n_active, strict=True):
        # without a guess every active constraint has to be added (the paper's lower bound)
        assert o.active_set_changes >= na
        assert o.n_active == na


@pytest.mark.parametrize("name", ["nominal", "perturbed", "variable", "variable-perturbed", "fast"])
def test_every_window_agrees_with_quadprog(rollouts, name):
    ro = rollouts(name)
    outs = _sequence(ro, "guess")
    for w, o in zip(ro.windows, outs, strict=True):
        qp = w.qp
        assert o.status == "optimal", (w.qp.name, o.status, o.reason)
        f = 0.5 * o.x @ qp.P @ o.x + qp.q @ o.x
        f_ref = 0.5 * w.x @ qp.P @ w.x + qp.q @ w.x
        assert abs(f - f_ref) <= 1e-8 * max(1.0, abs(f_ref))
        assert np.max(np.abs(o.x - w.x)) <= 1e-6
        rp, rd, rc = kkt_residuals(qp.P, qp.q, qp.G, qp.h, qp.A, qp.b, o.x, o.y, o.z)
        assert max(rp, rd, rc) < 1e-9, (w.qp.name, rp, rd, rc)


def test_interrupted_solve_carries_its_working_set_on(rollouts):
    """III-C: a solve stopped by a limit returns a feasible point and its working set."""
    ro = rollouts("perturbed")
    w = ro.windows[132]  # the push window: many new active constraints
    qp = w.qp
    x0, _ = feasible_point(qp, np.zeros(0, int), qp.geometry)
    r = solve_active_set(None, qp.q, qp.G, qp.h, x0=x0, chol=qp.chol, max_iter=3)
    assert r.status == "iteration_limit"
    assert (qp.G @ r.x - qp.h).max() <= 1e-9 and len(r.working_set) > 0
    # the next window starts from the slid estimate and reaches the optimum
    nxt = ro.windows[133]
    g = guess_active_set(qp, r.working_set, nxt.qp, qp.geometry)
    x1, kept = feasible_point(nxt.qp, g, qp.geometry)
    r2 = solve_active_set(None, nxt.qp.q, nxt.qp.G, nxt.qp.h, x0=x1, working_set=kept, chol=qp.chol)
    assert r2.status == "optimal" and np.max(np.abs(r2.x - nxt.x)) < 1e-6


def test_public_entry_point_is_walkqp_solve_qp(rollouts):
    import walkqp

    w = rollouts("nominal").windows[10]
    qp = w.qp
    sol = walkqp.solve_qp(
        qp.P,
        qp.q,
        qp.G,
        qp.h,
        initvals=feasible_point(qp, np.zeros(0, int), qp.geometry)[0],
        working_set=[],
    )
    assert sol.found and np.max(np.abs(sol.x - w.x)) < 1e-8
    assert {"status", "working_set", "iterations", "added", "removed"} <= set(sol.extras)
    assert sorted(sol.extras["working_set"]) == sorted(w.active.tolist())
    # without initvals it runs phase 1
    sol2 = walkqp.solve_qp(qp.P, qp.q, qp.G, qp.h)
    assert sol2.found and np.max(np.abs(sol2.x - w.x)) < 1e-8


def test_floor_variant_is_the_equality_solve_on_the_true_active_set(rollouts):
    ro = rollouts("fast")  # with equality rows
    ad = make_adapter("floor", {"settings_profile": "high_accuracy"})
    for w in ro.windows[:8]:
        out = ad.solve(w.qp, None, None)
        assert out.found and np.max(np.abs(out.x - w.x)) < 1e-8
        rp, rd, rc = kkt_residuals(
            w.qp.P, w.qp.q, w.qp.G, w.qp.h, w.qp.A, w.qp.b, out.x, out.y, out.z
        )
        assert max(rp, rd, rc) < 1e-9


@pytest.mark.parametrize("name", ["nominal", "perturbed", "variable", "fast"])
def test_skipping_the_initial_point_changes_nothing(rollouts, name):
    """When the first subproblem on the guess is optimal, the full method from U0 (III-D) ends the same.

    The adapter does not build U0 then; from U0 on the kept guessed rows the primal
    method must take one full step to the same x with no active-set change.
    """
    ro = rollouts(name)
    outs = _sequence(ro, "guess")
    prev, prev_qp = None, None
    shortcut = 0
    for w, out in zip(ro.windows, outs, strict=True):
        if prev is not None and out.iterations == 1 and out.active_set_changes == 0:
            qp = w.qp
            g = guess_active_set(prev_qp, prev.working_set, qp, qp.geometry)
            x0, kept = feasible_point(qp, g, qp.geometry)
            full = solve_active_set(
                None, qp.q, qp.G, qp.h, qp.A, qp.b, x0=x0, working_set=kept, chol=qp.chol
            )
            assert full.status == "optimal"
            np.testing.assert_allclose(full.x, out.x, atol=1e-9)
            if len(kept) == len(g):
                assert (full.added, full.removed, full.iterations) == (0, 0, 1)
                assert sorted(full.working_set.tolist()) == sorted(out.working_set.tolist())
            shortcut += 1
        prev, prev_qp = out, w.qp
    assert shortcut >= len(ro.windows) // 2


def test_floor_on_a_dependent_reference_set_is_a_failed_outcome(rollouts):
    """A repeated row in the known active set makes the Schur complement singular: a recorded failure."""
    w = rollouts("nominal").windows[10]
    ad = make_adapter("floor", {"settings_profile": "high_accuracy"})
    act = ad._oracle_set(w.qp)
    ad._oracle[id(w.qp)] = np.concatenate([act, act[:1]])
    out = ad.solve(w.qp, None, None)
    assert out.status == "singular" and not out.found and out.x is None
    assert "dependent rows" in out.reason


def test_variable_sampling_guess_needs_no_change_in_95_percent_of_windows(rollouts):
    """III-E.2: the end-of-preview rules follow the grid phase of the last support."""
    for name, floor in (("variable", 0.95), ("fast", 0.98)):
        changes = np.array([o.active_set_changes for o in _sequence(rollouts(name), "guess")])
        assert np.mean(changes == 0) >= floor, (name, np.mean(changes == 0))
        assert changes.max() <= 1


def _guess_from_true(ro, i):
    a, w = ro.windows[i - 1], ro.windows[i]
    return guess_active_set(a.qp, a.active, w.qp, w.qp.geometry), w


def test_variable_sampling_outer_side_re_enters_every_third_window(rollouts):
    """The outer side of the last single support at the last sample, windows 33-35 of ``variable``.

    Window 33 (t = 2.26): the last support (left foot, polygon 7, ends at 3.90) starts
    with a 20 ms interval followed by 60 ms ones and ends 0.14 s < 3 x 60 ms after the
    preview end: edge 1 (its outer side, +y) is active at the last sample (row 139).
    Windows 34 and 35 start it with 40 and 60 ms: not active, although window 33 had it.
    """
    ro = rollouts("variable")
    g, w = _guess_from_true(ro, 33)
    lay = w.qp.layout
    assert g.tolist() == w.active.tolist() == [7, 39, 40, 87, 104, 105, 139]
    assert (lay.row_sample[139], lay.row_polygon[139], lay.row_edge[139]) == (31, 7, 1)
    assert w.qp.geometry.normals[w.qp.geometry.start[7] + 1][1] > 0.99  # outer side of a left foot
    k0 = lay.polygon_span[7][0]
    assert np.allclose(lay.intervals[k0 : k0 + 2], [0.02, 0.06])
    for i in (34, 35):
        g, w = _guess_from_true(ro, i)
        last = w.qp.layout.row_offsets[-1]
        assert g.tolist() == w.active.tolist() and g.max() < last


def test_variable_sampling_double_support_seen_by_one_long_sample(rollouts):
    """Windows 81-84 of ``variable``: the double support 10 enters the preview's last sample.

    Its one sample closes a 20, 40, 60 ms interval in windows 81-83 and shares the
    support with a second sample in 84: only window 83 (60 ms, no shorter than the
    interval before it) has the outer edge of the right foot (edge 4 of polygon 10, -y)
    active, and the guess neither carries it into 84 nor takes the foot's own outer
    side of window 80 into 81.
    """
    ro = rollouts("variable")
    for i in (81, 82, 83, 84):
        g, w = _guess_from_true(ro, i)
        assert g.tolist() == w.active.tolist(), i
    g, w = _guess_from_true(ro, 83)
    lay, geo = w.qp.layout, w.qp.geometry
    r = int(g.max())
    assert (lay.row_sample[r], lay.row_polygon[r], lay.row_edge[r]) == (31, 10, 4)
    assert geo.normals[geo.start[10] + 4][1] < -0.99
    assert lay.polygon_span[10] == (31, 31) and lay.intervals[-1] >= lay.intervals[-2]


def test_split_interval_inherits_the_edge_active_at_both_ends(rollouts):
    """After the push of ``variable-perturbed`` the ZMP rides edge 1 of the right foot (polygon 9).

    Window 132 has it active at 4.40 s and 4.46 s, adjacent samples closing a 20 ms and
    a 60 ms interval; window 133's finer front sampling adds a sample at 4.42 s inside
    that interval, and the guess puts the edge there too (row 29), which sliding by time
    alone cannot give.
    """
    ro = rollouts("variable-perturbed")
    g, w = _guess_from_true(ro, 133)
    lay, play = w.qp.layout, ro.windows[132].qp.layout
    assert g.tolist() == w.active.tolist()
    assert 29 in g.tolist()
    assert (lay.row_sample[29], lay.row_polygon[29], lay.row_edge[29]) == (7, 9, 1)
    assert abs(lay.sample_times[7] - 4.42) < 1e-9
    assert not np.any(np.abs(play.sample_times - 4.42) < 1e-9)  # not a sample of window 132
