"""walkqp: linear MPC for humanoid walking and a benchmark of the QPs it produces.

One subpackage per stage of the data flow; a module imports only from its own
stage or an earlier one::

    mpc/       1  the walking controller: scenario, LIP model, gait and support
                  polygons, sampling schemes, the window QP, the closed loop
    solver/    2  the home-grown primal active-set method and the paper's hot start
    backends/  3  one adapter module per QP solver, the contract, the registry,
                  process isolation
    bench/     4  runner (replay, closed loop), rows, journal, metrics, solver sets,
                  export, atomic files
    report/    5  tables, Markdown reports, the paper's claims, figures, the checker
    studies/   6  the preview-control baseline, scaling in N, and later studies
    cli.py     7  ``walkqp-bench``

``walkqp.solve_qp`` is the home-grown primal active-set solver with a
qpsolvers-style signature (:func:`walkqp.solver.frontend.solve_qp`).
"""

from walkqp.solver import solve_qp

__all__ = ["solve_qp", "__version__"]
__version__ = "0.1.0"
