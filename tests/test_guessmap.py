"""The precomputed guess (walkqp.solver.guessmap) equals the reference guess_active_set.

On every window of every built-in scenario (the reference rollouts), for the
previous window's true active set and for perturbed working sets: random
subsets, unions with random rows, shuffled orders, duplicates, several rows
on the last sample (the ``n_K >= 2`` case), adjacent samples of one edge (the
split-interval rule).  The rare rules must actually be exercised, or the
comparison would prove little: the test counts them.
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from walkqp.mpc.closedloop import initial_state, make_builder
from walkqp.mpc.scenario import builtin_scenarios, load_scenario
from walkqp.solver import compiled, guessmap
from walkqp.solver.guessmap import guess_rows, pair_map, prepare_builder, prepare_pairs
from walkqp.solver.hotstart import guess_active_set

# the pair maps serve predefined plans; free-footstep windows (mpc.footsteps = "free") have
# their own guess (walkqp.solver.hotstart.guess_free_steps, tests/test_freesteps.py)
SCENARIOS = [n for n in builtin_scenarios() if load_scenario(n).mpc.footsteps == "fixed"]


def _pairs(ro):
    """(previous window, new window) records in rollout order, the settling window first."""
    recs = ([ro.prime] if ro.prime is not None else []) + list(ro.windows)
    return list(zip(recs[:-1], recs[1:], strict=True))


def _perturbed(rng: np.random.Generator, prev_qp, active: np.ndarray) -> list[np.ndarray]:
    """Working sets around ``active``: subsets, unions, last-sample and adjacent-sample rows."""
    lay = prev_qp.layout
    m, last = prev_qp.n_ineq, lay.n_samples - 1
    on_last = np.flatnonzero(lay.row_sample == last)
    out = [np.zeros(0, dtype=int)]
    for _ in range(6):
        out.append(active[rng.random(len(active)) < 0.5])  # a random subset
        out.append(np.concatenate([active, rng.integers(0, m, rng.integers(1, 6))]))  # a union
        out.append(rng.choice(m, size=rng.integers(1, 15), replace=False))  # any rows
        # two or more rows on the last sample, or one, with the active set
        out.append(np.concatenate([active, rng.choice(on_last, size=rng.integers(1, 4))]))
        # the same edge on a run of adjacent samples (what the split-interval rule pairs)
        k = int(rng.choice(np.flatnonzero(lay.rows_per_sample[:last] > 0)))  # fast: past rows
        j = int(rng.integers(0, lay.rows_per_sample[k]))
        run = [
            lay.row_offsets[i] + j
            for i in range(k, min(k + int(rng.integers(2, 5)), last + 1))
            if lay.sample_polygon[i] == lay.sample_polygon[k] and lay.rows_per_sample[i] > j
        ]
        out.append(np.concatenate([active, np.array(run, dtype=int)]))
    for ws in out[1:]:
        rng.shuffle(ws)  # the split-interval rule depends on the order of the rows
    out.append(np.concatenate([active, active]))  # duplicates
    return out


@pytest.mark.parametrize("name", SCENARIOS)
def test_guess_rows_equals_guess_active_set_on_every_window(rollouts, name):
    ro = rollouts(name)
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    seen = {"cases": 0, "many_last": 0, "split": 0, "base": 0, "release": 0}
    for a, w in _pairs(ro):
        prev_qp, qp, geo = a.qp, w.qp, w.qp.geometry
        active = np.asarray(a.active, dtype=int)
        pm = pair_map(prev_qp, qp, geo)
        seen["base"] += bool(pm.base)
        seen["release"] += pm.release >= 0
        for ws in [active, *_perturbed(rng, prev_qp, active)]:
            ref = guess_active_set(prev_qp, ws, qp, geo)
            got = guess_rows(prev_qp, ws, qp, geo)
            assert got.dtype == np.intp and ref.dtype == np.intp
            assert got.tolist() == ref.tolist(), (name, qp.index, ws.tolist())
            # the compiled guess (walkqp.solver.compiled.guess_first) reads the same tables
            rows = _compiled_rows(pm.kernel, ws, qp)[5]
            assert rows.tolist() == ref.tolist(), ("compiled", name, qp.index, ws.tolist())
            seen["cases"] += 1
            n_last = int(
                np.count_nonzero(prev_qp.layout.row_sample[ws] == prev_qp.layout.n_samples - 1)
            )
            seen["many_last"] += n_last >= 2
            split = pm.split_lo if n_last < 2 else pm.split_hi
            if split is not None:
                plain = {(pm.lo if n_last < 2 else pm.hi)[r] for r in ws.tolist()}
                extra: set[int] = set()
                split.rows(ws.tolist(), extra)
                seen["split"] += bool(extra - plain)
    assert seen["cases"] > 30 * len(ro.windows)
    assert seen["many_last"] > 0
    # o3 (a new foot at the end of the preview) appears in every walking scenario
    assert seen["base"] > 0
    scheme = ro.scenario.sampling.scheme
    if scheme == "variable":
        assert seen["split"] > 0  # the split-interval rule fired and matched the reference
    if scheme == "constant":
        assert seen["release"] > 0  # constant sampling releases the o3 back edge


@settings(max_examples=200, deadline=None)
@given(
    name=st.sampled_from(SCENARIOS),
    window=st.integers(0, 10_000),
    rows=st.lists(st.integers(0, 10_000), max_size=25),
)
def test_guess_rows_equals_the_reference_on_arbitrary_working_sets(rollouts, name, window, rows):
    pairs = _pairs(rollouts(name))
    a, w = pairs[window % len(pairs)]
    ws = np.array([r % a.qp.n_ineq for r in rows], dtype=int)
    ref = guess_active_set(a.qp, ws, w.qp, w.qp.geometry)
    assert guess_rows(a.qp, ws, w.qp, w.qp.geometry).tolist() == ref.tolist()


def test_the_paper_example_slides_by_the_rows_of_the_leaving_sample():
    """III-C: [100, 126, 266, 295, 296] -> [96, 122, 262, 291, 292] when p^1 = 4."""
    b = make_builder(load_scenario("nominal"))
    s = initial_state(b)
    rows = np.array([100, 126, 266, 295, 296])
    for t in np.arange(1.6, 4.0, 0.02):
        prev, new = b.build(t, s), b.build(t + 0.02, s)
        pl = prev.layout
        if (
            pl.sample_phase[0] == "double"
            or pl.sample_polygon[-1] != new.layout.sample_polygon[-1]
            or rows.max() >= prev.n_ineq
            or np.any(pl.row_sample[rows] == pl.n_samples - 1)
        ):
            continue
        assert guess_rows(prev, rows, new, prev.geometry).tolist() == [96, 122, 262, 291, 292]
        return
    pytest.fail("no suitable window found")


def test_the_cache_is_bounded_and_keeps_its_layouts(rollouts):
    ro = rollouts("nominal")
    pairs = _pairs(ro)[:5]
    try:
        guessmap.clear_cache(max_pairs=3)
        maps = [pair_map(a.qp, w.qp, w.qp.geometry) for a, w in pairs]
        assert guessmap.cache_size() == 3
        # a map holds its layouts, so the ids in its key stay taken
        assert maps[-1].prev is pairs[-1][0].qp.layout and maps[-1].new is pairs[-1][1].qp.layout
        # the newest pairs are kept (the same object comes back), the oldest was dropped
        a, w = pairs[-1]
        assert pair_map(a.qp, w.qp, w.qp.geometry) is maps[-1]
        a, w = pairs[0]
        assert pair_map(a.qp, w.qp, w.qp.geometry) is not maps[0]
        assert guessmap.cache_size() == 3
    finally:
        guessmap.clear_cache(max_pairs=guessmap.DEFAULT_MAX_PAIRS)


@pytest.mark.parametrize("name", ["nominal", "fast", "variable"])
def test_prepare_builder_builds_every_pair_the_rollout_meets(rollouts, name):
    ro = rollouts(name)
    try:
        guessmap.clear_cache()
        n = prepare_builder(ro.builder)
        assert n == len(ro.builder.window_times()) - 1
        size = guessmap.cache_size()
        assert size == n
        for a, w in _pairs(ro):
            guess_rows(a.qp, a.active, w.qp, w.qp.geometry)
        assert guessmap.cache_size() == size  # every pair was found, none built
        guessmap.clear_cache()
        qps = [a.qp for a, _ in _pairs(ro)] + [ro.windows[-1].qp]
        assert prepare_pairs(qps) == len(qps) - 1 == guessmap.cache_size()
    finally:
        guessmap.clear_cache()


def _compiled_rows(pack, ws, qp, scratch=None):
    return compiled.guess_first(
        np.ascontiguousarray(ws, dtype=np.intp), pack, qp.q, qp.h, qp.b,
        qp.layout.n_fixed if qp.A is not None else 0, qp.structure, qp.precomputed,
        scratch=scratch,
    )  # fmt: skip


@pytest.mark.parametrize("name", ["nominal", "fast", "variable"])
def test_the_merge_and_the_scan_give_the_same_guess(rollouts, name):
    """Sorted working sets under a non-decreasing table take the one-pass merge; with the
    header's monotonicity flags cleared the same tables take the mark-and-scan: same rows."""
    ro = rollouts(name)
    rng = np.random.default_rng(7)
    merged = 0
    for a, w in _pairs(ro)[::3]:
        qp = w.qp
        pm = pair_map(a.qp, qp, qp.geometry)
        assert pm.kernel[compiled._GMONO_LO] == 1 and pm.kernel[compiled._GMONO_HI] == 1
        scan = pm.kernel.copy()
        scan[[compiled._GMONO_LO, compiled._GMONO_HI]] = 0
        active = np.asarray(a.active, dtype=int)
        for ws in [active, *_perturbed(rng, a.qp, active)]:
            ws = np.unique(ws)  # sorted, unique: the merge's case
            ref = guess_active_set(a.qp, ws, qp, qp.geometry).tolist()
            assert _compiled_rows(pm.kernel, ws, qp)[5].tolist() == ref
            assert _compiled_rows(scan, ws, qp)[5].tolist() == ref
            merged += 1
    assert merged > 100


def test_a_decreasing_table_is_flagged_and_scanned():
    lo = np.array([5, -1, 3, 4])  # row 0's image after row 2's: not non-decreasing
    hi = np.array([0, 1, 2, 3])
    none = np.zeros((5, 0), dtype=np.int64)
    pack = compiled.pack_guess_tables(lo, hi, np.zeros(4), np.array([1, 6]), 6, none, none, [0])
    assert pack[compiled._GMONO_LO] == 0 and pack[compiled._GMONO_HI] == 1
    rows = np.empty(8, dtype=np.intp)
    mark = np.empty(8)
    # lo: images {5, 3, 4} of rows 0, 2, 3, plus base {1, 6} less the release 6
    kw = compiled._guess_rows(np.array([0, 2, 3]), pack, rows, mark)
    assert rows[:kw].tolist() == [1, 3, 4, 5]
    assert compiled._guess_rows(np.array([0, 9]), pack, rows, mark) == -1  # out of range
    with pytest.raises(ValueError, match="sorted and unique"):
        compiled.pack_guess_tables(lo, hi, np.zeros(4), np.array([6, 1]), -1, none, none, [0])
    with pytest.raises(ValueError, match="0 or 4 columns"):
        compiled.pack_guess_tables(
            lo, hi, np.zeros(4), np.array([1]), -1, np.zeros((5, 3)), none, [0]
        )


def test_the_scratch_buffers_are_not_handed_out(rollouts):
    """With scratch, the guessed rows are a copy: the next call does not change them."""
    ro = rollouts("fast")
    pairs = _pairs(ro)
    m = max(w.qp.n_ineq for _, w in pairs)
    scratch = compiled.guess_scratch(m, ro.windows[0].qp.layout.n_fixed)
    kept = []
    for a, w in pairs[:40]:
        pm = pair_map(a.qp, w.qp, w.qp.geometry)
        out = _compiled_rows(pm.kernel, a.active, w.qp, scratch)
        ref = _compiled_rows(pm.kernel, a.active, w.qp)
        assert out[0] == ref[0] and out[5].tolist() == ref[5].tolist()
        np.testing.assert_array_equal(out[1], ref[1])
        assert not np.shares_memory(out[5], scratch[0])
        kept.append((out[5], out[5].copy()))
    for rows, copy in kept:
        assert rows.tolist() == copy.tolist()
    with pytest.raises(ValueError, match="scratch too small"):
        _compiled_rows(pm.kernel, a.active, w.qp, compiled.guess_scratch(3, 0))
