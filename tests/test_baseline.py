"""ZMP preview control vs LMPC on the same plan and pushes (walkqp.studies.baseline)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from walkqp.mpc.closedloop import initial_state, make_builder
from walkqp.mpc.scenario import load_scenario
from walkqp.studies.baseline import (
    BASELINE_COLUMNS,
    TRAJECTORY_COLUMNS,
    preview_baseline,
    preview_max_violation,
    push_schedule,
    smallest_overshooting_push,
    with_push,
    write_baseline,
    zmp_violation,
)
from walkqp.studies.preview import simulate_preview_control

STRONG = 0.3  # m/s lateral


@pytest.fixture(scope="module")
def strong():
    """Perturbed scenario, lateral push 0.3 m/s at window 132, 160 recorded windows."""
    sc = with_push(load_scenario("perturbed"), (0.0, STRONG)).replace_run(windows=160)
    return preview_baseline(sc)


def _loop_violation(tl, t, z):
    """Independent per-sample loop: largest edge residual of the sample's polygon, >= 0."""
    out = []
    for tk, zk in zip(t, z, strict=True):
        poly = tl.phases[int(tl.phase_index(tk))].polygon
        out.append(max(0.0, float(np.max(poly.normals @ zk - poly.offsets))))
    return np.array(out)


def test_strong_push_preview_overshoots_lmpc_stays_inside(strong):
    rp, rl = strong.row("preview"), strong.row("lmpc")
    assert rp.max_zmp_violation_m > 0.01
    assert rl.max_zmp_violation_m <= 1e-9
    assert rp.n_samples_outside > 0 and rl.n_samples_outside == 0
    t_push = strong.pushes[0][0]
    assert t_push <= rp.t_of_max_s <= t_push + 0.1  # the overshoot is the response to the push
    # the metrics agree with an independent per-sample computation on each trajectory
    pr = strong.preview
    v = _loop_violation(strong.lmpc.timeline, pr.t[1:], pr.zmp[1:])
    assert rp.max_zmp_violation_m == pytest.approx(v.max(), abs=1e-12)
    assert rp.t_of_max_s == pytest.approx(pr.t[1:][np.argmax(v)])
    assert rp.n_samples == len(pr.t) - 1
    tr = strong.lmpc.trajectory
    t_l = np.asarray(tr["t"])
    z_l = np.column_stack([tr["zmp_x"], tr["zmp_y"]])
    assert rl.n_samples == len(t_l) - 1
    assert rl.max_zmp_violation_m == pytest.approx(
        _loop_violation(strong.lmpc.timeline, t_l[1:], z_l[1:]).max(), abs=1e-12
    )
    assert rl.status == strong.lmpc.status


def test_scenario_push_overshoots_preview_control_only():
    sc = load_scenario("perturbed").replace_run(windows=160)
    assert sc.pushes[0].velocity == (0.0, 0.04)
    res = preview_baseline(sc)
    assert res.row("preview").max_zmp_violation_m > 0.01
    assert res.row("lmpc").max_zmp_violation_m <= 1e-9
    assert res.row("lmpc").status == "complete"


def test_nominal_preview_tracks_the_reference(rollouts):
    sc = load_scenario("nominal")
    res = preview_baseline(sc, rollouts("nominal"))
    rp, rl = res.row("preview"), res.row("lmpc")
    pr = res.preview
    ref = make_builder(sc).zmp_reference(pr.t)
    np.testing.assert_array_equal(pr.zmp_ref, ref)
    assert res.t_end == pytest.approx((sc.settle_windows + sc.run.windows) * 0.02)
    assert pr.t[-1] == pytest.approx(res.t_end)
    rms = np.sqrt(np.mean(np.sum((pr.zmp[1:] - ref[1:]) ** 2, axis=1)))
    assert rp.zmp_rms_error_m == pytest.approx(rms)
    assert rp.zmp_rms_error_m < 0.015  # the reference jumps by 0.19 m at each step
    # "rest" start: no start-up kick, the ZMP stays in the feet the whole walk
    assert rp.max_zmp_violation_m <= 1e-9 and rl.max_zmp_violation_m <= 1e-9
    assert np.abs(pr.zmp[pr.t < 0.1] - ref[pr.t < 0.1]).max() < 0.015
    # LMPC keeps the ZMP feasible but does not track the centre of the feet
    assert rl.zmp_rms_error_m > rp.zmp_rms_error_m


def test_push_time_conversion(strong):
    sc = strong.scenario
    ((t_push, jump),) = push_schedule(sc)
    assert t_push == pytest.approx((sc.settle_windows + 132) * sc.sampling.control_dt)
    assert t_push == pytest.approx(4.24)
    np.testing.assert_array_equal(jump, [[0, 0], [0, STRONG], [0, 0]])
    # the LMPC window the push belongs to starts at the same instant
    assert strong.lmpc.trajectory["t"][sc.settle_windows + 132] == pytest.approx(t_push)
    # against the same preview simulation without the push: identical before, the jump at step k
    b = make_builder(sc)
    free = simulate_preview_control(
        b.zmp_reference, strong.t_end, initial_state(b), strong.gains, integrator_init="rest"
    )
    pr = strong.preview
    k = int(round(t_push / strong.gains.dt))
    assert pr.t[k] == pytest.approx(t_push)
    np.testing.assert_array_equal(pr.com[:k], free.com[:k])
    d = pr.com[k] - free.com[k]
    np.testing.assert_allclose(d, jump, atol=1e-12)


def test_files(strong, tmp_path):
    paths = write_baseline(strong, tmp_path)
    assert [p.relative_to(tmp_path).as_posix() for p in paths] == [
        "baseline.csv",
        "preview_trajectory.csv",
        "figures/baseline.png",
    ]
    b = pd.read_csv(tmp_path / "baseline.csv")
    assert list(b.columns) == BASELINE_COLUMNS
    assert list(b.columns[:5]) == [
        "controller",
        "max_zmp_violation_m",
        "t_of_max_s",
        "zmp_rms_error_m",
        "n_samples_outside",
    ]
    assert list(b["controller"]) == ["preview", "lmpc"]
    assert b.loc[0, "max_zmp_violation_m"] == pytest.approx(
        strong.row("preview").max_zmp_violation_m
    )
    assert b.loc[1, "n_samples_outside"] == 0
    tr = pd.read_csv(tmp_path / "preview_trajectory.csv")
    assert list(tr.columns) == TRAJECTORY_COLUMNS
    assert len(tr) == len(strong.preview.t)
    np.testing.assert_allclose(tr["zmp_y"], strong.preview.zmp[:, 1])
    np.testing.assert_allclose(tr["com_x"], strong.preview.com[:, 0, 0])
    assert (tmp_path / "figures" / "baseline.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.rglob("*.tmp"))


def test_zmp_violation_is_clipped_distance():
    tl = make_builder(load_scenario("nominal")).timeline
    poly = tl.phases[0].polygon  # initial double support, y extent +-0.164
    y_max = poly.vertices[:, 1].max()
    z = np.array([[0.0, 0.0], [0.0, y_max + 0.05], [0.0, -y_max - 0.01]])
    np.testing.assert_allclose(
        zmp_violation(tl, np.array([0.1, 0.1, 0.1]), z), [0.0, 0.05, 0.01], atol=1e-12
    )


def test_smallest_overshooting_push():
    sc = load_scenario("perturbed").replace_run(windows=140)
    s = smallest_overshooting_push(sc, hi=0.04, tol=1e-3)
    assert 0 < s <= 0.04
    assert preview_max_violation(with_push(sc, (0.0, s))) > 1e-9
    assert preview_max_violation(with_push(sc, (0.0, s - 1e-3))) <= 1e-9
