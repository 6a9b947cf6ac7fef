"""The 3D linear inverted pendulum with piecewise-constant CoM jerk.

Eq. (1)-(8) of Dimitrov et al. (2008).  Per axis, the state is
``x_hat = [x, x_dot, x_ddot]`` and the input the jerk, constant over an
interval of length T_k::

    x_hat_{k+1} = A_k x_hat_k + B_k u_k            (3)
    z_k         = C x_hat_k,   C = [1, 0, -h/g]    (4)

Iterating (3) N times gives the condensed predictions of eq. (7)-(8)::

    Z = Ps x_hat_0 + Pu U

and the same form for the CoM position and velocity at the sample times.  Both
axes share the same matrices (the dynamics (1) are decoupled).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


def transition(T: float) -> tuple[np.ndarray, np.ndarray]:
    """A_k and B_k of eq. (3) for an interval of length ``T`` seconds.

    Returns
    -------
    A : (3, 3) array  ``[[1, T, T^2/2], [0, 1, T], [0, 0, 1]]``
    B : (3,) array    ``[T^3/6, T^2/2, T]``
    """
    A = np.array([[1.0, T, T * T / 2.0], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
    B = np.array([T**3 / 6.0, T * T / 2.0, T])
    return A, B


def output_row(h: float, g: float) -> np.ndarray:
    """C of eq. (4): the ZMP ``z = x - (h/g) x_ddot`` as a row ``[1, 0, -h/g]``."""
    return np.array([1.0, 0.0, -h / g])


def step(state: np.ndarray, jerk: np.ndarray, T: float) -> np.ndarray:
    """Integrate a constant jerk exactly over ``T`` (eq. 3).

    Parameters
    ----------
    state : (3,) or (3, 2) array, one column per axis.
    jerk : scalar or (2,) array, one jerk per axis.
    """
    A, B = transition(T)
    return A @ state + np.multiply.outer(B, jerk) if np.ndim(state) == 2 else A @ state + B * jerk


@dataclass(frozen=True)
class Prediction:
    """Condensed prediction matrices for one sampling sequence {T_k}.

    With x_hat_0 the state at the start of the window and U = [u_0..u_{N-1}]::

        Z     = Pzs x_hat_0 + Pzu U    (ZMP at t_1..t_N, eq. 7)
        S     = Pps x_hat_0 + Ppu U    (CoM position at t_1..t_N)
        S_dot = Pvs x_hat_0 + Pvu U    (CoM velocity at t_1..t_N)
        S_dd  = Pas x_hat_0 + Pau U    (CoM acceleration at t_1..t_N)

    ``Pzu`` is lower triangular; its diagonal is ``T_k^3/6 - (h/g) T_k``, which
    is nonzero for T_k < sqrt(6 h / g), so Pzu is invertible (Section III-D).
    """

    intervals: np.ndarray
    Pzs: np.ndarray
    Pzu: np.ndarray
    Pps: np.ndarray
    Ppu: np.ndarray
    Pvs: np.ndarray
    Pvu: np.ndarray
    Pas: np.ndarray
    Pau: np.ndarray


def predictions(intervals: Sequence[float], h: float, g: float) -> Prediction:
    """Build the condensed predictions (eq. 6-8) for an arbitrary {T_k}.

    Row k of ``Pxs`` is the k-th row of the product A_{k}...A_1 applied to the
    state; column j of row k of ``Pxu`` is ``(A_k...A_{j+2}) B_{j+1}``, i.e. the
    effect of the jerk of interval j on the state at t_k (0-based indices).
    """
    T = np.asarray(intervals, dtype=float)
    N = T.shape[0]
    C = output_row(h, g)
    # Phi[k] = A_k ... A_1 (state transition from t_0 to t_{k+1})
    states_s = np.empty((N, 3, 3))
    states_u = np.zeros((N, 3, N))
    Phi = np.eye(3)
    Gam = np.zeros((3, N))
    for k in range(N):
        A, B = transition(T[k])
        Phi = A @ Phi
        Gam = A @ Gam
        Gam[:, k] += B
        states_s[k] = Phi
        states_u[k] = Gam
    return Prediction(
        intervals=T.copy(),
        Pzs=np.einsum("j,kjs->ks", C, states_s),
        Pzu=np.einsum("j,kju->ku", C, states_u),
        Pps=states_s[:, 0, :].copy(),
        Ppu=states_u[:, 0, :].copy(),
        Pvs=states_s[:, 1, :].copy(),
        Pvu=states_u[:, 1, :].copy(),
        Pas=states_s[:, 2, :].copy(),
        Pau=states_u[:, 2, :].copy(),
    )


def zmp(state: np.ndarray, h: float, g: float) -> np.ndarray:
    """ZMP of eq. (1) for a (3,) or (3, 2) state: ``x - (h/g) x_ddot``."""
    return state[0] - (h / g) * state[2]
