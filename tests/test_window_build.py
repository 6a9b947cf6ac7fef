"""The window build: the fast builder against a straightforward reference, and the structure.

The reference below builds eq. (9)-(12) row by row with Python loops over the
samples and edges of the window's polygons, straight from the gait's
:class:`walkqp.mpc.gait.Polygon` objects and the sampling data's Pzu, Pzs, Qs, Qr;
every window of every built-in scenario's reference rollout is rebuilt by the
builder and compared with it.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from walkqp.mpc.closedloop import make_builder, rollout
from walkqp.mpc.qp import WindowLayout
from walkqp.mpc.scenario import load_scenario
from walkqp.mpc.structure import RowTable, WindowStructure, dense_rows
from walkqp.mpc.window import WindowBuilder

SCENARIOS = ["nominal", "perturbed", "variable", "variable-perturbed", "fast"]


def reference_build(b: WindowBuilder, t0, state, *, t_now=None, fixed=None):
    """(P, q, G, h, A, b, layout) of a window, with plain loops (eq. 5, 7, 9-12)."""
    sid, intervals = b.scheme.sequence(t0)
    d = b.data(sid)
    pred = d.pred
    N = len(intervals)
    times = t0 + np.cumsum(np.asarray(intervals, float))
    phases = b.timeline.phases
    phase = [int(b.timeline.phase_index(t)) for t in times]
    first = 0
    if t_now is not None and t_now > t0:
        first = sum(1 for t in times if t < t_now + 1e-9)
    G_rows, h_rows = [], []
    rows_per, row_sample, row_edge, row_polygon = [0] * N, [], [], []
    for k in range(first, N):
        poly = phases[phase[k]].polygon
        rows_per[k] = poly.n_edges
        zx = pred.Pzs[k] @ state[:, 0]
        zy = pred.Pzs[k] @ state[:, 1]
        for j in range(poly.n_edges):
            ax, ay = poly.normals[j]
            G_rows.append(np.concatenate([ax * pred.Pzu[k], ay * pred.Pzu[k]]))
            h_rows.append(poly.offsets[j] - (ax * zx + ay * zy))
            row_sample.append(k)
            row_edge.append(j)
            row_polygon.append(phase[k])
    sref = np.array([phases[p].polygon.centre for p in phase])
    q = np.concatenate([d.Qs @ state[:, a] + d.Qr @ sref[:, a] for a in range(2)])
    A = bb = None
    n_fixed = 0
    if fixed is not None and len(fixed):
        n_fixed = len(fixed)
        A = np.zeros((2 * n_fixed, 2 * N))
        for i in range(n_fixed):
            A[i, i] = 1.0
            A[n_fixed + i, N + i] = 1.0
        bb = np.concatenate([fixed[:, 0], fixed[:, 1]])
    layout = WindowLayout(
        intervals=np.asarray(intervals, float),
        sample_times=times,
        rows_per_sample=np.array(rows_per, int),
        row_sample=np.array(row_sample, int),
        row_edge=np.array(row_edge, int),
        row_polygon=np.array(row_polygon, int),
        sample_phase=tuple(phases[p].kind for p in phase),
        sample_polygon=np.array(phase, int),
        n_fixed=n_fixed,
    )
    G = np.array(G_rows).reshape(len(G_rows), 2 * N)
    return d.H, q, G, np.array(h_rows), A, bb, layout


def window_calls(ro):
    """The build arguments of every recorded window of a rollout (as rollout() made them)."""
    sc = ro.scenario
    dt = sc.sampling.control_dt
    calls = []
    for w in ro.windows:
        qp = w.qp
        n_fixed = qp.layout.n_fixed
        if ro.builder.scheme.substeps > 1:
            t0 = qp.t - n_fixed * dt
            fixed = (
                np.column_stack([qp.b[:n_fixed], qp.b[n_fixed:]]) if n_fixed else np.zeros((0, 2))
            )
            calls.append((t0, qp.state, {"t_now": qp.t, "fixed": fixed}))
        else:
            calls.append((qp.t, qp.state, {}))
    return calls


def assert_layout_equal(a: WindowLayout, b: WindowLayout) -> None:
    for f in ("intervals", "sample_times", "rows_per_sample", "row_sample", "row_edge",
              "row_polygon", "sample_polygon", "row_offsets"):  # fmt: skip
        x, y = getattr(a, f), getattr(b, f)
        assert x.shape == y.shape and np.array_equal(x, y), f
        assert x.dtype.kind == y.dtype.kind, f
    assert a.sample_phase == b.sample_phase
    assert a.n_fixed == b.n_fixed
    assert a.polygon_span == b.polygon_span


def close(x, y, scale=1.0):
    """Equal to 1e-12 relative to the largest entry (most entries are bit-equal)."""
    return x.shape == y.shape and np.max(np.abs(x - y), initial=0.0) <= 1e-12 * max(
        scale, np.max(np.abs(y), initial=0.0)
    )


@pytest.mark.parametrize("name", SCENARIOS)
def test_build_equals_reference_on_every_window(rollouts, name):
    ro = rollouts(name)
    b = make_builder(ro.scenario)
    b.precompute_all()
    calls = window_calls(ro)
    assert len(calls) == ro.scenario.run.windows
    for (t0, state, kw), w in zip(calls, ro.windows, strict=True):
        qp = b.build(t0, state, **kw)
        P, q, G, h, A, bb, layout = reference_build(b, t0, state, **kw)
        assert qp.P is P
        assert np.array_equal(qp.G, G)  # G is exactly the products a_x Pzu_k
        assert close(qp.h, h) and close(qp.q, q)
        assert (qp.A is None) == (A is None)
        if A is not None:
            assert np.array_equal(qp.A, A) and np.array_equal(qp.b, bb)
        assert_layout_equal(qp.layout, layout)
        # and the same window as the reference rollout's own builder made
        assert np.array_equal(qp.G, w.qp.G) and np.array_equal(qp.h, w.qp.h)
        assert np.array_equal(qp.q, w.qp.q)
        assert qp.sampling_id == w.qp.sampling_id


@pytest.mark.parametrize("name", SCENARIOS)
def test_structure_identities_on_every_window(rollouts, name):
    """G U = nx (Pzu Ux)_k + ny (Pzu Uy)_k and h = b - nx Z0x_k - ny Z0y_k."""
    ro = rollouts(name)
    rng = np.random.default_rng(7)
    for w in ro.windows:
        qp = w.qp
        s = qp.structure
        assert isinstance(s, WindowStructure)
        N = qp.layout.n_samples
        assert s.N == N and s.m == qp.n_ineq
        assert np.array_equal(s.row_sample, qp.layout.row_sample)
        assert np.allclose(np.linalg.norm(s.normals, axis=1), 1.0, atol=1e-12)
        assert np.array_equal(np.triu(s.Pzu, 1), np.zeros((N, N)))  # lower triangular
        assert np.array_equal(s.Z0, qp.precomputed.pred.Pzs @ qp.state)
        assert np.array_equal(s.dense_G(), qp.G)
        rows = rng.choice(qp.n_ineq, size=min(7, qp.n_ineq), replace=False)
        assert np.array_equal(s.G_rows(rows), qp.G[rows])
        assert close(s.h(), qp.h)
        for U in (w.x, rng.normal(size=2 * N)):
            gu = qp.G @ U
            assert close(s.GU(U), gu, np.max(np.abs(qp.G)) * np.max(np.abs(U)))
            assert close(s.slack(U), qp.h - gu, np.max(np.abs(qp.h)) + np.max(np.abs(gu)))
        # the ZMP of the solution is inside its polygons: slack >= 0 up to the solver tolerance
        assert s.slack(w.x).min() >= -1e-8


def test_precompute_all_builds_every_sequence_before_the_rollout():
    sc = load_scenario("variable")
    b = make_builder(sc)
    n = b.precompute_all()
    assert n == b.scheme.n_sequences >= 40  # at least the circular pattern of III-E.2
    assert set(b._tables) == set(range(n))
    n_patterns = len(b._patterns)
    ro = rollout(sc, builder=b)
    # the rollout met no new sequence and no new row pattern
    assert ro.ok and b.n_precomputed == n and len(b._patterns) == n_patterns
    # the same ids as a scheme that meets the windows one by one
    fresh = make_builder(sc).scheme
    settle = sc.settle_windows
    ids = [fresh.sequence(t0)[0] for t0, _ in b.window_times()]
    assert [w.qp.sampling_id for w in ro.windows] == ids[settle:]
    assert fresh.n_sequences == n
    assert len(b.window_times()) == sc.settle_windows + sc.run.windows


def test_fast_grid_starts_follow_the_substeps():
    sc = load_scenario("fast")
    b = make_builder(sc)
    g = b.window_times()
    dt = sc.sampling.control_dt
    assert b.scheme.substeps == 4
    t0 = [a for a, _ in g[:8]]
    assert t0 == pytest.approx([0.0, 0.0, 0.0, 0.0, 4 * dt, 4 * dt, 4 * dt, 4 * dt], abs=1e-15)
    assert [t for _, t in g[:8]] == pytest.approx(dt * np.arange(8), abs=1e-15)
    assert b.precompute_all() == 1


def test_row_table_is_the_broadcast_product_and_the_limit_falls_back(rollouts):
    ro = rollouts("perturbed")
    tl, sch = ro.builder.timeline, ro.builder.scheme
    small = WindowBuilder(
        ro.scenario, tl, type(sch)(sch.config, sch.preview, tl), row_table_limit=0
    )
    big = make_builder(ro.scenario)
    for t0, state, kw in window_calls(ro)[::37]:
        a, c = small.build(t0, state, **kw), big.build(t0, state, **kw)
        assert small.row_table(a.sampling_id) is None
        assert isinstance(big.row_table(c.sampling_id), RowTable)
        assert np.array_equal(a.G, c.G) and np.array_equal(a.h, c.h) and np.array_equal(a.q, c.q)
    d = big.data(0)
    e = big.edges
    tab = big.row_table(0)
    k = np.arange(d.N)
    for s in range(e.unique_normals.shape[0]):
        ids = np.full(d.N, s)
        assert np.array_equal(tab.gather(ids, k), dense_rows(e.unique_normals[ids], d.pred.Pzu, k))


def test_edge_table_normals_are_the_polygons(rollouts):
    b = rollouts("nominal").builder
    e = b.edges
    assert np.array_equal(e.unique_normals[e.normal_id], e.normals)
    for p, ph in enumerate(b.timeline.phases):
        rows = slice(e.start[p], e.start[p] + e.count[p])
        assert np.array_equal(e.normals[rows], ph.polygon.normals)
        assert np.array_equal(e.offsets[rows], ph.polygon.offsets)
        assert e.kinds[p] == ph.kind
    # distinct normals are few: the gait repeats its polygons' shapes
    assert e.unique_normals.shape[0] < e.normals.shape[0] / 4


def test_window_with_structure_pickles_and_keeps_its_matrices(rollouts):
    qp = rollouts("fast").windows[5].qp
    back = pickle.loads(pickle.dumps(qp))
    for f in ("P", "q", "G", "h", "A", "b"):
        assert np.array_equal(getattr(back, f), getattr(qp, f))
    assert np.array_equal(
        back.structure.GU(np.ones(qp.n_vars)), qp.structure.GU(np.ones(qp.n_vars))
    )


def test_isolated_worker_gets_the_dense_window_and_a_light_structure(rollouts):
    import dataclasses

    from walkqp.backends import isolation, make_adapter
    from walkqp.backends.isolation import IsolatedAdapter

    wins = [w.qp for w in rollouts("nominal").windows[:3]]
    enc = isolation._Worker.encode(
        type("W", (), {"sent_windows": [], "sent_pre": None, "next_token": 0})(), wins[0]
    )
    sent = enc[2]
    st = wins[0].structure
    # the structure travels without the (N, N) matrices the sampling data brings
    assert sent.structure is not None and sent.structure.Pzu is None and sent.structure.Pzs is None
    assert np.array_equal(sent.structure.row_sample, st.row_sample)
    assert np.array_equal(sent.structure.normals, st.normals)
    assert np.array_equal(sent.h, wins[0].h)
    # nor does G, the structure's product, which the worker rebuilds (the same floats)
    assert isinstance(sent.__dict__["G"], str) and isolation.g_from_structure(wins[0], st)
    assert np.array_equal(st.dense_G(), wins[0].G)
    # a window whose G is not the structure's (edited by hand) sends its own G
    edited = dataclasses.replace(wins[1], G=wins[1].G * 1.5, h=wins[1].h * 1.5)
    assert not isolation.g_from_structure(edited, edited.structure)
    enc = isolation._Worker.encode(
        type("W", (), {"sent_windows": [], "sent_pre": None, "next_token": 0})(), edited
    )
    assert np.array_equal(enc[2].G, edited.G)
    local = make_adapter("quadprog", "cold")
    with IsolatedAdapter("quadprog", "cold", time_limit=5.0) as ad:
        for qp in [*wins, edited]:
            out = ad.solve(qp, None, None)
            assert out.found
            np.testing.assert_allclose(out.x, local.solve(qp, None, None).x, atol=1e-12)
    # every built-in window's G is its structure's product, bit for bit
    for name in ("nominal", "variable", "fast"):
        for w in rollouts(name).windows:
            assert isolation.g_from_structure(w.qp, w.qp.structure), (name, w.qp.index)


def test_lazy_G_is_built_on_first_read_and_travels_built(rollouts):
    import copy
    import dataclasses

    from walkqp.mpc.lazy import is_built

    ro = rollouts("fast")
    eager = make_builder(ro.scenario)
    lazy = make_builder(ro.scenario)
    lazy.lazy_G = True
    for t0, state, kw in window_calls(ro)[:9]:
        a, c = eager.build(t0, state, **kw), lazy.build(t0, state, **kw)
        assert is_built(a, "G") and not is_built(c, "G")
        assert c.n_ineq == a.n_ineq and not is_built(c, "G")  # sizes do not build it
        # a pickle and a copy carry the built array and leave the window's own unbuilt
        for other in (pickle.loads(pickle.dumps(c)), copy.deepcopy(c)):
            assert is_built(other, "G") and np.array_equal(other.G, a.G)
        assert not is_built(c, "G")
        # dataclasses.replace reads the field: it builds it (once) and shares it
        other = dataclasses.replace(c, name="x")
        assert is_built(c, "G") and other.G is c.G
        G = c.G
        assert is_built(c, "G") and c.G is G and np.array_equal(G, a.G)
        with pytest.raises(dataclasses.FrozenInstanceError):
            c.G = G


def test_a_window_time_rebuilt_shares_its_frame_and_only_redoes_the_state_products(rollouts):
    ro = rollouts("fast")
    b = make_builder(ro.scenario)
    t0, state, kw = window_calls(ro)[41]
    a = b.build(t0, state, **kw)
    other = state + 0.01
    c = b.build(t0, other, **kw)
    assert c.layout is a.layout and c.structure.offsets is a.structure.offsets
    assert not a.layout.row_sample.flags.writeable and not a.structure.normals.flags.writeable
    assert np.array_equal(c.G, a.G) and c.G is not a.G  # a fresh G for every window
    P, q, G, h, *_ = reference_build(b, t0, other, **kw)
    assert close(c.h, h) and close(c.q, q) and not np.allclose(c.h, a.h)
    assert np.array_equal(c.structure.Z0, b.data(c.sampling_id).pred.Pzs @ other)
