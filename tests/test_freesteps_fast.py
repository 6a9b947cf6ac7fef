"""The fast free-step build and the structured guess solve (walkqp.solver.freestruct).

The build is compared with the straightforward per-sample construction it
replaced (:func:`reference_build`, kept here as written before), the solve
with the dense Python method on the same windows.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np
import pytest

from walkqp.backends.walkqp import make_adapter
from walkqp.mpc.closedloop import rollout
from walkqp.mpc.footplan import Foot, rotation
from walkqp.mpc.freesteps import ROW_STEP, ROW_ZMP, FreeStepBuilder, small_hull
from walkqp.mpc.lazy import is_built
from walkqp.mpc.qp import WindowLayout, WindowQP
from walkqp.mpc.scenario import load_scenario


def reference_build(
    self: FreeStepBuilder,
    t0: float,
    state: np.ndarray,
    placed: Mapping[int, Foot] | None = None,
    *,
    index: int = 0,
    name: str = "",
    **_ignored: object,
) -> WindowQP:
    """The window at ``t0`` from ``state`` (3, 2) with the feet ``placed`` on the ground.

    ``placed`` defaults to the two initial feet.  Rows and objective as in
    the module docstring.
    """
    plan = self.plan
    placed = plan.initial_feet() if placed is None else dict(placed)
    state = np.array(state, dtype=float)
    if state.shape != (3, 2):
        raise ValueError(f"state: shape {state.shape}, expected (3, 2)")
    pat = self.pattern(t0, frozenset(placed))
    d, fd = pat.data, pat.free_data
    pred, N = d.pred, d.N
    free, phases = pat.free, plan.timeline.phases
    m = len(free)
    var = {f: j for j, f in enumerate(free)}
    n = 2 * N + 2 * m
    ref = np.zeros((N, 2))
    # per sample: normals, offsets (about the origin for placed polygons, about
    # the foot centre for a free foot) and the free step of the polygon (-1)
    A_l, b_l, v_l, poly_l = [], [], [], []
    for k, (poly, rf, other) in enumerate(pat.supports):
        if rf >= 0 and rf not in var:
            ref[k] = placed[rf].position
        elif rf < 0:  # the initial double support: the middle of the two feet
            ph = phases[int(pat.phase[k])]
            ref[k] = (placed[ph.feet[0]].position + placed[ph.feet[1]].position) / 2
        if poly == -1:
            pg = plan.hull(placed[other], placed[max(phases[int(pat.phase[k])].feet)])
            a, b, j = pg.normals, pg.offsets, -1
        elif poly in placed:
            f = placed[poly]
            a = plan.foot.normals @ rotation(f.yaw).T
            a, b, j = a, plan.foot.offsets + a @ f.position, -1
        else:
            a, b, j = plan.foot.normals @ rotation(plan.yaw(poly)).T, plan.foot.offsets, var[poly]
        A_l.append(a)
        b_l.append(b)
        v_l.append(j)
        poly_l.append(poly)
    per_sample = np.array([a.shape[0] for a in A_l], dtype=int)
    row_sample = np.repeat(np.arange(N), per_sample)
    normals = np.vstack(A_l)
    m_z = row_sample.shape[0]
    G_z = np.zeros((m_z, n))
    G_z[:, :N] = normals[:, :1] * pred.Pzu[row_sample]
    G_z[:, N : 2 * N] = normals[:, 1:] * pred.Pzu[row_sample]
    row_var = np.repeat(np.array(v_l, dtype=int), per_sample)
    fr = np.flatnonzero(row_var >= 0)
    G_z[fr, 2 * N + row_var[fr]] = -normals[fr, 0]
    G_z[fr, 2 * N + m + row_var[fr]] = -normals[fr, 1]
    Z0 = pred.Pzs @ state  # (N, 2)
    h_z = np.concatenate(b_l) - np.einsum("ij,ij->i", normals, Z0[row_sample])
    offsets = np.concatenate(([0], np.cumsum(per_sample)[:-1]))
    row_edge = np.arange(m_z) - offsets[row_sample]
    # kinematic rows, step by step
    k_rows, k_h, k_n, k_sample, k_foot, k_edge = [], [], [], [], [], []
    for j, f in enumerate(free):
        p = plan.prev_of[f]
        K = plan.reach[plan.side[f]]
        a = K.normals @ rotation(placed[p].yaw if p in placed else plan.yaw(p)).T
        c = a.shape[0]
        g = np.zeros((c, n))
        g[:, 2 * N + j] = a[:, 0]
        g[:, 2 * N + m + j] = a[:, 1]
        hk = K.offsets.copy()
        if p in placed:
            hk = hk + a @ placed[p].position
        elif p in var:
            g[:, 2 * N + var[p]] -= a[:, 0]
            g[:, 2 * N + m + var[p]] -= a[:, 1]
        else:
            raise ValueError(f"{name}: foot {f} steps from foot {p}, neither placed nor free")
        k_rows.append(g)
        k_h.append(hk)
        k_n.append(a)
        k_sample += [int(np.argmax(fd.select[:, j]))] * c
        k_foot += [f] * c
        k_edge += list(range(c))
    G = np.vstack([G_z, *k_rows])
    h = np.concatenate([h_z, *k_h])
    # gradient (module docstring)
    q = np.zeros(n)
    a_, b_ = fd.alpha, fd.beta
    ev = pred.Pvs @ state - pat.vref
    ez = Z0 - ref
    qU = a_ * pred.Pvu.T @ ev + b_ * pred.Pzu.T @ ez  # (N, 2)
    qF = -b_ * fd.select.T @ ez  # (m, 2)
    q[:N], q[N : 2 * N] = qU[:, 0], qU[:, 1]
    q[2 * N : 2 * N + m], q[2 * N + m :] = qF[:, 0], qF[:, 1]
    n_k = len(k_sample)
    placed_arr = np.array(
        [[f.id, f.x, f.y, f.yaw] for f in sorted(placed.values(), key=lambda f: f.id)]
    )
    layout = WindowLayout(
        intervals=d.intervals,
        sample_times=pat.times,
        rows_per_sample=per_sample,
        row_sample=np.concatenate([row_sample, np.asarray(k_sample, dtype=int)]),
        row_edge=np.concatenate([row_edge, np.asarray(k_edge, dtype=int)]),
        row_polygon=np.concatenate([pat.phase[row_sample], -np.ones(n_k, dtype=int)]),
        sample_phase=pat.kinds,
        sample_polygon=pat.phase,
        n_fixed=0,
        row_kind=np.concatenate(
            [np.full(m_z, ROW_ZMP, dtype=int), np.full(n_k, ROW_STEP, dtype=int)]
        ),
        row_foot=np.concatenate(
            [np.repeat(np.array(poly_l, dtype=int), per_sample), np.asarray(k_foot, dtype=int)]
        ),
        row_normal=np.vstack([normals, *k_n]),
        step_foot=tuple(free),
        placed=placed_arr,
        row_offsets=offsets.astype(int),
    )
    return WindowQP(
        P=fd.H,
        q=q,
        G=G,
        h=h,
        A=None,
        b=None,
        layout=layout,
        index=index,
        t=float(t0),
        state=state,
        sampling_id=fd.sampling_id,
        precomputed=fd,
        geometry=plan,
        name=name,
        structure=None,
    )


@pytest.fixture(scope="module", params=["free-steps", "free-steps-perturbed"])
def reference(request):
    """The quadprog closed loop of a built-in free-step scenario (every window)."""
    return rollout(load_scenario(request.param))


_LAYOUT = (
    "intervals", "sample_times", "rows_per_sample", "row_sample", "row_edge", "row_polygon",
    "sample_polygon", "row_kind", "row_foot", "row_normal", "placed", "row_offsets",
)  # fmt: skip


def _same_window(a: WindowQP, b: WindowQP) -> None:
    """P, G and the layout the same numbers; q and h (sums of products, which the
    compiled pass adds in another order than BLAS) the same to rounding."""
    for f in ("P", "G"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), (a.name, f)
    for f in ("q", "h"):
        u, v = getattr(a, f), getattr(b, f)
        assert u.shape == v.shape, (a.name, f)
        assert np.max(np.abs(u - v)) <= 1e-13 * max(1.0, float(np.max(np.abs(v)))), (a.name, f)
    for f in _LAYOUT:
        assert np.array_equal(getattr(a.layout, f), getattr(b.layout, f)), (a.name, f)
    la, lb = a.layout, b.layout
    assert la.sample_phase == lb.sample_phase and la.step_foot == lb.step_foot
    assert la.polygon_span == lb.polygon_span and la.n_fixed == lb.n_fixed
    assert a.precomputed is b.precomputed


def test_fast_build_is_the_per_sample_build_on_every_window(reference):
    b = reference.builder
    for w in reference.windows:
        qp = w.qp
        placed = b.placed_of(qp)
        new = b.build(qp.t, qp.state, placed, index=qp.index, name=qp.name)
        old = reference_build(b, qp.t, qp.state, placed, index=qp.index, name=qp.name)
        _same_window(new, old)
        _same_window(new, qp)


def test_fast_build_with_turned_feet_and_hulls(reference):
    """Placed feet with yaws off the plan and hulls of turned feet: still the same rows."""
    b = reference.builder
    rng = np.random.default_rng(3)
    n_hull = 0
    for w in reference.windows[::7]:
        qp = w.qp
        placed = {
            f: Foot(p.id, p.side, p.x + rng.normal(0, 0.02), p.y + rng.normal(0, 0.02),
                    p.yaw + rng.normal(0, 0.3))
            for f, p in b.placed_of(qp).items()
        }  # fmt: skip
        state = qp.state + rng.normal(0, 0.05, size=(3, 2))
        new = b.build(qp.t, state, placed)
        _same_window(new, reference_build(b, qp.t, state, placed))
        n_hull += int(np.any(new.layout.row_foot == -1))
    assert n_hull >= 2


def test_small_hull_is_polygon_from_points():
    rng = np.random.default_rng(0)
    from walkqp.mpc.gait import polygon_from_points

    for _ in range(200):
        pts = rng.normal(size=(8, 2))
        c = pts.mean(axis=0)
        a, b = small_hull(pts, c), polygon_from_points(pts, c)
        for f in ("normals", "offsets", "vertices", "centre"):
            assert np.array_equal(getattr(a, f), getattr(b, f)), f


def test_lazy_G_is_formed_on_first_read_and_equals_the_dense_one(reference):
    b = reference.builder
    qp = reference.windows[40].qp
    lazy = b.rebuild(qp, lazy_G=True)
    assert not is_built(lazy, "G")
    assert np.array_equal(lazy.h, qp.h) and np.array_equal(lazy.q, qp.q)
    assert np.array_equal(lazy.G, qp.G) and is_built(lazy, "G")
    assert is_built(b.rebuild(qp), "G")


def test_build_caches_nothing_that_depends_on_the_feet(reference):
    """Two builds of one window with feet moved between them: the second sees the move."""
    b = reference.builder
    w = next(w for w in reference.windows if np.any(w.qp.layout.row_foot == -1))
    placed = b.placed_of(w.qp)
    first = b.build(w.qp.t, w.qp.state, placed)
    moved = {f: Foot(p.id, p.side, p.x + 0.01, p.y, p.yaw) for f, p in placed.items()}
    second = b.build(w.qp.t, w.qp.state, moved)
    assert not np.array_equal(first.h, second.h)
    _same_window(second, reference_build(b, w.qp.t, w.qp.state, moved))


def _replay(ad, windows):
    prev = prev_qp = None
    out = []
    for w in windows:
        o = ad.solve(w.qp, prev, prev_qp)
        out.append(o)
        prev, prev_qp = o, w.qp
    return out


@pytest.mark.parametrize("variant", ["guess", "oracle", "floor"])
def test_structured_solve_is_the_dense_method(reference, variant):
    """Same x (1e-10), multipliers and working set as the dense Python method, on every
    window; the accuracy of the refined dense answer (KKT residuals, duality gap < 1e-9)."""
    from walkqp.bench.metrics import evaluate

    fast = _replay(make_adapter(variant), reference.windows)
    dense = _replay(make_adapter(variant, {"free_structured": False}), reference.windows)
    for w, a, b in zip(reference.windows, fast, dense, strict=True):
        name = w.qp.name
        assert a.status == b.status == "optimal", (name, a.status, b.status)
        assert np.max(np.abs(a.x - b.x)) <= 1e-10, name
        assert np.array_equal(np.sort(a.working_set), np.sort(b.working_set)), name
        assert (a.iterations, a.active_set_changes) == (b.iterations, b.active_set_changes)
        scale = max(1.0, float(np.max(np.abs(b.z))))
        assert np.max(np.abs(a.z - b.z)) <= 1e-7 * scale, name
        m = evaluate(w.qp, a, reference_x=w.x, settings_profile="high_accuracy")
        assert m.success and m.duality_gap < 1e-9, (name, m)


def test_kernel_takes_windows_from_a_pipe_and_from_this_process(reference):
    """The kernel's two signatures (layout arrays read-only as built here, writable after a
    pipe) and a mix of both give the same answer, and nothing is compiled in the call."""
    import pickle

    from walkqp.solver.freestruct import OPTIMAL, _free_first, solve_free_working_set

    w = reference.windows[120]
    qp = w.qp
    assert not qp.layout.row_kind.flags.writeable  # built in this process
    piped = pickle.loads(pickle.dumps(qp))
    assert piped.layout.row_kind.flags.writeable
    mixed = pickle.loads(pickle.dumps(qp))
    mixed.layout.row_foot.flags.writeable = False
    before = len(_free_first.overloads)
    act = np.sort(np.asarray(w.active, dtype=np.intp))
    answers = [solve_free_working_set(q, act) for q in (qp, piped, mixed)]
    assert len(_free_first.overloads) == before == 2
    # a strided or list working set is made contiguous, not refused by the signatures
    answers.append(solve_free_working_set(qp, np.repeat(act, 2)[::2]))
    answers.append(solve_free_working_set(qp, act.tolist()))
    for a in answers:
        assert a.code == OPTIMAL
        assert np.array_equal(a.x, answers[0].x) and np.array_equal(a.lam, answers[0].lam)


def test_guess_on_lazy_windows_never_forms_G(reference):
    """walkqp's path: a window built with lazy_G is solved without its dense G when the
    guess is optimal (the structured kernel reads the layout), with the same answer."""
    b = reference.builder
    ad = make_adapter("guess")
    prev = prev_qp = None
    formed = 0
    for w in reference.windows[:80]:
        qp = b.rebuild(w.qp, lazy_G=True)
        out = ad.solve(qp, prev, prev_qp)
        assert out.found and np.max(np.abs(out.x - w.x)) <= 1e-8, qp.name
        formed += is_built(qp, "G")
        prev, prev_qp = out, qp
    assert formed <= 2  # the first window (no previous set: the cold dense method)


def test_kernel_verdicts_on_wrong_sets(reference):
    """A missing active row: x_W infeasible; an extra inactive row: a negative
    multiplier or infeasible; the optimal set: optimal; each as first_iteration says."""
    from walkqp.solver import first_iteration
    from walkqp.solver.freestruct import INFEASIBLE, NEGATIVE, OPTIMAL, solve_free_working_set

    seen = set()
    for w in reference.windows[5::25]:
        qp, act = w.qp, np.sort(np.asarray(w.active, dtype=np.intp))
        assert solve_free_working_set(qp, act).code == OPTIMAL
        slack = qp.h - qp.G @ w.x
        slack[act] = np.inf
        near = np.argsort(slack)[:4]  # the inactive rows closest to active
        for W in (act[1:], *(np.union1d(act, [int(r)]) for r in near)):
            fs = solve_free_working_set(qp, W)
            res, start = first_iteration(
                qp.q, qp.G, qp.h, working_set=W, hess_inv=qp.precomputed.Hinv
            )
            assert fs.code != OPTIMAL and res is None
            assert (fs.code == NEGATIVE) == (start is not None), qp.name
            if start is not None:
                assert np.max(np.abs(fs.x - start)) <= 1e-9
            seen.add(fs.code)
    assert seen == {INFEASIBLE, NEGATIVE}


def test_wrong_guess_falls_back_to_the_dense_method(reference):
    """A previous working set missing a row: the guess is not optimal, the structured
    kernel hands over to the dense method, which still reaches the reference."""
    ad = make_adapter("guess")
    n_changed = 0
    for i in range(10, len(reference.windows), 37):
        w0, w1 = reference.windows[i - 1], reference.windows[i]
        prev = ad.solve(w0.qp, None, None)
        bad = dataclasses.replace(prev, working_set=prev.working_set[1:])
        out = ad.solve(w1.qp, bad, w0.qp)
        assert out.found and np.max(np.abs(out.x - w1.x)) <= 1e-8, w1.qp.name
        assert set(out.working_set.tolist()) == set(w1.active.tolist())
        n_changed += out.active_set_changes > 0
    assert n_changed >= 3


def test_row_description_gives_G_x(reference):
    """The rows as the kernel reads them (ZMP flag, normal, sample, steps j+ / j-) give
    the dense G's products at any x."""
    from walkqp.solver.freestruct import free_rows, row_products

    rng = np.random.default_rng(5)
    for w in reference.windows[::11]:
        x = rng.normal(size=w.qp.n_vars)
        gx = w.qp.G @ x
        assert np.max(np.abs(row_products(w.qp, free_rows(w.qp), x) - gx)) <= 1e-12 * max(
            1.0, float(np.max(np.abs(gx)))
        )
