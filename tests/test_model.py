import numpy as np
import pytest

from walkqp.mpc.model import output_row, predictions, step, transition


@pytest.mark.parametrize("seed", range(5))
def test_predictions_match_step_by_step_integration(seed):
    rng = np.random.default_rng(seed)
    N = int(rng.integers(5, 40))
    T = rng.choice([0.005, 0.02, 0.04, 0.06], size=N) * rng.uniform(0.5, 1.5, size=N)
    h, g = 0.814, 9.81
    pred = predictions(T, h, g)
    x0 = rng.normal(size=3)
    U = rng.normal(size=N) * 10
    C = output_row(h, g)
    s = x0.copy()
    zs, ps, vs, acc = [], [], [], []
    for k in range(N):
        A, B = transition(T[k])
        s = A @ s + B * U[k]
        zs.append(C @ s)
        ps.append(s[0])
        vs.append(s[1])
        acc.append(s[2])
    np.testing.assert_allclose(pred.Pzs @ x0 + pred.Pzu @ U, zs, rtol=0, atol=1e-12)
    np.testing.assert_allclose(pred.Pps @ x0 + pred.Ppu @ U, ps, rtol=0, atol=1e-12)
    np.testing.assert_allclose(pred.Pvs @ x0 + pred.Pvu @ U, vs, rtol=0, atol=1e-12)
    np.testing.assert_allclose(pred.Pas @ x0 + pred.Pau @ U, acc, rtol=0, atol=1e-12)


def test_transition_is_exact_integration_of_constant_jerk():
    T, j = 0.037, 3.0
    x0 = np.array([0.1, -0.2, 0.5])
    A, B = transition(T)
    x1 = A @ x0 + B * j
    assert np.isclose(x1[0], x0[0] + x0[1] * T + x0[2] * T**2 / 2 + j * T**3 / 6)
    assert np.isclose(x1[1], x0[1] + x0[2] * T + j * T**2 / 2)
    assert np.isclose(x1[2], x0[2] + j * T)
    both = step(np.column_stack([x0, x0]), np.array([j, -j]), T)
    assert np.allclose(both[:, 0], x1)
    assert np.allclose(both[:, 1], A @ x0 - B * j)


def test_pzu_is_lower_triangular_and_invertible():
    pred = predictions([0.02] * 75, 0.814, 9.81)
    assert np.allclose(np.triu(pred.Pzu, 1), 0)
    assert np.allclose(np.diag(pred.Pzu), 0.02**3 / 6 - 0.814 / 9.81 * 0.02)
