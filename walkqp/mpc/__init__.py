"""Stage 1 of the data flow: the walking controller (Dimitrov et al., ICRA 2008, Sec. II-III).

=================  ==========================================================
module             what it holds
=================  ==========================================================
``scenario``       a walking scenario (TOML), validated key by key
``model``          the 3D LIP with piecewise-constant jerk (eq. 3-4), predictions (7-8)
``gait``           the footstep plan and support polygons as rows (eq. 5)
``plan``           footstep plans from a path: straight, arcs, segments (feet with a yaw)
``sampling``       constant, variable (III-E.2) and fast (III-E.1) sampling schemes
``qp``             :class:`WindowQP`, one window's QP (9)-(12) and its layout
``window``         :class:`WindowBuilder`: the window QP from the state, with
                   everything that depends only on the sampling precomputed
``ocp``            :class:`WindowOCP`: one window as stages (A_k, B_k, rows per
                   sample, weights, state), what every form of its QP assembles
``sparse``         the multiple-shooting form: states and jerks, dynamics as rows
``partial``        partial condensing in blocks of M stages
``assembly``       what a form fills in: shared matrices, the state's affine part
``forms``          formulation names, :class:`FormedQP`, :class:`FormBuilder`
``footplan``       the plan of a free-footstep walk: placed feet, yaws fixed before
                   the QP, reach polygons, each phase's support polygon
``freesteps``      automatic footstep placement (Herdt et al. 2010): the windows
                   whose next footsteps are variables, their precomputation and build
``freekernel``     a free-step window's state-dependent h and q, and its dense G, compiled
``closedloop``     the receding-horizon loop: pushes, falls, infeasible windows,
                   free steps placed at touchdown
=================  ==========================================================

Nothing here imports a solver adapter: a closed loop takes any
``solve(qp) -> StepResult`` callable (the exact reference is quadprog).
"""
