"""The free-step sliding guess (walkqp.solver.hotstart.guess_free_steps) against its Python original.

:func:`_reference_guess` is ``guess_free_steps`` as it was before its per-row part
and the irregular outer-side rule were compiled (numba), kept here as written (its
helpers ``_RefRows`` and ``_ref_mirrored`` too).  The test compares the two, row
array for row array, on every consecutive window pair of the free-step scenarios
(and of a turning free walk, where the feet have yaws) for the previous window's
true active set and for perturbed working sets (rows dropped, kinematic rows,
rows on the last sample and random rows added, shuffled, duplicated).  The rare rules must run, or the comparison proves little: the
reference counts its branches and the test asserts each ran.
"""

from __future__ import annotations

import bisect
import dataclasses
import tomllib
from collections import Counter
from typing import Any

import numpy as np
import pytest

from walkqp.mpc.closedloop import rollout
from walkqp.mpc.footplan import rotation
from walkqp.mpc.qp import WindowQP
from walkqp.mpc.scenario import SCENARIO_DIR, parse_scenario
from walkqp.solver.hotstart import guess_free_steps

SCENARIOS = ["free-steps", "free-steps-perturbed", "free-turning"]

_TOL_T = 1e-9
_ROW_ZMP, _ROW_STEP = 0, 1


def _ref_rows(out: list[int]) -> np.ndarray:
    return np.array(sorted(set(out))) if out else np.zeros(0, dtype=np.intp)


class _RefRows:
    """``walkqp.solver.hotstart._FreeRows`` as it was."""

    def __init__(self, lay: Any) -> None:
        self.lay = lay
        self.N = N = lay.n_samples
        self.times = lay.sample_times.tolist()
        self.offsets = lay.row_offsets.tolist()
        self.per_sample = lay.rows_per_sample.tolist()
        m_z = self.offsets[-1] + self.per_sample[-1] if N else 0
        feet = lay.row_foot[m_z:].tolist()
        self.steps: dict[int, tuple[int, int]] = {}
        start = m_z
        for f in lay.step_foot:
            c = feet.count(f)
            self.steps[f] = (start, c)
            start += c

    def sample_at(self, t: float) -> int | None:
        times = self.times
        k = bisect.bisect_left(times, t - _TOL_T)
        return k if k < self.N and abs(times[k] - t) < _TOL_T else None

    def zmp(self, k: int | None, foot: int, edge: int) -> int | None:
        if k is None or edge >= self.per_sample[k]:
            return None
        s = self.offsets[k]
        return s + edge if self.lay.row_foot.item(s) == foot else None

    def step(self, f: int, edge: int) -> int | None:
        s = self.steps.get(f)
        return None if s is None or edge >= s[1] else s[0] + edge

    def step_rows(self, f: int) -> list[int]:
        s = self.steps.get(f)
        return [] if s is None else list(range(s[0], s[0] + s[1]))


def _ref_mirrored(normal: np.ndarray, yaw_from: float, yaw_to: float) -> np.ndarray:
    local = rotation(yaw_from).T @ normal
    return rotation(yaw_to) @ np.array([local[0], -local[1]])


def _reference_guess(
    prev: WindowQP, working_set: np.ndarray, new: WindowQP, seen: Counter | None = None
) -> np.ndarray:
    """``guess_free_steps`` before it was compiled; ``seen`` counts the branches taken."""
    seen = Counter() if seen is None else seen
    pl, nl = prev.layout, new.layout
    plan = new.geometry
    ws = np.asarray(working_set, dtype=np.intp)
    N_prev, N_new = pl.n_samples, nl.n_samples
    look = _RefRows(nl)
    out: list[int] = []

    def by_normal(candidates: list[int], normal: np.ndarray) -> bool:
        if candidates:
            dots = nl.row_normal[candidates] @ normal
            j = int(np.argmax(dots))
            if dots[j] > 1.0 - 1e-6:
                out.append(candidates[j])
                return True
        return False

    def sample_rows(k: int) -> list[int]:
        s = look.offsets[k]
        return list(range(s, s + look.per_sample[k]))

    def same_polygon(kp: int, kn: int) -> bool:
        return pl.sample_polygon.item(kp) == nl.sample_polygon.item(kn) and pl.row_foot.item(
            pl.row_offsets.item(kp)
        ) == nl.row_foot.item(look.offsets[kn])

    wsl = ws.tolist()
    kind_ws = pl.row_kind[ws].tolist()
    sample_ws = pl.row_sample[ws].tolist()
    foot_ws = pl.row_foot[ws].tolist()
    edge_ws = pl.row_edge[ws].tolist()
    zmp_i = [i for i, kd in enumerate(kind_ws) if kd == _ROW_ZMP]
    at_last = sum(1 for i in zmp_i if sample_ws[i] == N_prev - 1)
    last_poly_prev = pl.sample_polygon.item(N_prev - 1)
    seen_before = pl.polygon_span[last_poly_prev][0] < N_prev - 1
    new_steps = [f for f in nl.step_foot if f not in pl.step_foot]
    for i in range(len(wsl)):
        foot, edge = foot_ws[i], edge_ws[i]
        if kind_ws[i] == _ROW_STEP:
            rn = look.step(foot, edge)
            seen["step kept" if rn is not None else "step dropped"] += 1
            if rn is not None:
                out.append(rn)
            continue
        k = sample_ws[i]
        if k == N_prev - 1 and at_last == 1 and seen_before and same_polygon(k, N_new - 1):
            rn = look.zmp(N_new - 1, foot, edge)
            seen["end of window"] += 1
            if rn is not None:
                out.append(rn)
            continue
        kn = look.sample_at(pl.sample_times.item(k))
        if kn is None or not same_polygon(k, kn):
            seen["zmp dropped"] += 1
            continue
        rn = look.zmp(kn, foot, edge)
        seen["slid" if rn is not None else "slid, no row"] += 1
        if rn is not None:
            out.append(rn)
    last_foot = nl.row_foot.item(look.offsets[N_new - 1])

    def lateral(foot: int, inner: bool) -> np.ndarray:
        side = 1.0 if plan.side[foot] == "left" else -1.0
        return rotation(plan.yaw(foot)) @ np.array([0.0, -side if inner else side])

    if new_steps and pl.step_foot:
        seen["new steps"] += 1
        g = pl.step_foot[-1]
        pressed = [wsl[i] for i in zmp_i if sample_ws[i] == N_prev - 1 and foot_ws[i] == g]
        for f in new_steps:
            rows_f = look.step_rows(f)
            yg, yf = plan.yaw(plan.prev_of[g]), plan.yaw(plan.prev_of[f])
            for i, r in enumerate(wsl):
                if kind_ws[i] == _ROW_STEP and foot_ws[i] == g:
                    seen["new steps, mirrored"] += by_normal(
                        rows_f, _ref_mirrored(pl.row_normal[r], yg, yf)
                    )
        if pressed and last_foot in new_steps:
            seen["new steps, pressed"] += 1
            kn = look.sample_at(pl.sample_times.item(N_prev - 1))
            slid = {look.zmp(kn, g, pl.row_edge.item(r)) for r in pressed}
            seen["new steps, slid removed"] += sum(r in slid for r in out)
            out = [r for r in out if r not in slid]
            if kn is not None and nl.row_foot.item(look.offsets[kn]) == g:
                by_normal(sample_rows(kn), lateral(g, inner=True))
            by_normal(sample_rows(N_new - 1), lateral(last_foot, inner=True))
    k0 = nl.polygon_span[nl.sample_polygon.item(N_new - 1)][0]
    if (
        last_foot >= 0
        and nl.sample_phase[N_new - 1] != "double"
        and k0 > 0
        and nl.sample_phase[k0 - 1] == "double"
    ):
        d0 = nl.polygon_span[nl.sample_polygon.item(k0 - 1)][0]
        if N_new - k0 == k0 - d0 and d0 > 0:
            seen["irregular"] += 1
            seen["irregular, row"] += by_normal(
                sample_rows(N_new - 1), lateral(last_foot, inner=False)
            )
    return _ref_rows(out)


def _perturbed(rng: np.random.Generator, qp: WindowQP, active: np.ndarray) -> list[np.ndarray]:
    """Working sets around ``active``: subsets, added kinematic / last-sample / random rows,
    shuffled with duplicates, the last sample's rows alone and in pairs."""
    lay = qp.layout
    m = qp.n_ineq
    kin = np.flatnonzero(lay.row_kind == _ROW_STEP)
    last = np.flatnonzero((lay.row_kind == _ROW_ZMP) & (lay.row_sample == lay.n_samples - 1))
    a = np.asarray(active, dtype=np.intp)
    sets = [a[rng.random(a.shape[0]) < 0.5], np.zeros(0, dtype=np.intp)]
    extra = [rng.choice(m, size=3, replace=False)]
    if kin.shape[0]:
        extra.append(rng.choice(kin, size=min(2, kin.shape[0]), replace=False))
    if last.shape[0]:
        extra.append(rng.choice(last, size=1))
        sets.append(rng.choice(last, size=1))
        sets.append(rng.choice(last, size=min(2, last.shape[0]), replace=False))
    grown = np.concatenate([a, *extra])
    sets.append(grown)
    shuffled = np.concatenate([grown, grown[: grown.shape[0] // 2]])
    rng.shuffle(shuffled)
    sets.append(shuffled)
    # keep: the active set with its last-sample rows and every kinematic row
    sets.append(np.union1d(np.union1d(a, kin), last))
    return sets


@pytest.fixture(scope="module")
def free_turning():
    """free-steps turning at 0.3 rad/s (a yaw per footstep), 200 windows."""
    data = tomllib.loads((SCENARIO_DIR / "free-steps.toml").read_text())
    data["name"] = "free-turning"
    data["mpc"]["yaw_rate_ref"] = 0.3
    data["run"]["windows"] = 200
    return rollout(parse_scenario(data, "free-turning"))


@pytest.mark.parametrize("name", SCENARIOS)
def test_guess_free_steps_equals_the_python_original(rollouts, free_turning, name):
    ws = (free_turning if name == "free-turning" else rollouts(name)).windows
    rng = np.random.default_rng(20080519)
    seen: Counter = Counter()
    pairs = 0
    for i in range(1, len(ws)):
        prev, new = ws[i - 1], ws[i]
        for s in [prev.active, *_perturbed(rng, prev.qp, prev.active)]:
            ref = _reference_guess(prev.qp, s, new.qp, seen)
            got = guess_free_steps(prev.qp, s, new.qp)
            assert got.dtype == ref.dtype and np.array_equal(got, ref), (new.qp.name, s.tolist())
            pairs += 1
    assert pairs > 1500
    # every rule ran (so the equality above covers it)
    for branch in (
        "step kept",
        "step dropped",
        "end of window",
        "slid",
        "zmp dropped",
        "new steps",
        "new steps, mirrored",
        "new steps, pressed",
        "irregular",
        "irregular, row",
    ):
        assert seen[branch] > 0, (branch, dict(seen))


def test_guess_free_steps_takes_lists_and_rejects_rows_out_of_range(rollouts):
    ws = rollouts("free-steps").windows
    prev, new = ws[99], ws[100]
    assert np.array_equal(
        guess_free_steps(prev.qp, prev.active.tolist(), new.qp),
        _reference_guess(prev.qp, prev.active, new.qp),
    )
    with pytest.raises(IndexError):
        guess_free_steps(prev.qp, np.array([prev.qp.n_ineq]), new.qp)


def test_outer_side_rule_reads_the_phases(rollouts):
    """Where the samples call for the outer side rule, the phases decide it: with the last
    sample or the one before its polygon relabelled, the rule (and its second kernel
    call) gives way in both functions alike."""
    ws = rollouts("free-steps").windows
    fired = 0
    for i in range(1, len(ws)):
        prev, new = ws[i - 1], ws[i]
        seen: Counter = Counter()
        ref = _reference_guess(prev.qp, prev.active, new.qp, seen)
        if not seen["irregular"]:
            continue
        fired += 1
        lay = new.qp.layout
        k0 = lay.polygon_span[lay.sample_polygon.item(-1)][0]
        for k, label in ((k0 - 1, "left"), (lay.n_samples - 1, "double")):
            phase = list(lay.sample_phase)
            phase[k] = label
            qp = dataclasses.replace(
                new.qp, layout=dataclasses.replace(lay, sample_phase=tuple(phase))
            )
            seen = Counter()
            ref = _reference_guess(prev.qp, prev.active, qp, seen)
            assert not seen["irregular"]
            assert np.array_equal(guess_free_steps(prev.qp, prev.active, qp), ref)
    assert fired > 0
