import numpy as np
import pytest

from walkqp.mpc.sampling import SamplingError, finest_first


def test_constant_windows_have_150_variables_and_the_316_row_window(rollouts):
    ro = rollouts("nominal")
    assert {w.qp.n_vars for w in ro.windows} == {150}
    found = 0
    for w in ro.windows:
        lay = w.qp.layout
        n_ds = sum(1 for ph in lay.sample_phase if ph == "double")
        assert w.qp.n_ineq == int(lay.rows_per_sample.sum()) == 4 * (75 - n_ds) + 6 * n_ds
        if n_ds == 8:
            found += 1
            assert w.qp.n_ineq == 316 == 67 * 4 + 8 * 6
    assert found > 0


def test_variable_sampling_pattern(rollouts):
    ro = rollouts("variable")
    seqs = []
    for w in ro.windows:
        qp = w.qp
        assert qp.n_vars == 64
        T = np.round(qp.layout.intervals * 1000).astype(int)
        assert len(T) == 32 and set(T) <= {20, 40, 60} and T.sum() == 1500
        # c2: no support change strictly inside an interval
        starts = qp.layout.sample_times - qp.layout.intervals
        for ch in ro.timeline.change_times(qp.t, qp.t + 1.5):
            assert np.any(np.isclose(qp.layout.sample_times, ch))
            assert not np.any((starts + 1e-9 < ch) & (ch < qp.layout.sample_times - 1e-9))
        seqs.append(tuple(T))
    distinct = list(dict.fromkeys(seqs))
    assert len(distinct) == 40
    # c1: a circular pattern of period 40 windows (0.8 s / 20 ms)
    assert all(seqs[i] == seqs[i + 40] for i in range(len(seqs) - 40))
    assert len(set(seqs[:40])) == 40


def test_finest_first_respects_segments_and_count():
    seq = finest_first((35, 5, 35), 32, (1, 2, 3))
    assert len(seq) == 32 and sum(seq) == 75
    cum = np.cumsum(seq)
    assert 35 in cum and 40 in cum
    assert seq[0] == 1
    with pytest.raises(SamplingError):
        finest_first((75,), 10, (1, 2, 3))


def test_fast_sampling_keeps_n_and_hessian_and_fixes_applied_jerks(rollouts):
    ro = rollouts("fast")
    assert {w.qp.n_vars for w in ro.windows} == {156}
    assert {w.qp.sampling_id for w in ro.windows} == {0}
    for w in ro.windows[:8]:
        qp = w.qp
        j = qp.layout.n_fixed
        assert qp.n_eq == 2 * j
        assert np.allclose(qp.layout.intervals[:4], 0.005) and np.allclose(
            qp.layout.intervals[4:], 0.02
        )
        if j:
            assert np.allclose(qp.A @ w.x, qp.b, atol=1e-9)
    assert {w.qp.layout.n_fixed for w in ro.windows} == {0, 1, 2, 3}
