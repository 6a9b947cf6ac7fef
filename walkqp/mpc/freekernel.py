r"""The state-dependent numbers of a free-step window in one compiled pass.

:meth:`walkqp.mpc.freesteps.FreeStepBuilder.build` finds the per-window
polygons (the placed feet's rotated rectangles, a hull) with numpy; this
kernel then computes, per axis a (module docstring of
:mod:`walkqp.mpc.freesteps`),

    Z0 = Pzs x_hat                       (N, 2)   the ZMP of the free response
    ref_k = (f_a(k) + f_b(k)) / 2        the reference: a placed foot's centre
                                         (a = b), the middle of two, or 0
    h_r = b_r - a_r . Z0_{k_r}           the ZMP rows (eq. 5 about the state)
    q_U = alpha Pvu'(Pvs x_hat - V_ref) + beta Pzu'(Z0 - ref)
    q_F = -beta U_f'(Z0 - ref)

with the same products as the numpy expressions they replace (sums in the
order of the samples; the results agree with them to rounding), and gathers
each ZMP row's normal and offset from the table of the window's polygons.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def window_numbers(
    Pzs: np.ndarray,
    Pvs: np.ndarray,
    Pvu: np.ndarray,
    Pzu: np.ndarray,
    state: np.ndarray,
    vref: np.ndarray,
    sample_var: np.ndarray,
    m_f: int,
    alpha: float,
    beta: float,
    tab_n: np.ndarray,
    tab_b: np.ndarray,
    gather: np.ndarray,
    row_sample: np.ndarray,
    Pa: np.ndarray,
    ref_a: np.ndarray,
    ref_b: np.ndarray,
    run_len: np.ndarray,
    normals: np.ndarray,
    h: np.ndarray,
    q: np.ndarray,
) -> None:
    """Fill ``normals`` (m_z, 2), ``h[:m_z]`` and ``q`` (module docstring).

    ``sample_var[k]``: the free step of sample k's reference (U_f), -1 for none;
    ``tab_n``/``tab_b``: the polygons' normals and offsets, run by run;
    ``Pa``: the placed feet's centres (a zero row last), ``ref_a``/``ref_b`` per run.
    """
    N = Pzs.shape[0]
    Z0 = np.empty((N, 2))
    ez = np.empty((N, 2))
    ev = np.empty((N, 2))
    k = 0
    for i in range(run_len.shape[0]):
        rx = (Pa[ref_a[i], 0] + Pa[ref_b[i], 0]) / 2
        ry = (Pa[ref_a[i], 1] + Pa[ref_b[i], 1]) / 2
        for _ in range(run_len[i]):
            for a in range(2):
                z = Pzs[k, 0] * state[0, a] + Pzs[k, 1] * state[1, a] + Pzs[k, 2] * state[2, a]
                v = Pvs[k, 0] * state[0, a] + Pvs[k, 1] * state[1, a] + Pvs[k, 2] * state[2, a]
                Z0[k, a] = z
                ev[k, a] = v - vref[k, a]
            ez[k, 0] = Z0[k, 0] - rx
            ez[k, 1] = Z0[k, 1] - ry
            k += 1
    for r in range(gather.shape[0]):
        g = gather[r]
        ks = row_sample[r]
        nx, ny = tab_n[g, 0], tab_n[g, 1]
        normals[r, 0] = nx
        normals[r, 1] = ny
        h[r] = tab_b[g] - (nx * Z0[ks, 0] + ny * Z0[ks, 1])
    # Pvu' ev and Pzu' ez by rows of the lower triangles (contiguous): each sum still
    # adds its terms in the order of the samples
    sv = np.zeros((2, N))
    sz = np.zeros((2, N))
    for i in range(N):
        evx, evy, ezx, ezy = ev[i, 0], ev[i, 1], ez[i, 0], ez[i, 1]
        for j in range(i + 1):
            sv[0, j] += Pvu[i, j] * evx
            sv[1, j] += Pvu[i, j] * evy
            sz[0, j] += Pzu[i, j] * ezx
            sz[1, j] += Pzu[i, j] * ezy
    for a in range(2):
        for j in range(N):
            q[a * N + j] = alpha * sv[a, j] + beta * sz[a, j]
        for j in range(m_f):
            q[2 * N + a * m_f + j] = 0.0
        for i in range(N):
            j = sample_var[i]
            if j >= 0:
                q[2 * N + a * m_f + j] += ez[i, a]
        for j in range(m_f):
            q[2 * N + a * m_f + j] *= -beta


@njit(cache=True, nogil=True)
def write_G(
    Pzu: np.ndarray,
    row_sample: np.ndarray,
    row_normal: np.ndarray,
    flat: np.ndarray,
    src: np.ndarray,
    sign: np.ndarray,
    G: np.ndarray,
) -> None:
    """Write every entry of a free-step window's dense G (``G`` uninitialised, (m, n)).

    ZMP row r on sample k: ``[a_x Pzu_k, a_y Pzu_k, 0]``; the kinematic rows 0; then
    the entries in the step columns, ``G.flat[flat_i] = sign_i row_normal.flat[src_i]``
    (:func:`walkqp.mpc.freesteps.free_rows_G`).
    """
    N = Pzu.shape[0]
    m_z = row_sample.shape[0]
    n = G.shape[1]
    for r in range(m_z):
        k = row_sample[r]
        ax, ay = row_normal[r, 0], row_normal[r, 1]
        for c in range(N):
            p = Pzu[k, c]
            G[r, c] = ax * p
            G[r, N + c] = ay * p
        for c in range(2 * N, n):
            G[r, c] = 0.0
    for r in range(m_z, G.shape[0]):
        for c in range(n):
            G[r, c] = 0.0
    Gf = G.reshape(-1)
    rf = row_normal.reshape(-1)
    for i in range(flat.shape[0]):
        Gf[flat[i]] = sign[i] * rf[src[i]]
