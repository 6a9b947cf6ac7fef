"""Call overhead of HPIPM through CasADi's conic interface and through this project's ctypes path.

Not a test (no timing in tests): the measurement behind the choice of
:mod:`walkqp.backends.hpipm_c`.  Both paths solve the same 1-stage QP
(``min 1/2 u^2 - u + 1/2 x1^2``, ``x1 = u``, ``x1 <= 0.25``) side by side in
one process, so the difference is the per-call overhead::

    PYTHONPATH=. .venv/bin/python tests/hpipm_call_probe.py

It prints the mean time of a ``casadi.conic(..., "hpipm")`` call, of the
ctypes path's copy-in + solve + read-back (:class:`OcpQp`), and of
``d_ocp_qp_ipm_solve`` alone, and both paths' iteration counts; then a call of
FATROP (the wheel's other OCP solver, reachable only through
``casadi.conic(..., "fatrop")``) on the same QP.  CasADi's
interface (casadi/interfaces/hpipm/hpipm_interface.cpp) also creates HPIPM's
dimensions and QP anew on every call and bounds every variable with a finite
stand-in for infinity instead of masking the unused sides.
"""

from __future__ import annotations

import time

import numpy as np


def main(n: int = 3000) -> None:
    import casadi as ca

    from walkqp.backends.hpipm_c import OcpQp

    # CasADi's variable order per stage: [x_k, u_k]; x0 = 0 fixed by its bounds
    H = ca.sparsify(ca.DM([[1e-12, 0, 0], [0, 1, 0], [0, 0, 1]]))
    A = ca.sparsify(ca.DM([[1, 1, -1], [0, 0, 1]]))
    opts = {"N": 1, "nx": [1, 1], "nu": [1, 0], "ng": [0, 1], "print_time": False}
    solver = ca.conic("S", "hpipm", {"h": H.sparsity(), "a": A.sparsity()}, opts)
    inf = ca.inf
    args = dict(h=H, g=ca.DM([0, -1, 0]), a=A, lba=ca.DM([0, -inf]), uba=ca.DM([0, 0.25]),
                lbx=ca.DM([0, -inf, -inf]), ubx=ca.DM([0, inf, inf]))  # fmt: skip
    x_cas = np.array(solver(**args)["x"]).ravel()
    qp = OcpQp([0, 1], [1, 0], [0, 1], {"mode": "speed"})
    qp.B[0][:] = 1.0
    qp.R[0][:] = 1.0
    qp.r[0][:] = -1.0
    qp.Q[1][:] = 1.0
    qp.C[1][:] = 1.0
    qp.ug[1][:] = 0.25
    qp.load()
    status, iters = qp.solve()
    assert status == 0 and abs(qp.u[0][0] - 0.25) < 1e-6 and abs(x_cas[1] - 0.25) < 1e-6

    def mean(f) -> float:
        t = time.perf_counter()
        for _ in range(n):
            f()
        return (time.perf_counter() - t) / n

    t_cas = mean(lambda: solver(**args))
    t_ctypes = mean(lambda: (qp.load(), qp.solve()))
    t_solve = mean(qp.solve_only)
    print(f"casadi.conic('hpipm') call:        {t_cas * 1e6:8.1f} us "
          f"({solver.stats()['iter_count']} iterations)")  # fmt: skip
    print(f"ctypes load + solve + read back:   {t_ctypes * 1e6:8.1f} us ({iters} iterations)")
    print(f"ctypes d_ocp_qp_ipm_solve alone:   {t_solve * 1e6:8.1f} us")
    # FATROP, the other OCP solver in the wheel, through its conic plugin (the only way in)
    fat = ca.conic("F", "fatrop", {"h": H.sparsity(), "a": A.sparsity()},
                   {"print_time": False, "fatrop": {"print_level": 0}})  # fmt: skip
    x_fat = np.array(fat(**args)["x"]).ravel()
    assert abs(x_fat[1] - 0.25) < 1e-6
    t_fat = mean(lambda: fat(**args)) if n <= 500 else mean_n(lambda: fat(**args), 500)
    print(f"casadi.conic('fatrop') call:       {t_fat * 1e6:8.1f} us")


def mean_n(f, n: int) -> float:
    t = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - t) / n


if __name__ == "__main__":
    main()
