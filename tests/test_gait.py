import dataclasses
import math

import numpy as np

from walkqp.mpc.gait import build_timeline, foot_corners, polygon_from_points
from walkqp.mpc.scenario import load_scenario


def test_single_support_is_the_foot_rectangle():
    sc = load_scenario("nominal")
    tl = build_timeline(sc)
    ss = [p for p in tl.phases if p.kind != "double"]
    assert ss and all(p.polygon.n_edges == 4 for p in ss)
    poly = ss[0].polygon
    # the front edge comes first, normals are unit vectors, corners satisfy all rows with equality on two
    assert np.allclose(poly.normals[0], [1, 0])
    assert np.allclose(np.linalg.norm(poly.normals, axis=1), 1)
    c = poly.centre
    corners = foot_corners(c[0], c[1], sc.robot.foot_length, sc.robot.foot_width)
    res = corners @ poly.normals.T - poly.offsets
    assert np.all(res <= 1e-12) and np.all(np.sum(np.abs(res) < 1e-12, axis=1) == 2)


def test_double_support_staggered_is_a_hexagon_and_side_by_side_a_rectangle():
    sc = load_scenario("nominal")
    tl = build_timeline(sc)
    ds = [p for p in tl.phases if p.kind == "double"]
    assert ds[0].polygon.n_edges == 4  # initial: feet side by side
    assert ds[-1].polygon.n_edges == 4  # final: side by side again
    assert all(p.polygon.n_edges == 6 for p in ds[1:-1])
    assert math.isinf(ds[-1].t_end)


def test_hull_contains_both_feet_and_centre():
    pts = np.vstack([foot_corners(0.0, 0.095, 0.2, 0.1), foot_corners(0.2, -0.095, 0.2, 0.1)])
    poly = polygon_from_points(pts, np.array([0.1, 0.0]))
    assert poly.n_edges == 6
    assert np.all(pts @ poly.normals.T - poly.offsets <= 1e-12)
    assert poly.distance_outside(poly.centre) < 0
    assert np.isclose(poly.distance_outside(np.array([0.5, 0.0])), 0.5 - 0.3)


def test_timeline_timing_and_footsteps():
    sc = load_scenario("nominal")
    tl = build_timeline(sc)
    g = sc.gait
    assert tl.phases[0].t_end == g.initial_double_support
    for p in tl.phases[1:-1]:
        dur = p.t_end - p.t_start
        assert math.isclose(dur, g.single_support if p.kind != "double" else g.double_support)
    assert len(tl.feet) == g.n_steps + 2
    # the first single support stands on the first support foot, at the phase boundaries samples go to the earlier phase
    assert tl.phases[1].kind == g.first_support
    assert tl.phase_index(g.initial_double_support) == 0
    assert tl.phase_index(g.initial_double_support + 1e-6) == 1
    # each foot is on the ground exactly when some phase uses it
    for f in tl.feet:
        uses = [p for p in tl.phases if f.index in p.feet]
        assert uses and math.isclose(uses[0].t_start, f.t_start) and uses[-1].t_end == f.t_end


def test_explicit_footsteps_replace_generated_ones():
    sc = load_scenario("nominal")
    from walkqp.mpc.scenario import Footstep

    steps = (Footstep("left", 0.25, 0.1), Footstep("right", 0.5, -0.1), Footstep("left", 0.5, 0.1))
    sc = dataclasses.replace(sc, gait=dataclasses.replace(sc.gait, footsteps=steps))
    tl = build_timeline(sc)
    assert [(f.x, f.y) for f in tl.feet[2:]] == [(0.25, 0.1), (0.5, -0.1), (0.5, 0.1)]
