"""Stage 6 of the data flow: studies built on the benchmark.

=================  ==========================================================
module             what it holds
=================  ==========================================================
``preview``        Kajita's ZMP preview control (the baseline controller)
``baseline``       preview control against LMPC on the same plan and pushes
``scaling``        time against the horizon length N (``walkqp-bench scale``)
``realtime``       closed loop under iteration budgets (``walkqp-bench realtime``)
=================  ==========================================================
"""
