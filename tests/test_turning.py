"""Turning walks: rotated feet, plans from a path, and the solver and hot start on them."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.spatial import ConvexHull

from walkqp.cli import main
from walkqp.mpc.closedloop import StepResult, rollout
from walkqp.mpc.gait import build_timeline, foot_corners, polygon_from_points
from walkqp.mpc.plan import Stride, path_landings, path_poses, rectangles_overlap
from walkqp.mpc.scenario import ScenarioError, load_scenario, parse_scenario, to_toml
from walkqp.mpc.window import WindowBuilder

ROOT = Path(__file__).resolve().parent.parent
NOMINAL = (ROOT / "scenarios" / "nominal.toml").read_text()


# ------------------------------------------------------------ rotated polygons


def test_rotated_foot_polygon_has_unit_normals_and_starts_at_its_front_edge():
    yaw = math.radians(37.0)
    corners = foot_corners(0.3, -0.2, 0.2172, 0.138, yaw)
    poly = polygon_from_points(corners, np.array([0.3, -0.2]), yaw)
    assert poly.n_edges == 4
    np.testing.assert_allclose(np.linalg.norm(poly.normals, axis=1), 1.0, atol=1e-15)
    # edge 0 is the front edge: normal along the yaw; then counterclockwise
    np.testing.assert_allclose(poly.normals[0], [math.cos(yaw), math.sin(yaw)], atol=1e-12)
    ang = np.unwrap(np.arctan2(poly.normals[:, 1], poly.normals[:, 0]))
    np.testing.assert_allclose(np.diff(ang), math.pi / 2, atol=1e-12)
    # every corner satisfies every row, and lies on two of them (vertex j starts edge j)
    slack = poly.offsets[None, :] - corners @ poly.normals.T
    assert slack.min() > -1e-12
    assert ((np.abs(slack) < 1e-12).sum(axis=1) == 2).all()
    for j in range(4):
        assert abs(poly.normals[j] @ poly.vertices[j] - poly.offsets[j]) < 1e-12
        assert abs(poly.normals[j] @ poly.vertices[(j + 1) % 4] - poly.offsets[j]) < 1e-12
    # the front edge's offset is half the length from the centre
    assert poly.offsets[0] - poly.normals[0] @ np.array([0.3, -0.2]) == pytest.approx(0.1086)


def test_double_support_hull_of_turned_feet_contains_both_feet():
    a, b = math.radians(15.0), math.radians(30.0)
    left = foot_corners(0.53, 0.18, 0.2172, 0.138, b)
    right = foot_corners(0.42, -0.07, 0.2172, 0.138, a)
    heading = math.atan2(math.sin(a) + math.sin(b), math.cos(a) + math.cos(b))
    poly = polygon_from_points(np.vstack([left, right]), np.zeros(2), heading)
    np.testing.assert_allclose(np.linalg.norm(poly.normals, axis=1), 1.0, atol=1e-15)
    pts = np.vstack([left, right])
    assert (pts @ poly.normals.T - poly.offsets).max() < 1e-12
    # the hull is exactly the convex hull of the eight corners
    hull = ConvexHull(pts)
    assert poly.vertices.shape[0] == len(hull.vertices)
    assert abs(ConvexHull(poly.vertices).volume - hull.volume) < 1e-12
    # edge 0 is the one whose normal is closest to the mean heading
    cosines = poly.normals @ np.array([math.cos(heading), math.sin(heading)])
    assert cosines[0] == pytest.approx(cosines.max(), abs=1e-9)


def _legacy_polygon(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rows the straight walks had before feet could turn: hull edges sorted by normal angle."""
    hull = ConvexHull(points)
    verts = points[hull.vertices]
    keep = []
    for i in range(len(verts)):
        p, q, r = verts[i - 1], verts[i], verts[(i + 1) % len(verts)]
        if abs((q[0] - p[0]) * (r[1] - q[1]) - (q[1] - p[1]) * (r[0] - q[0])) > 1e-12:
            keep.append(q)
    verts = np.array(keep)
    edges = np.roll(verts, -1, axis=0) - verts
    normals = np.column_stack([edges[:, 1], -edges[:, 0]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    offsets = np.einsum("ij,ij->i", normals, verts)
    order = np.argsort(np.mod(np.arctan2(normals[:, 1], normals[:, 0]) + 1e-9, 2 * math.pi))
    return normals[order], offsets[order]


@pytest.mark.parametrize("name", ["nominal", "variable", "fast"])
def test_straight_scenarios_keep_exactly_their_rows(name):
    sc = load_scenario(name)
    tl = build_timeline(sc)
    g, r = sc.gait, sc.robot
    # the feet where the straight plan always put them: x = i L (the last (n - 1) L)
    landed = [(f.x, f.y, f.yaw) for f in tl.feet[2:]]
    expect = []
    side = "left" if g.first_support == "right" else "right"
    for i in range(1, g.n_steps + 1):
        y = g.step_width / 2 if side == "left" else -g.step_width / 2
        expect.append(((i if i < g.n_steps else i - 1) * g.step_length, y, 0.0))
        side = "left" if side == "right" else "right"
    assert landed == expect
    on = {f.side: f for f in tl.feet[:2]}
    for ph in tl.phases:
        feet = [f for f in tl.feet if f.index in ph.feet]
        pts = np.vstack([foot_corners(f.x, f.y, r.foot_length, r.foot_width) for f in feet])
        normals, offsets = _legacy_polygon(pts)
        assert np.array_equal(ph.polygon.normals, normals)
        assert np.array_equal(ph.polygon.offsets, offsets)
    assert on["left"].yaw == on["right"].yaw == 0.0


# ------------------------------------------------------------ plans from a path


def test_arc_poses_turn_evenly_at_constant_curvature():
    L, w, n, turn = 0.2, 0.19, 6, math.radians(90.0)
    poses = path_poses([Stride(n, L, w, turn)], w)
    heading = np.array([p[2] for p in poses])
    np.testing.assert_allclose(heading, np.arange(n + 1) * turn / n, atol=1e-15)
    xy = np.array([p[:2] for p in poses])
    dth = turn / n
    radius = L / dth
    # every pose lies on the circle of radius R centred at (0, R), chord 2 R sin(dth / 2)
    np.testing.assert_allclose(np.hypot(xy[:, 0], xy[:, 1] - radius), radius, atol=1e-12)
    np.testing.assert_allclose(
        np.linalg.norm(np.diff(xy, axis=0), axis=1), 2 * radius * math.sin(dth / 2), atol=1e-12
    )
    # a quarter circle ends at (R, R)
    np.testing.assert_allclose(xy[-1], [radius, radius], atol=1e-12)


def test_arc_landings_sit_beside_the_path_with_its_heading_and_end_side_by_side():
    L, w, n, turn = 0.2, 0.19, 6, math.radians(60.0)
    poses = path_poses([Stride(n, L, w, turn)], w)
    lands = path_landings([Stride(n, L, w, turn)], "right", w)
    assert len(lands) == n + 1
    assert [f.side for f in lands] == ["left", "right"] * 3 + ["left"]
    for i, f in enumerate(lands):
        x, y, th, _ = poses[min(i + 1, n)]
        sign = 1.0 if f.side == "left" else -1.0
        assert f.yaw == th
        np.testing.assert_allclose(
            [f.x, f.y], [x - sign * w / 2 * math.sin(th), y + sign * w / 2 * math.cos(th)]
        )
    # the closing pair: same yaw, one width apart along the path's normal
    a, b = lands[-2], lands[-1]
    assert a.yaw == b.yaw == pytest.approx(turn)
    d = np.array([b.x - a.x, b.y - a.y])
    np.testing.assert_allclose(d, w * np.array([-math.sin(turn), math.cos(turn)]), atol=1e-12)


def test_turning_walk_starts_and_stops_in_double_support_and_turns_90_degrees():
    sc = load_scenario("turning")
    tl = build_timeline(sc)
    assert tl.phases[0].kind == "double" and tl.phases[0].t_start == 0.0
    last = tl.phases[-1]
    assert last.kind == "double" and math.isinf(last.t_end)
    final = [f for f in tl.feet if f.index in last.feet]
    assert {f.side for f in final} == {"left", "right"}
    assert final[0].yaw == final[1].yaw == pytest.approx(math.pi / 2)
    # side by side: the centres differ along the normal of the heading only
    d = np.array([final[1].x - final[0].x, final[1].y - final[0].y])
    assert abs(d @ np.array([0.0, 1.0])) < 1e-12  # heading +y: no offset along it
    assert abs(abs(d[0]) - sc.gait.segments[-1].step_width) < 1e-12
    # every support polygon: unit normals, edge 0 along its heading, feet inside
    r = sc.robot
    for ph in tl.phases:
        p = ph.polygon
        np.testing.assert_allclose(np.linalg.norm(p.normals, axis=1), 1.0, atol=1e-15)
        h = np.array([math.cos(p.heading), math.sin(p.heading)])
        assert p.normals[0] @ h == pytest.approx((p.normals @ h).max(), abs=1e-9)
        for f in (f for f in tl.feet if f.index in ph.feet):
            c = foot_corners(f.x, f.y, r.foot_length, r.foot_width, f.yaw)
            assert (c @ p.normals.T - p.offsets).max() < 1e-12
    # the 300 recorded windows (t = 1.6 .. 7.6 s) see every turning landing
    yaws = [f.yaw for f in tl.feet]
    t_rec = (sc.settle_windows, sc.settle_windows + sc.run.windows)
    dt = sc.sampling.control_dt
    turning = [f for f, prev in zip(tl.feet[1:], yaws, strict=False) if f.yaw != prev]
    assert turning and all(t_rec[0] * dt <= f.t_start <= t_rec[1] * dt for f in turning)


def test_segments_change_length_width_and_round_trip_through_toml():
    sc = load_scenario("turning")
    assert [s.n_steps for s in sc.gait.segments] == [1, 6, 2]
    assert sc.gait.n_steps == 10
    again = parse_scenario(tomllib.loads(to_toml(sc)), "again.toml")
    assert again.gait == sc.gait and again.pushes == sc.pushes
    lands = sc.gait.landings()
    # the shorter strides after the turn: 0.15 m between consecutive poses
    a, b = lands[-3], lands[-1]
    assert math.dist((a.x, a.y), (b.x, b.y)) == pytest.approx(0.15)


def test_explicit_footsteps_take_a_yaw_in_degrees():
    text = NOMINAL + (
        "\n[[gait.footsteps]]\nside = 'left'\nx = 0.25\ny = 0.12\nyaw = 20.0\n"
        "\n[[gait.footsteps]]\nside = 'right'\nx = 0.45\ny = -0.05\nyaw = 40.0\n"
    )
    sc = parse_scenario(tomllib.loads(text), "steps.toml")
    assert [round(math.degrees(f.yaw), 12) for f in sc.gait.footsteps] == [20.0, 40.0]
    tl = build_timeline(sc)
    assert [round(math.degrees(f.yaw), 9) for f in tl.feet[2:]] == [20.0, 40.0]
    again = parse_scenario(tomllib.loads(to_toml(sc)), "again.toml")
    np.testing.assert_allclose(
        [f.yaw for f in again.gait.footsteps], [f.yaw for f in sc.gait.footsteps], atol=1e-15
    )


def test_rotated_rectangles_overlap_by_separating_axes():
    a = foot_corners(0.0, 0.0, 0.2, 0.1)
    assert rectangles_overlap(a, foot_corners(0.15, 0.05, 0.2, 0.1, 0.3))
    assert not rectangles_overlap(a, foot_corners(0.0, 0.1, 0.2, 0.1))  # touching edges
    # axis-aligned boxes would overlap, the turned rectangles do not
    b = foot_corners(0.19, 0.14, 0.2, 0.1, math.radians(45.0))
    assert not rectangles_overlap(a, b)


BAD = [
    ("[gait]\npath = 'spiral'\n", "gait.path", "one of"),
    ("[gait]\nturn = 'left'\n", "gait.turn", "must be a number"),
    ("[gait]\nturn = 45.0\n", "gait.turn", "straight path cannot turn"),
    ("[gait]\npath = 'arc'\nn_steps = 1\nturn = 30.0\n", "gait.n_steps", "at least 2"),
    ("[gait]\nsegment = 3\n", "gait.segment", "array of tables"),
    ("[[gait.segment]]\nstep_length = 0.2\n", "gait.segment[0].n_steps", "missing"),
    ("[[gait.segment]]\nn_steps = 0\n", "gait.segment[0].n_steps", "positive integer"),
    ("[[gait.segment]]\nn_steps = 2\nbend = 3\n", "gait.segment[0].bend", "unknown key"),
    ("[[gait.segment]]\nn_steps = 2\nstep_width = 0.1\n", "gait.segment[0]", "overlaps"),
    ("[gait]\npath = 'arc'\nturn = 90.0\n\n[[gait.segment]]\nn_steps = 2\n", "gait.path", "segments"),
    ("[gait]\nn_steps = 4\n\n[[gait.segment]]\nn_steps = 2\n", "gait.n_steps", "disagrees"),
    ("[gait]\npath = 'arc'\nturn = 90.0\nn_steps = 2\nstep_length = 0.05\n", "gait.turn", "overlaps"),
    (
        "[gait]\npath = 'arc'\nturn = 30.0\n\n[[gait.footsteps]]\nside = 'left'\nx = 0.2\ny = 0.1\n",
        "gait.path",
        "exclude each other",
    ),
    ("[[gait.footsteps]]\nside = 'left'\nx = 0.2\ny = 0.1\nyaw = 'north'\n", "gait.footsteps[0].yaw", "number"),
    (
        "[[gait.footsteps]]\nside = 'left'\nx = 0.1\ny = 0.02\nyaw = 90.0\n",
        "gait.footsteps[0]",
        "overlaps",
    ),
]  # fmt: skip


@pytest.mark.parametrize("text,key,words", BAD)
def test_malformed_path_keys_are_refused_naming_file_and_key(tmp_path, text, key, words, capsys):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(f)
    assert exc.value.key == key and str(f) in str(exc.value) and words in str(exc.value)
    out = tmp_path / "out"
    assert main(["export", "--scenario", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(f) in err and key in err
    assert not out.exists()


# ------------------------------------------------------------ solver and hot start


@pytest.fixture(scope="module")
def turning_reference():
    """The reference (quadprog) rollout of turning, windows 0-99 (three steps of the turn)."""
    return rollout(load_scenario("turning").replace_run(windows=100))


def test_walkqp_guess_reaches_the_reference_optimum_on_turning_windows(turning_reference):
    from walkqp.backends.walkqp import make_adapter

    ro = turning_reference
    assert ro.ok
    ad = make_adapter("guess")
    prev, prev_qp = ad.solve(ro.prime.qp, None, None), ro.prime.qp
    changes = []
    for w in ro.windows:
        out = ad.solve(w.qp, prev, prev_qp)
        assert out.status == "optimal", w.qp.name
        assert np.max(np.abs(out.x - w.x)) <= 1e-8, w.qp.name
        assert sorted(np.asarray(out.working_set).tolist()) == sorted(w.active.tolist()), w.qp.name
        changes.append(out.active_set_changes)
        prev, prev_qp = out, w.qp
    # the guess needs no change in most windows (the target, >= 95 %, is on all 300 windows)
    assert np.mean(np.array(changes) == 0) >= 0.9


def test_guess_map_equals_the_reference_guess_on_turning(turning_reference):
    from walkqp.solver.guessmap import guess_rows
    from walkqp.solver.hotstart import guess_active_set

    ro = turning_reference
    recs = [ro.prime, *ro.windows]
    geo = recs[0].qp.geometry
    assert geo.heading is not None and np.ptp(geo.heading) > 1.0  # the feet do turn
    for p, n in zip(recs[:-1], recs[1:], strict=True):
        ref = guess_active_set(p.qp, p.active, n.qp, geo)
        got = guess_rows(p.qp, p.active, n.qp, geo)
        assert sorted(np.asarray(got).tolist()) == ref.tolist(), n.qp.name


def test_a_vertex_held_at_the_end_of_the_preview_follows_the_end_of_the_window():
    """Right turn, right foot first: the ZMP sits on a vertex of the last sample for 16 windows."""
    from walkqp.solver.guessmap import guess_rows
    from walkqp.solver.hotstart import guess_active_set

    text = (ROOT / "scenarios" / "turning.toml").read_text().replace("turn = 90.0", "turn = -90.0")
    sc = parse_scenario(tomllib.loads(text), "right-turn.toml").replace_run(windows=250)
    ro = rollout(sc)
    assert ro.ok
    geo = ro.windows[0].qp.geometry
    held = 0
    for p, n in zip(ro.windows[224:249], ro.windows[225:250], strict=True):
        ref = guess_active_set(p.qp, p.active, n.qp, geo)
        assert sorted(np.asarray(guess_rows(p.qp, p.active, n.qp, geo)).tolist()) == ref.tolist()
        last = n.qp.layout.n_samples - 1
        lay = p.qp.layout
        if (lay.row_sample[p.active] == last).sum() >= 2 and 231 <= n.qp.index <= 240:
            # two rows of the last sample of a long polygon: guessed on the new last sample
            assert ref.tolist() == sorted(n.active.tolist()), n.qp.name
            held += 1
    assert held >= 5


def test_row_table_of_a_turning_walk_and_its_fallback_give_the_same_rows(turning_reference):
    sc = load_scenario("turning")
    ro = turning_reference
    big = ro.builder
    # a turning walk has many distinct normals: 4 per foot yaw, more for the hulls
    S = big.edges.unique_normals.shape[0]
    assert S > 40
    table = big.row_table(ro.windows[0].qp.sampling_id)
    assert table is not None and table.rows.nbytes <= big.row_table_limit
    small = WindowBuilder(sc, big.timeline, big.scheme, row_table_limit=1)
    assert small.row_table(ro.windows[0].qp.sampling_id) is None
    for w in ro.windows[::17]:
        qp = small.build(w.qp.t, w.qp.state, index=w.qp.index, name=w.qp.name)
        assert np.array_equal(qp.G, w.qp.G) and np.array_equal(qp.h, w.qp.h)


def test_closed_loop_walkqp_keeps_the_zmp_inside_the_rotated_polygons():
    from walkqp.backends.walkqp import make_adapter
    from walkqp.studies.baseline import zmp_violation

    sc = load_scenario("turning-perturbed").replace_run(windows=160)
    ad = make_adapter("guess")
    last: dict = {"out": None, "qp": None}

    def solver(qp):
        out = ad.solve(qp, last["out"], last["qp"])
        last["out"], last["qp"] = out, qp
        return StepResult(out.x, out.status, np.asarray(out.working_set), out.reason)

    ro = rollout(sc, solver)
    assert ro.ok, ro.message
    t = np.asarray(ro.trajectory["t"])
    z = np.column_stack([ro.trajectory["zmp_x"], ro.trajectory["zmp_y"]])
    # row i > 0 is the ZMP after the control applied at t_{i-1}: inside the polygon of (t_{i-1}, t_i]
    assert zmp_violation(ro.timeline, t[1:], z[1:]).max() <= 1e-9
    # the push at recorded window 132 happened, mid-turn
    heading = ro.timeline.phase_at(float(t[sc.settle_windows + 132])).polygon.heading
    assert 0.3 < heading < 1.3


def test_preview_baseline_and_export_run_on_the_turning_plan(tmp_path):
    from walkqp.studies.baseline import preview_baseline

    sc = load_scenario("turning").replace_run(windows=60)
    res = preview_baseline(sc)
    assert [r.controller for r in res.rows] == ["preview", "lmpc"]
    assert res.rows[1].max_zmp_violation_m <= 1e-9
    assert (
        main(
            [
                "export",
                "--scenario",
                str(ROOT / "scenarios" / "turning.toml"),
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    fs = pd.read_csv(tmp_path / "turning.footsteps.csv")
    assert fs["yaw"].max() == pytest.approx(math.pi / 2)


def test_walk_figure_draws_turned_footprints_and_planned_outlines(tmp_path):
    from walkqp.report.figures.walk import _footprints, fig_walk_plane

    fs = pd.DataFrame(
        {"index": [0, 1], "side": ["left", "right"], "x": [0.0, 0.3], "y": [0.1, -0.1],
         "yaw": [0.0, math.pi / 2], "t_start": [0.0, 0.0]}
    )  # fmt: skip
    quads = _footprints(fs, 0.2, 0.1)
    # the turned foot is 0.1 wide along x and 0.2 long along y
    assert np.ptp(quads[1][:, 0]) == pytest.approx(0.1) and np.ptp(quads[1][:, 1]) == pytest.approx(
        0.2
    )
    legacy = _footprints(fs.drop(columns="yaw"), 0.2, 0.1)  # older tables: no yaw column
    assert np.ptp(legacy[1][:, 0]) == pytest.approx(0.2)
    traj = pd.DataFrame({"t": [0.0, 1.0], "com_x": [0.0, 0.3], "com_y": [0.0, 0.0],
                         "zmp_x": [0.0, 0.3], "zmp_y": [0.0, 0.0]})  # fmt: skip
    planned = fs.assign(x=fs["x"] + 0.05)
    out = fig_walk_plane(fs, traj, 0.2, 0.1, tmp_path / "w.png", planned=planned, title="t")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_replace_of_footsteps_keeps_yaw_default():
    sc = load_scenario("nominal")
    g = dataclasses.replace(sc.gait, n_steps=3)
    assert all(f.yaw == 0.0 for f in g.landings())


def test_a_push_too_strong_for_the_turn_is_detected_as_a_fall_from_the_rotated_polygon():
    text = (ROOT / "scenarios" / "turning-perturbed.toml").read_text()
    text = text.replace("velocity = [0.0, 0.04]", "velocity = [0.5, 0.5]")
    sc = parse_scenario(tomllib.loads(text), "strong.toml")
    ro = rollout(sc)
    assert ro.status == "fall" and ro.windows[-1].status == "fall"
    # the CoM left the rotated support polygon of that instant by more than fall_distance
    t = ro.windows[-1].qp.t + sc.sampling.control_dt
    poly = ro.timeline.phase_at(t).polygon
    assert abs(poly.heading) > 0.1  # a turned support
    assert 132 < len(ro.windows) < sc.run.windows


def test_the_walk_figure_draws_the_first_plan_of_each_free_step():
    """A free-step footsteps table gives each step's first plan; a fixed plan has none."""
    import pandas as pd

    from walkqp.report.scenario import first_plans

    table = pd.DataFrame(
        {
            "index": [0, 1, 2],
            "side": ["right", "left", "left"],
            "x": [0.0, 0.0, 0.19],
            "y": [-0.1, 0.1, 0.1],
            "yaw": [0.0, 0.0, 0.0],
            "planned_x": [None, None, 0.12],
            "planned_y": [None, None, 0.1],
        }
    )
    plans = first_plans(table)
    assert plans is not None and plans["index"].tolist() == [2]
    assert plans[["x", "y"]].to_numpy().tolist() == [[0.12, 0.1]]
    assert first_plans(table.drop(columns=["planned_x", "planned_y"])) is None
