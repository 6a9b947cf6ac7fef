"""The on-line window update: templates instead of per-field set-up, one product for h and q.

:meth:`walkqp.mpc.window.WindowBuilder.build` makes each window from its
frame's :class:`walkqp.mpc.lazy.Template` (the shared fields set once) and
``[h, q] = [x_hat.ravel(), 1] @ hq``.  The window must be the object
``WindowQP.__init__`` makes from the same values, own its per-window arrays,
and read its dense G (lazy or not) as a fresh array.
"""

from __future__ import annotations

import copy
import dataclasses
import pickle

import numpy as np
import pytest

from walkqp.mpc.lazy import Deferred, DenseField, Template, is_built
from walkqp.mpc.qp import WindowLayout, WindowQP
from walkqp.mpc.structure import WindowStructure

QP_FIELDS = [f.name for f in dataclasses.fields(WindowQP)]
ST_FIELDS = [f.name for f in dataclasses.fields(WindowStructure)]


@pytest.mark.parametrize("name", ["nominal", "variable", "fast"])
def test_a_window_is_what_init_makes_of_the_same_values(rollouts, name):
    ro = rollouts(name)
    for w in ro.windows[::17]:
        for lazy in (False, True):
            qp = ro.builder.rebuild(w.qp, lazy_G=lazy)
            assert type(qp) is WindowQP and type(qp.structure) is WindowStructure
            assert sorted(vars(qp)) == sorted(QP_FIELDS)
            assert sorted(vars(qp.structure)) == sorted(ST_FIELDS)
            ref = WindowQP(**{n: vars(qp)[n] for n in QP_FIELDS})
            assert all(vars(ref)[n] is vars(qp)[n] for n in QP_FIELDS)
            st = qp.structure
            ref_st = WindowStructure(**{n: getattr(st, n) for n in ST_FIELDS})
            assert all(getattr(ref_st, n) is getattr(st, n) for n in ST_FIELDS)
            assert is_built(qp, "G") != lazy
            # the values of the window it was rebuilt from
            assert qp.layout is w.qp.layout and qp.P is w.qp.P and qp.A is w.qp.A
            assert qp.index == w.qp.index and qp.t == w.qp.t and qp.name == w.qp.name
            assert qp.sampling_id == w.qp.sampling_id and qp.precomputed is w.qp.precomputed
            assert np.array_equal(qp.state, w.qp.state) and st.state is qp.state
            assert np.array_equal(st.Z0, w.qp.structure.Z0)
            with pytest.raises(dataclasses.FrozenInstanceError):
                qp.h = qp.h  # type: ignore[misc]
            with pytest.raises(dataclasses.FrozenInstanceError):
                st.state = st.state  # type: ignore[misc]


def test_every_window_owns_its_arrays_and_reads_a_fresh_G(rollouts):
    ro = rollouts("fast")
    b = ro.builder
    src = next(w.qp for w in ro.windows if w.qp.layout.n_fixed)
    a, c, e = b.rebuild(src), b.rebuild(src, lazy_G=True), b.rebuild(src, lazy_G=True)
    # the lazy windows of one frame share its Deferred, and each read builds a new G
    assert isinstance(vars(c)["G"], Deferred) and vars(c)["G"] is vars(e)["G"]
    assert c.G is not e.G and not np.shares_memory(c.G, e.G) and np.array_equal(c.G, a.G)
    for x, y in ((a, c), (a, src), (c, e)):
        for f in ("q", "h", "b", "state", "G"):
            assert not np.shares_memory(getattr(x, f), getattr(y, f)), f
    assert not np.shares_memory(a.h, a.q)  # two parts of one product, disjoint
    q0, h0 = a.q.copy(), c.h.copy()
    a.h[:] += 1.0
    a.state[0, 0] += 1.0
    assert np.array_equal(a.q, q0) and np.array_equal(c.h, h0)
    assert np.array_equal(c.state, src.state) and np.array_equal(b.rebuild(src).h, h0)
    # a window travels as arrays: its G built, its h and q their own
    back = pickle.loads(pickle.dumps(e))
    assert np.array_equal(back.G, a.G) and np.array_equal(back.q, q0)
    assert np.array_equal(back.h, e.h) and not np.shares_memory(back.h, back.q)
    # windows that share the frame's Deferred travel with a G each, and stay unbuilt
    c, e = b.rebuild(src, lazy_G=True), b.rebuild(src, lazy_G=True)
    for c2, e2 in (pickle.loads(pickle.dumps([c, e])), copy.deepcopy([c, e])):
        assert is_built(c2, "G") and is_built(e2, "G") and c2.G is not e2.G
        assert np.array_equal(c2.G, a.G) and np.array_equal(e2.G, a.G)
    assert not is_built(c, "G") and not is_built(e, "G")


def test_h_and_q_are_the_one_product_of_the_frame(rollouts):
    """[x_hat.ravel(), 1] @ hq = [b - h_state x, Qs x_hat^a + q_ref^a] (eq. 10, 12)."""
    ro = rollouts("variable")
    b = ro.builder
    rng = np.random.default_rng(3)
    for w in ro.windows[::29]:
        qp = w.qp
        lay = qp.layout
        f = b.frame(float(lay.sample_times[0] - lay.intervals[0]))
        state = rng.normal(size=(3, 2))
        x = b.build(float(lay.sample_times[0] - lay.intervals[0]), state)
        h = f.offsets - f.h_state @ state.reshape(6)
        q = (state.T @ f.data.Qs.T + f.q_ref).reshape(-1)
        assert np.allclose(x.h, h, rtol=0, atol=1e-13) and np.allclose(x.q, q, rtol=0, atol=1e-13)
        assert x.h.shape == (qp.n_ineq,) and x.q.shape == (qp.n_vars,)
        assert not f.hq.flags.writeable


def test_a_state_of_another_shape_is_refused(rollouts):
    b = rollouts("nominal").builder
    with pytest.raises(ValueError, match=r"\(3, 2\)"):
        b.build(0.0, np.zeros(6))
    with pytest.raises(ValueError, match=r"\(3, 2\)"):
        b.build(0.0, np.zeros((2, 3)))


@dataclasses.dataclass(frozen=True)
class _Plain:
    a: np.ndarray = DenseField()
    b: int = 0
    c: str = "c"


def test_template_instances_equal_init_and_keep_defaults():
    t = Template(_Plain, {"c": "shared"}, ("a",))
    x = t.new({"a": Deferred(lambda: np.arange(3.0))})
    assert type(x) is _Plain and x.b == 0 and x.c == "shared"
    assert not is_built(x, "a") and np.array_equal(x.a, np.arange(3.0)) and is_built(x, "a")
    assert x == _Plain(a=x.a, b=0, c="shared")
    assert dataclasses.replace(x, b=2).b == 2 and pickle.loads(pickle.dumps(x)).c == "shared"


def test_template_refuses_what_init_does_and_new_would_skip():
    names = tuple(f.name for f in dataclasses.fields(WindowLayout))
    with pytest.raises(TypeError, match="__post_init__"):
        Template(WindowLayout, {}, names)  # derived fields are set in __post_init__

    @dataclasses.dataclass(frozen=True)
    class Factory:
        a: list = dataclasses.field(default_factory=list)

    with pytest.raises(TypeError, match="default factory"):
        Template(Factory, {}, ())
    with pytest.raises(TypeError, match="no value"):
        Template(_Plain, {"b": 1}, ())  # a has no default
    with pytest.raises(TypeError, match="shared"):
        Template(_Plain, {"a": 1}, ("a",))  # both shared and varying
    with pytest.raises(TypeError, match="shared"):
        Template(_Plain, {"z": 1}, ("a",))  # not a field


def test_precompute_all_after_a_rollout_keeps_its_frames_and_layouts(rollouts):
    ro = rollouts("variable")
    b = ro.builder
    frames = dict(b._frames)
    b.precompute_all()
    assert all(b._frames[k] is f for k, f in frames.items())
    for w in ro.windows[::31]:
        assert b.rebuild(w.qp).layout is w.qp.layout


def test_without_a_row_table_the_lazy_G_is_the_broadcast_product(rollouts):
    from walkqp.mpc.window import WindowBuilder

    ro = rollouts("fast")
    tl, sch = ro.builder.timeline, ro.builder.scheme
    small = WindowBuilder(
        ro.scenario, tl, type(sch)(sch.config, sch.preview, tl), row_table_limit=0, lazy_G=True
    )
    for w in ro.windows[::41]:
        c = small.rebuild(w.qp)
        assert small.row_table(c.sampling_id) is None and not is_built(c, "G")
        assert np.array_equal(c.G, w.qp.G) and np.array_equal(c.h, w.qp.h)
        assert np.array_equal(c.q, w.qp.q) and (c.b is None) == (w.qp.b is None)
        assert c.b is None or np.array_equal(c.b, w.qp.b)
