"""ZMP preview control (Kajita et al., ICRA 2003): the unconstrained baseline LMPC replaces.

Cart-table model, one axis
--------------------------
With the CoM at constant height ``h`` the horizontal CoM position ``c`` and the
ZMP ``p`` of the cart-table (3D linear inverted pendulum) obey
``p = c - (h/g) c_ddot``.  Taking the CoM jerk ``u = c_dddot`` as input and
sampling with control period ``dt`` (zero-order hold on the jerk)::

    x_{k+1} = A x_k + B u_k,      p_k = C x_k,      x = [c, c_dot, c_ddot]'

    A = [[1, dt, dt^2/2],   B = [dt^3/6,   C = [1, 0, -h/g].
         [0,  1, dt    ],        dt^2/2,
         [0,  0, 1     ]]        dt    ]

Both horizontal axes are independent copies of this system with the same gains.

Katayama's augmented system (Katayama et al. 1985; Kajita et al. 2003, eqs. 10-21)
---------------------------------------------------------------------------------
With the tracking error ``e_k = p_k - p^ref_k`` and the increments
``Dx_k = x_k - x_{k-1}``, ``Du_k = u_k - u_{k-1}``, the augmented state
``x~_k = [e_k; Dx_k]`` (dimension 4) evolves as::

    x~_{k+1} = A~ x~_k + B~ Du_k + I~ (-Dp^ref_{k+1})

    A~ = [[1, C A],   B~ = [C B],   I~ = [1, 0, 0, 0]',   F~ = [C A; A]
          [0,   A]]        [  B]

(so ``A~ = [I~  F~]``).  The cost ``J = sum_k Qe e_k^2 + Dx_k' Qx Dx_k + R Du_k^2``
i.e. ``Q~ = diag(Qe, Qx)`` is minimised by the LQ control with the stabilising
solution ``P`` of the discrete algebraic Riccati equation (DARE)::

    P = A~' P A~ - A~' P B~ (R + B~' P B~)^{-1} B~' P A~ + Q~,

    K = (R + B~' P B~)^{-1} B~' P A~ = [Gi, Gx],
    Gi = (R + B~' P B~)^{-1} B~' P I~,      Gx = (R + B~' P B~)^{-1} B~' P F~,

and the future reference increments are fed forward through the preview gains::

    A~c = A~ - B~ K,       X~_1 = -A~c' P I~,      X~_j = A~c' X~_{j-1},
    Gd(1) = -Gi,           Gd(j) = (R + B~' P B~)^{-1} B~' X~_{j-1},   j = 2..NL,

``NL = preview / dt``.  Summing ``Du`` gives the control law in absolute form::

    u_k = -Gi sum_{i<=k} (p_i - p^ref_i) - Gx x_k - sum_{j=1}^{NL} Gd(j) p^ref_{k+j}.

It is the exact infinite-horizon optimum when the reference is constant beyond
``k + NL``; it ignores the support-polygon constraints altogether, which is why a
disturbance can push the ZMP out of the feet (Dimitrov et al. 2008, Sec. II).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg

__all__ = [
    "PreviewGains",
    "PreviewRollout",
    "cart_table_matrices",
    "augmented_system",
    "preview_gains",
    "riccati_residual",
    "closed_loop_matrix",
    "preview_input",
    "simulate_preview_control",
]


def cart_table_matrices(
    dt: float, h: float, g: float = 9.81
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Discrete cart-table model of one axis.

    Parameters
    ----------
    dt : float
        Control period (s), > 0.
    h : float
        Constant CoM height (m), > 0.
    g : float
        Gravity (m/s^2), > 0.

    Returns
    -------
    A : (3, 3) ndarray
        ``[[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]]``.
    B : (3,) ndarray
        ``[dt^3/6, dt^2/2, dt]``.
    C : (3,) ndarray
        ``[1, 0, -h/g]`` so that the ZMP is ``p = C x``.
    """
    if not (dt > 0 and h > 0 and g > 0):
        raise ValueError(f"dt, h and g must be positive, got dt={dt}, h={h}, g={g}")
    A = np.array([[1.0, dt, dt * dt / 2.0], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    B = np.array([dt**3 / 6.0, dt * dt / 2.0, dt])
    C = np.array([1.0, 0.0, -h / g])
    return A, B, C


def augmented_system(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, Qe: float, Qx: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Katayama's augmented (error, increment) system.

    Parameters
    ----------
    A, B, C : ndarray
        Cart-table matrices, shapes (3, 3), (3,), (3,).
    Qe : float
        Weight of the squared ZMP error ``e_k^2``.
    Qx : (3, 3) ndarray
        Weight of the state increments ``Dx_k' Qx Dx_k``.

    Returns
    -------
    At : (4, 4) ndarray
        ``A~ = [[1, C A], [0, A]]``.
    Bt : (4, 1) ndarray
        ``B~ = [C B; B]``.
    It : (4, 1) ndarray
        ``I~ = [1, 0, 0, 0]'`` (how ``-Dp^ref_{k+1}`` enters).
    Ft : (4, 3) ndarray
        ``F~ = [C A; A]``, the last three columns of ``A~``.
    Qt : (4, 4) ndarray
        ``Q~ = diag(Qe, Qx)``.
    """
    B = np.asarray(B, dtype=float).reshape(3)
    C = np.asarray(C, dtype=float).reshape(3)
    Ft = np.vstack([C @ A, A])
    It = np.array([[1.0], [0.0], [0.0], [0.0]])
    At = np.hstack([It, Ft])
    Bt = np.concatenate([[C @ B], B]).reshape(4, 1)
    Qt = np.zeros((4, 4))
    Qt[0, 0] = Qe
    Qt[1:, 1:] = Qx
    return At, Bt, It, Ft, Qt


@dataclass(frozen=True, eq=False)
class PreviewGains:
    """Gains of the ZMP preview controller (same for both axes).

    Attributes
    ----------
    Gi : float
        Integral gain on ``sum_{i<=k} (p_i - p^ref_i)``.
    Gx : (3,) ndarray
        State feedback gain on ``x_k = [c, c_dot, c_ddot]``.
    Gd : (NL,) ndarray
        Preview gains ``Gd(1..NL)`` on ``p^ref_{k+1..k+NL}`` (``Gd[0] = -Gi``).
    P : (4, 4) ndarray
        Stabilising solution of the DARE of the augmented system.
    A, B, C : ndarray
        Cart-table matrices, shapes (3, 3), (3,), (3,).
    dt, h, g : float
        Control period, CoM height, gravity.
    Qe : float
        ZMP-error weight.
    Qx : (3, 3) ndarray
        State-increment weight.
    R : float
        Jerk-increment weight.
    """

    Gi: float
    Gx: np.ndarray
    Gd: np.ndarray
    P: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    dt: float
    h: float
    g: float
    Qe: float = 1.0
    Qx: np.ndarray | None = None
    R: float = 1e-6

    def __post_init__(self) -> None:
        for name in ("Gx", "Gd", "P", "A", "B", "C", "Qx"):
            arr = getattr(self, name)
            if isinstance(arr, np.ndarray):
                arr.setflags(write=False)

    @property
    def NL(self) -> int:
        """Number of preview samples ``NL = preview / dt``."""
        return int(self.Gd.shape[0])

    @property
    def preview(self) -> float:
        """Preview time ``NL * dt`` (s)."""
        return self.NL * self.dt

    @property
    def K(self) -> np.ndarray:
        """Augmented LQ gain ``K = [Gi, Gx]``, shape (4,)."""
        return np.concatenate([[self.Gi], self.Gx])


def preview_gains(
    dt: float = 0.005,
    h: float = 0.814,
    g: float = 9.81,
    preview: float = 1.6,
    Qe: float = 1.0,
    Qx: np.ndarray | None = None,
    R: float = 1e-6,
) -> PreviewGains:
    """Compute the preview-control gains from the DARE (Kajita et al. 2003).

    Parameters
    ----------
    dt : float
        Control period (s).
    h : float
        CoM height (m).
    g : float
        Gravity (m/s^2).
    preview : float
        Preview time (s); ``NL = round(preview / dt)`` samples (must be an
        integer multiple of ``dt`` to 1e-9 relative, and >= dt).
    Qe : float
        Weight of ``e_k^2``, > 0.
    Qx : (3, 3) array_like or None
        Symmetric PSD weight of ``Dx_k``; ``None`` means zeros (Kajita's choice).
    R : float
        Weight of ``Du_k^2``, > 0.

    Returns
    -------
    PreviewGains
        ``Gi``, ``Gx``, ``Gd`` as defined in the module docstring, with ``P``
        the stabilising DARE solution (from ``scipy.linalg.solve_discrete_are``).
    """
    if not (Qe > 0 and R > 0):
        raise ValueError(f"Qe and R must be positive, got Qe={Qe}, R={R}")
    A, B, C = cart_table_matrices(dt, h, g)
    Qx_arr = np.zeros((3, 3)) if Qx is None else np.array(Qx, dtype=float)
    if Qx_arr.shape != (3, 3):
        raise ValueError(f"Qx must be 3x3, got shape {Qx_arr.shape}")
    if not np.allclose(Qx_arr, Qx_arr.T, atol=1e-12 * (1 + np.abs(Qx_arr).max())):
        raise ValueError("Qx must be symmetric")
    Qx_arr = 0.5 * (Qx_arr + Qx_arr.T)
    if np.linalg.eigvalsh(Qx_arr).min() < -1e-12 * (1 + np.abs(Qx_arr).max()):
        raise ValueError("Qx must be positive semidefinite")
    ratio = preview / dt
    NL = int(round(ratio))
    if NL < 1 or abs(ratio - NL) > 1e-9 * max(1.0, ratio):
        raise ValueError(f"preview ({preview}) must be a positive multiple of dt ({dt})")

    At, Bt, It, Ft, Qt = augmented_system(A, B, C, Qe, Qx_arr)
    Rm = np.array([[float(R)]])
    P = scipy.linalg.solve_discrete_are(At, Bt, Qt, Rm)
    P = 0.5 * (P + P.T)

    S = float(R + (Bt.T @ P @ Bt)[0, 0])  # R + B~' P B~ (scalar)
    Gi = float((Bt.T @ P @ It)[0, 0]) / S
    Gx = (Bt.T @ P @ Ft).reshape(3) / S
    K = np.concatenate([[Gi], Gx]).reshape(1, 4)
    Ac = At - Bt @ K

    Gd = np.empty(NL)
    Gd[0] = -Gi
    X = -Ac.T @ P @ It  # X~_1
    for j in range(1, NL):  # Gd(j+1) = S^{-1} B~' X~_j
        Gd[j] = float((Bt.T @ X)[0, 0]) / S
        X = Ac.T @ X

    return PreviewGains(
        Gi=Gi,
        Gx=Gx,
        Gd=Gd,
        P=P,
        A=A,
        B=B,
        C=C,
        dt=float(dt),
        h=float(h),
        g=float(g),
        Qe=float(Qe),
        Qx=Qx_arr,
        R=float(R),
    )


def _augmented_of(gains: PreviewGains):
    Qx = np.zeros((3, 3)) if gains.Qx is None else gains.Qx
    return augmented_system(gains.A, gains.B, gains.C, gains.Qe, Qx)


def riccati_residual(gains: PreviewGains) -> float:
    """Max-abs residual of the DARE at ``gains.P``.

    Returns
    -------
    float
        ``max |A~' P A~ - A~' P B~ (R + B~' P B~)^{-1} B~' P A~ + Q~ - P|``,
        with ``A~, B~, Q~`` rebuilt from ``gains.A, B, C, Qe, Qx`` (not taken
        from the solver), in absolute units (divide by ``|P|`` for relative).
    """
    At, Bt, _, _, Qt = _augmented_of(gains)
    P = gains.P
    S = gains.R + Bt.T @ P @ Bt
    PA = Bt.T @ P @ At
    res = At.T @ P @ At - PA.T @ np.linalg.solve(S, PA) + Qt - P
    return float(np.abs(res).max())


def closed_loop_matrix(gains: PreviewGains) -> np.ndarray:
    """Closed-loop augmented matrix ``A~c = A~ - B~ [Gi, Gx]``, shape (4, 4)."""
    At, Bt, _, _, _ = _augmented_of(gains)
    return At - Bt @ gains.K.reshape(1, 4)


def preview_input(
    gains: PreviewGains,
    x: np.ndarray,
    err_sum: np.ndarray | float,
    zmp_ref_future: np.ndarray,
) -> np.ndarray:
    """Preview-control jerk for the current step.

    ``u_k = -Gi * err_sum - Gx x_k - sum_{j=1}^{NL} Gd(j) p^ref_{k+j}``.

    Parameters
    ----------
    gains : PreviewGains
    x : (3,) or (3, n_axes) ndarray
        Current state(s) ``[c, c_dot, c_ddot]``.
    err_sum : float or (n_axes,) ndarray
        ``sum_{i<=k} (p_i - p^ref_i)``, including the current step.
    zmp_ref_future : (NL,) or (NL, n_axes) ndarray
        ``p^ref_{k+1}, ..., p^ref_{k+NL}``.

    Returns
    -------
    ndarray
        ``u_k``, shape () or (n_axes,).
    """
    zf = np.asarray(zmp_ref_future, dtype=float)
    if zf.shape[0] != gains.NL:
        raise ValueError(f"need NL={gains.NL} future reference samples, got {zf.shape[0]}")
    return -gains.Gi * np.asarray(err_sum) - gains.Gx @ np.asarray(x) - gains.Gd @ zf


@dataclass
class PreviewRollout:
    """Closed-loop trajectories of the preview controller on the control grid.

    Attributes
    ----------
    t : (K,) ndarray
        Times ``t_k = k dt``, k = 0..K-1, ``t_{K-1} ~ t_end``.
    com : (K, 3, 2) ndarray
        States ``[pos, vel, acc] x [x, y]`` at ``t_k`` (after any push at ``t_k``).
    zmp : (K, 2) ndarray
        ``p_k = C x_k`` per axis.
    zmp_ref : (K, 2) ndarray
        Reference ``p^ref_k``.
    jerk : (K, 2) ndarray
        Applied jerk ``u_k`` on ``[t_k, t_{k+1})``.
    """

    t: np.ndarray
    com: np.ndarray
    zmp: np.ndarray
    zmp_ref: np.ndarray
    jerk: np.ndarray


def simulate_preview_control(
    zmp_ref: Callable[[np.ndarray], np.ndarray],
    t_end: float,
    x0: np.ndarray,
    gains: PreviewGains,
    pushes: Sequence[tuple[float, np.ndarray]] = (),
    integrator_init: Literal["zero", "rest"] = "zero",
) -> PreviewRollout:
    """Closed-loop simulation of ZMP preview control on both axes.

    For k = 0..K-1 (``K = round(t_end/dt) + 1``): add the jumps of the pushes
    whose time rounds to step k to the state, then ``p_k = C x_k``,
    ``E_k = E_{k-1} + (p_k - p^ref_k)`` (``E_{-1} = 0``),
    ``u_k = -Gi E_k - Gx x_k - sum_{j=1}^{NL} Gd(j) p^ref_{k+j}`` and
    ``x_{k+1} = A x_k + B u_k``, per axis.

    With ``integrator_init="zero"`` this is Kajita's absolute form with
    ``E_{-1} = 0``.  Because the preview is truncated at NL, ``Gx[0] + sum_j Gd(j)``
    is not 0 (about 0.4 % of ``Gx[0]`` for the standard gains), so starting at
    rest on a reference ``p != 0`` already gives a jerk kick
    ``u_0 = -(Gx[0] + sum_j Gd(j)) p`` (about 1 cm ZMP transient for p = 0.1 m),
    and a reference change already inside the preview at t = 0 gives another.
    ``integrator_init="rest"`` instead sets
    ``E_{-1} = -(Gx x_0 + sum_{j=1}^{NL} Gd(j) p^ref_{j-1}) / Gi`` so that the
    law would give zero jerk one step before the start; the rollout is then
    Katayama's increment form ``Du_k = -Gi e_k - Gx Dx_k - sum_j Gd(j) Dp^ref_{k+j}``
    started with ``u_{-1} = 0`` and ``Dx_0 = 0``: standing still on a constant
    reference stays exactly still.
    The gains have no notion of the support polygon: after a push the ZMP can
    leave the feet by far (Dimitrov et al. 2008, Sec. II).

    Parameters
    ----------
    zmp_ref : callable
        ``zmp_ref(times) -> (len(times), 2)`` reference ZMP; it is evaluated on
        the control grid up to ``t_end + NL dt`` (the preview).
    t_end : float
        Final time (s), >= 0.
    x0 : (3, 2) ndarray
        Initial ``[pos, vel, acc] x [x, y]``.
    gains : PreviewGains
    pushes : sequence of (t_p, dx)
        ``dx`` (3, 2) added to the state at the grid step ``round(t_p/dt)``
        (before that step's control); pushes outside ``[0, t_end]`` are ignored.
    integrator_init : {"zero", "rest"}
        Initial error integral ``E_{-1}``, see above.

    Returns
    -------
    PreviewRollout
    """
    dt, NL = gains.dt, gains.NL
    x = np.array(x0, dtype=float)
    if x.shape != (3, 2):
        raise ValueError(f"x0 must have shape (3, 2), got {x.shape}")
    if t_end < 0:
        raise ValueError("t_end must be >= 0")
    K = int(round(t_end / dt)) + 1
    t_all = np.arange(K + NL) * dt
    ref = np.asarray(zmp_ref(t_all), dtype=float)
    if ref.shape != (K + NL, 2):
        raise ValueError(f"zmp_ref must return shape ({K + NL}, 2), got {ref.shape}")

    jumps = np.zeros((K, 3, 2))
    for t_p, dx in pushes:
        k = int(round(t_p / dt))
        if 0 <= k < K:
            jumps[k] += np.asarray(dx, dtype=float).reshape(3, 2)

    # feed-forward term sum_j Gd(j) p^ref_{k+j} for all k at once: (K, 2)
    windows = np.lib.stride_tricks.sliding_window_view(ref[1:], NL, axis=0)  # (K, 2, NL)
    ff = windows[:K] @ gains.Gd

    A, B, C, Gi, Gx = gains.A, gains.B, gains.C, gains.Gi, gains.Gx
    com = np.empty((K, 3, 2))
    zmp = np.empty((K, 2))
    jerk = np.empty((K, 2))
    if integrator_init == "zero":
        err_sum = np.zeros(2)
    elif integrator_init == "rest":
        err_sum = -(Gx @ x + gains.Gd @ ref[:NL]) / Gi
    else:
        raise ValueError(f"integrator_init must be 'zero' or 'rest', got {integrator_init!r}")
    for k in range(K):
        x = x + jumps[k]
        p = C @ x
        err_sum = err_sum + (p - ref[k])
        u = -Gi * err_sum - Gx @ x - ff[k]
        com[k] = x
        zmp[k] = p
        jerk[k] = u
        x = A @ x + np.outer(B, u)
    return PreviewRollout(t=t_all[:K].copy(), com=com, zmp=zmp, zmp_ref=ref[:K].copy(), jerk=jerk)
