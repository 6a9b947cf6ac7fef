"""Tests of the ZMP preview-control baseline (Kajita et al. 2003)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
import scipy.linalg

from walkqp.studies.preview import (
    PreviewGains,
    cart_table_matrices,
    closed_loop_matrix,
    preview_gains,
    preview_input,
    riccati_residual,
    simulate_preview_control,
)

HALF_WIDTH = 0.095  # lateral foot offset (m)
STEP = 0.2  # step length (m)


# ----------------------------------------------------------------------------- helpers
def footstep_reference(
    n_steps: int = 6,
    t_init: float = 1.0,
    t_ss: float = 0.7,
    t_ds: float = 0.1,
    ramp: bool = True,
) -> tuple[Callable[[np.ndarray], np.ndarray], list[tuple[float, float, np.ndarray]], float]:
    """Piecewise reference ZMP of a straight walk.

    Stand at the middle of the feet (0, 0) for ``t_init``; then feet k = 0..n-1
    at ``(STEP k, +-HALF_WIDTH)`` (left first), single support ``t_ss`` each,
    double support ``t_ds`` between supports, in which the reference either
    ramps linearly from one support to the next (``ramp``) or jumps at the
    middle of the double support; finally the middle of the last two feet, held.

    Returns
    -------
    ref : callable, times -> (len(times), 2)
    single_supports : list of (t_start, t_end, foot_xy)
    t_walk_end : float, time at which the final double support is reached
    """
    feet = [np.array([STEP * k, HALF_WIDTH * (-1) ** k]) for k in range(n_steps)]
    supports = [np.zeros(2)] + feet + [0.5 * (feet[-1] + feet[-2]) * np.array([1.0, 0.0])]
    knots_t, knots_p = [0.0], [supports[0]]
    single: list[tuple[float, float, np.ndarray]] = []
    t = t_init
    for i in range(1, len(supports)):
        a, b = supports[i - 1], supports[i]
        if ramp:
            knots_t += [t, t + t_ds]
        else:
            knots_t += [t + t_ds / 2, t + t_ds / 2]
        knots_p += [a, b]
        t += t_ds
        if i < len(supports) - 1:
            single.append((t, t + t_ss, b))
            t += t_ss
    knots_t.append(t + 100.0)
    knots_p.append(supports[-1])
    kt = np.array(knots_t)
    kp = np.array(knots_p)

    def ref(times: np.ndarray) -> np.ndarray:
        times = np.asarray(times, dtype=float)
        return np.stack([np.interp(times, kt, kp[:, 0]), np.interp(times, kt, kp[:, 1])], axis=1)

    return ref, single, t


def brute_force_first_input(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    Qe: float,
    Qx: np.ndarray,
    R: float,
    x_k: np.ndarray,
    u_prev: float,
    pref_future: np.ndarray,
) -> float:
    """First jerk of the finite-horizon LQ tracking problem, by least squares.

    Decision ``v_i = u_{k+i}``, i = 0..N-1 (``N = len(pref_future)``); states
    ``x_{k+i} = A^i x_k + sum_{l<i} A^{i-1-l} B v_l``; cost

        sum_{i=1}^{N} Qe (C x_{k+i} - p^ref_{k+i})^2 + Dx_{k+i}' Qx Dx_{k+i}
        + sum_{i=0}^{N-1} R (v_i - v_{i-1})^2,      v_{-1} = u_prev,

    with no Riccati equation and no augmented system involved.
    """
    N = len(pref_future)
    Apow = np.empty((N + 1, 3, 3))
    Apow[0] = np.eye(3)
    for i in range(N):
        Apow[i + 1] = A @ Apow[i]
    imp = Apow[:N] @ B  # imp[m] = A^m B
    ii, ll = np.meshgrid(np.arange(N), np.arange(N), indexing="ij")
    lower = ll <= ii
    G = np.zeros((N, N, 3))  # G[i, l] = d x_{k+1+i} / d v_l
    G[lower] = imp[(ii - ll)[lower]]
    F = Apow[1:] @ x_k  # free response x_{k+1+i}
    rows = [np.sqrt(Qe) * (G @ C), np.sqrt(R) * (np.eye(N) - np.eye(N, k=-1))]
    d0 = np.zeros(N)
    d0[0] = -u_prev
    rhs = [-np.sqrt(Qe) * (F @ C - pref_future), -np.sqrt(R) * d0]
    w, V = np.linalg.eigh(Qx)
    if np.any(w > 0):
        L = V * np.sqrt(np.clip(w, 0.0, None))  # Qx = L L'
        Gd = G - np.concatenate([np.zeros((1, N, 3)), G[:-1]])
        Fd = F - np.concatenate([x_k[None], F[:-1]])
        rows.append(np.einsum("ilb,ba->ial", Gd, L).reshape(3 * N, N))
        rhs.append(-(Fd @ L).reshape(-1))
    M = np.vstack(rows)
    r = np.concatenate(rhs)
    return float(np.linalg.lstsq(M, r, rcond=None)[0][0])


@pytest.fixture(scope="module")
def std_gains() -> PreviewGains:
    return preview_gains()


# ----------------------------------------------------------------------------- model
def test_cart_table_is_exact_zoh_discretisation():
    dt, h, g = 0.005, 0.814, 9.81
    A, B, C = cart_table_matrices(dt, h, g)
    # continuous triple integrator x' = Ac x + Bc u, exact ZOH via the block exponential
    M = np.zeros((4, 4))
    M[0, 1] = M[1, 2] = M[2, 3] = 1.0
    E = scipy.linalg.expm(M * dt)
    np.testing.assert_allclose(A, E[:3, :3], rtol=0, atol=1e-15)
    np.testing.assert_allclose(B, E[:3, 3], rtol=1e-12, atol=0)
    # ZMP of the cart-table: p = c - (h/g) c_ddot
    assert C @ np.array([0.3, 1.0, 2.0]) == pytest.approx(0.3 - h / g * 2.0)


def test_standard_parameters(std_gains):
    g = std_gains
    assert (g.dt, g.h, g.g, g.Qe, g.R) == (0.005, 0.814, 9.81, 1.0, 1e-6)
    assert g.NL == 320 and g.Gd.shape == (320,)
    assert g.preview == pytest.approx(1.6)
    np.testing.assert_array_equal(g.Qx, np.zeros((3, 3)))
    assert g.Gx.shape == (3,) and g.P.shape == (4, 4)


# ----------------------------------------------------------------------------- Riccati
@pytest.mark.parametrize(
    "params",
    [{}, {"dt": 0.01, "Qx": np.diag([0.0, 1.0, 0.01]), "R": 1e-5, "preview": 1.2}],
)
def test_riccati_solution(params):
    gains = preview_gains(**params)
    P = gains.P
    nP = np.abs(P).max()
    assert riccati_residual(gains) < 1e-8 * nP

    # independent residual with the augmented matrices written out by hand
    A, B, C = gains.A, gains.B, gains.C
    At = np.zeros((4, 4))
    At[0, 0] = 1.0
    At[0, 1:] = C @ A
    At[1:, 1:] = A
    Bt = np.concatenate([[C @ B], B])[:, None]
    Qt = scipy.linalg.block_diag([[gains.Qe]], gains.Qx)
    S = gains.R + (Bt.T @ P @ Bt).item()
    res = At.T @ P @ At - (At.T @ P @ Bt) @ (Bt.T @ P @ At) / S + Qt - P
    assert np.abs(res).max() < 1e-8 * nP

    np.testing.assert_allclose(P, P.T, rtol=0, atol=1e-12 * nP)
    assert np.linalg.eigvalsh(P).min() > -1e-10 * nP

    # the gains are the LQ gain K = (R + B~'P B~)^{-1} B~'P A~ = [Gi, Gx]
    K = (Bt.T @ P @ At).ravel() / S
    np.testing.assert_allclose(gains.K, K, rtol=1e-10)
    Ac = At - Bt @ K[None]
    np.testing.assert_allclose(closed_loop_matrix(gains), Ac, rtol=1e-12, atol=1e-12)
    rho = np.abs(np.linalg.eigvals(Ac)).max()
    assert rho < 1.0


def test_riccati_residual_detects_a_wrong_P(std_gains):
    from dataclasses import replace

    bad = replace(std_gains, P=std_gains.P * (1 + 1e-6))
    assert riccati_residual(bad) > 1e-8 * np.abs(std_gains.P).max()


def test_slowest_closed_loop_pole_is_the_pendulum_time_constant(std_gains):
    # nearly cheap control (R = 1e-6): the slowest closed-loop poles sit at the
    # stable zero of the cart-table, exp(-omega dt) with omega = sqrt(g/h)
    g = std_gains
    rho = np.abs(np.linalg.eigvals(closed_loop_matrix(g))).max()
    assert rho == pytest.approx(np.exp(-g.dt * np.sqrt(g.g / g.h)), abs=1e-3)


# ----------------------------------------------------------------------------- gains
def test_preview_gains_closed_form(std_gains):
    g = std_gains
    Bt = np.concatenate([[g.C @ g.B], g.B])
    It = np.array([1.0, 0, 0, 0])
    S = g.R + Bt @ g.P @ Bt
    Ac = closed_loop_matrix(g)
    # Gd(j) = -S^{-1} B~' (A~c')^{j-1} P I~  (feed-forward of the disturbance -Dp_ref I~)
    for j in (1, 2, 3, 10, 100, 320):
        expect = -(Bt @ np.linalg.matrix_power(Ac.T, j - 1) @ g.P @ It) / S
        assert g.Gd[j - 1] == pytest.approx(expect, rel=1e-9)
    assert g.Gd[0] == pytest.approx(-g.Gi, rel=1e-14)
    assert g.Gi > 0
    # the preview gains decay: the far future matters little
    assert abs(g.Gd[-1]) < 0.01 * np.abs(g.Gd).max()


def test_standing_still_is_an_equilibrium_with_long_preview():
    # At rest on a constant reference p with zero error integral the jerk is
    # -(Gx[0] + sum_j Gd(j)) p; it must vanish for an (effectively) infinite preview.
    g = preview_gains(preview=12.0)
    assert g.Gd.sum() == pytest.approx(-g.Gx[0], rel=1e-9)
    x = np.array([0.3, 0.0, 0.0])
    u = preview_input(g, x, 0.0, np.full(g.NL, 0.3))
    assert abs(u) < 1e-6 * g.Gx[0] * 0.3


@pytest.mark.parametrize(
    "params",
    [{}, {"dt": 0.01, "Qx": np.diag([0.0, 1.0, 0.01]), "R": 1e-5, "preview": 1.2}],
)
def test_preview_input_matches_brute_force_finite_horizon_lq(params):
    """The preview law is the infinite-horizon optimum when p_ref is constant after k+NL."""
    gains = preview_gains(**params)
    ref, _, t_walk = footstep_reference(ramp=True)
    roll = simulate_preview_control(ref, t_walk + 1.0, np.zeros((3, 2)), gains)
    N = int(round(6.0 / gains.dt))  # 6 s horizon >> pendulum time constant
    for t_k in (2.5, 3.93):  # mid single support / inside a double support ramp
        k = int(round(t_k / gains.dt))
        for ax in (0, 1):
            pf = ref((k + 1 + np.arange(N)) * gains.dt)[:, ax]
            pf[gains.NL :] = pf[gains.NL - 1]  # the preview law sees nothing beyond NL
            v0 = brute_force_first_input(
                gains.A,
                gains.B,
                gains.C,
                gains.Qe,
                gains.Qx,
                gains.R,
                roll.com[k, :, ax],
                roll.jerk[k - 1, ax],
                pf,
            )
            du = roll.jerk[k, ax] - roll.jerk[k - 1, ax]
            assert abs(du) > 1e-3  # a non-trivial step
            assert abs(v0 - roll.jerk[k, ax]) < 1e-6 * abs(du)


def test_preview_input_formula(std_gains):
    g = std_gains
    rng = np.random.default_rng(0)
    x = rng.normal(size=(3, 2))
    es = rng.normal(size=2)
    fut = rng.normal(size=(g.NL, 2))
    u = preview_input(g, x, es, fut)
    for ax in (0, 1):
        expect = -g.Gi * es[ax] - g.Gx @ x[:, ax] - sum(g.Gd[j] * fut[j, ax] for j in range(g.NL))
        assert u[ax] == pytest.approx(expect, rel=1e-12, abs=1e-9)
    with pytest.raises(ValueError):
        preview_input(g, x, es, fut[:-1])


# ----------------------------------------------------------------------------- walking
@pytest.mark.parametrize("init", ["zero", "rest"])
@pytest.mark.parametrize("ramp", [True, False])
def test_unperturbed_walking_tracks_reference(std_gains, ramp, init):
    ref, single, t_walk = footstep_reference(ramp=ramp)
    roll = simulate_preview_control(
        ref, t_walk + 3.0, np.zeros((3, 2)), std_gains, integrator_init=init
    )
    K = len(roll.t)
    np.testing.assert_allclose(roll.t, np.arange(K) * 0.005, atol=1e-12)
    assert roll.com.shape == (K, 3, 2) and roll.zmp.shape == (K, 2)
    np.testing.assert_allclose(roll.zmp_ref, ref(roll.t))
    # the output really is the cart-table ZMP of the returned states
    np.testing.assert_allclose(roll.zmp, roll.com[:, 0] - 0.814 / 9.81 * roll.com[:, 2], atol=1e-14)
    # and the states follow the model with the returned jerks
    A, B = std_gains.A, std_gains.B
    pred = np.einsum("ij,kja->kia", A, roll.com[:-1]) + B[None, :, None] * roll.jerk[:-1, None, :]
    np.testing.assert_allclose(roll.com[1:], pred, atol=1e-12)

    err = roll.zmp - roll.zmp_ref
    after_start = roll.t > 0.5
    rms = np.sqrt(np.mean(np.sum(err[after_start] ** 2, axis=1)))
    assert rms < (0.005 if ramp else 0.015)
    if init == "rest":  # no start-up artefact: the whole run tracks
        assert np.abs(err[roll.t < 1.0]).max() < 0.006
    for t0, t1, foot in single:
        m = (roll.t >= t0) & (roll.t <= t1)
        assert np.abs(err[m]).max() < 0.01
        # the ZMP stays near the support foot
        assert np.abs(roll.zmp[m] - foot).max() < 0.01
    # the CoM stays between the feet, moves forward, and comes to rest at the end
    assert np.abs(roll.com[:, 0, 1]).max() < HALF_WIDTH
    assert roll.com[:, 0, 0].min() > -0.05
    assert roll.com[:, 0, 0].max() < STEP * 5 + 0.01
    assert np.abs(roll.com[:, 1]).max() < 1.0
    final = ref(np.array([t_walk + 3.0]))[0]
    np.testing.assert_allclose(roll.com[-1, 0], final, atol=2e-3)
    assert np.abs(roll.com[-1, 1]).max() < 0.01


def test_axes_are_independent(std_gains):
    ref, _, t_walk = footstep_reference()

    def ref_x_only(t: np.ndarray) -> np.ndarray:
        r = ref(t)
        r[:, 1] = 0.0
        return r

    a = simulate_preview_control(ref, t_walk, np.zeros((3, 2)), std_gains)
    b = simulate_preview_control(ref_x_only, t_walk, np.zeros((3, 2)), std_gains)
    np.testing.assert_array_equal(a.com[:, :, 0], b.com[:, :, 0])
    assert np.abs(b.com[:, :, 1]).max() == 0.0


def test_standing_start_kajita_form_kicks_rest_form_does_not(std_gains):
    g = std_gains
    p = np.array([0.1, -0.05])
    x0 = np.zeros((3, 2))
    x0[0] = p

    def ref(t: np.ndarray) -> np.ndarray:
        return np.tile(p, (len(t), 1))

    # Kajita's absolute form with a zero integral: the truncated preview tail
    # leaves u_0 = -(Gx[0] + sum_j Gd(j)) p != 0, a small start-up transient
    kaj = simulate_preview_control(ref, 2.0, x0, g)
    np.testing.assert_allclose(kaj.jerk[0], -(g.Gx[0] + g.Gd.sum()) * p, rtol=1e-12)
    assert 1e-3 < np.abs(kaj.zmp - kaj.zmp_ref).max() < 0.03
    assert np.abs(kaj.zmp[-1] - p).max() < 1e-4  # the integrator absorbs it
    # "rest" initialisation: standing still is an exact equilibrium
    rest = simulate_preview_control(ref, 2.0, x0, g, integrator_init="rest")
    np.testing.assert_allclose(rest.com[:, 0], np.tile(p, (len(rest.t), 1)), atol=1e-12)
    assert np.abs(rest.jerk).max() < 1e-9


def test_rest_initialisation_is_the_increment_form(std_gains):
    g = std_gains
    ref, _, _ = footstep_reference(t_init=1.0)
    x0 = np.zeros((3, 2))
    roll = simulate_preview_control(ref, 0.5, x0, g, integrator_init="rest")
    pr = ref(np.arange(g.NL + 1) * g.dt)
    # Du_0 = -Gi e_0 - Gx Dx_0 - sum_j Gd(j) (p_ref_j - p_ref_{j-1}), u_{-1} = 0, Dx_0 = 0
    e0 = g.C @ x0 - pr[0]
    du0 = -g.Gi * e0 - g.Gd @ np.diff(pr, axis=0)
    np.testing.assert_allclose(roll.jerk[0], du0, rtol=1e-9, atol=1e-9)
    with pytest.raises(ValueError):
        simulate_preview_control(ref, 0.5, x0, g, integrator_init="bogus")


# ----------------------------------------------------------------------------- pushes
def test_push_is_applied_on_the_grid(std_gains):
    ref, single, t_walk = footstep_reference()
    dx = np.zeros((3, 2))
    dx[1, 1] = 0.3
    dx[2, 0] = 0.5
    tp = 2.5 + 0.4 * std_gains.dt  # rounds to step 500
    a = simulate_preview_control(ref, 3.0, np.zeros((3, 2)), std_gains)
    b = simulate_preview_control(ref, 3.0, np.zeros((3, 2)), std_gains, pushes=[(tp, dx)])
    k = 500
    np.testing.assert_array_equal(a.com[:k], b.com[:k])
    np.testing.assert_allclose(b.com[k] - a.com[k], dx, atol=1e-12)
    # the acceleration jump shows in the ZMP at once, the velocity jump does not
    assert b.zmp[k, 0] - a.zmp[k, 0] == pytest.approx(-0.814 / 9.81 * 0.5)
    assert b.zmp[k, 1] == pytest.approx(a.zmp[k, 1], abs=1e-12)
    # pushes outside the horizon are ignored
    c = simulate_preview_control(ref, 3.0, np.zeros((3, 2)), std_gains, pushes=[(5.0, dx)])
    np.testing.assert_array_equal(a.com, c.com)


def test_lateral_push_drives_zmp_far_from_reference(std_gains):
    """Preview control has no constraints: after a push the ZMP leaves the foot."""
    ref, single, t_walk = footstep_reference()
    t0, t1, foot = single[2]
    tp = t0 + 0.2
    dx = np.zeros((3, 2))
    dx[1, 1] = 0.3  # +0.3 m/s lateral CoM velocity
    T = t_walk + 3.0
    free = simulate_preview_control(ref, T, np.zeros((3, 2)), std_gains)
    push = simulate_preview_control(ref, T, np.zeros((3, 2)), std_gains, pushes=[(tp, dx)])
    dev_free = np.abs(free.zmp - free.zmp_ref)[:, 1]
    dev_push = np.abs(push.zmp - push.zmp_ref)[:, 1]
    after = push.t >= tp
    assert dev_push[after].max() > dev_free[after].max() + 0.05
    # the ZMP is far outside a 10 cm wide foot for a sizeable time
    ss = (push.t >= tp) & (push.t <= t1)
    assert np.abs(push.zmp[ss, 1] - foot[1]).max() > 0.05
    assert np.count_nonzero(dev_push[after] > 0.05) * std_gains.dt > 0.1
    # the push is opposed: the ZMP first moves to the pushed side (y > foot)
    k = int(round(tp / std_gains.dt))
    assert push.zmp[k + 1, 1] - foot[1] > 0.05
    # ... and the linear controller recovers the reference eventually
    assert dev_push[-1] < 1e-3
    np.testing.assert_allclose(push.com[-1, 0], free.com[-1, 0], atol=2e-3)


# ----------------------------------------------------------------------------- validation
def test_invalid_arguments(std_gains):
    with pytest.raises(ValueError):
        preview_gains(preview=0.0)
    with pytest.raises(ValueError):
        preview_gains(preview=1.6025)
    with pytest.raises(ValueError):
        preview_gains(R=0.0)
    with pytest.raises(ValueError):
        preview_gains(Qx=-np.eye(3))
    with pytest.raises(ValueError):
        preview_gains(Qx=np.eye(2))
    with pytest.raises(ValueError):
        cart_table_matrices(0.0, 0.8)
    with pytest.raises(ValueError):
        simulate_preview_control(lambda t: np.zeros((len(t), 2)), 1.0, np.zeros(3), std_gains)
    with pytest.raises(ValueError):
        simulate_preview_control(lambda t: np.zeros((len(t), 3)), 1.0, np.zeros((3, 2)), std_gains)
    with pytest.raises(ValueError):
        std_gains.Gd[0] = 1.0  # gains are read-only
