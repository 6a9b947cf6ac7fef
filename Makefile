# walkqp: every target sets itself up on a fresh machine.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MPLBACKEND := Agg

.PHONY: bench bench-walks test test-kernels lint quick closed-loop scale sweep realtime clean

$(STAMP): pyproject.toml native/qpoases_shim/src/qpoases_shim.cpp
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[solvers,test]'
	bash native/qpoases_shim/install.sh $(BIN)/python
	touch $(STAMP)

# walkqp-bench exits 0 when the run completed, failed rows included (they are results,
# each with its reason; --strict would make them exit 1), 4 when a backend's own times
# were far below the harness clock (the timings cannot be trusted), 2 / 3 bad input /
# a write failure: every non-zero status stops make.
#
# The full run: the five paper scenarios, turning and free-steps (issue 21) with the plain command's defaults (walkqp-bench
# --help), except the time limit: every solve limited to 20 ms (the control period of the
# constant and variable schemes: a slower solve is of no use to this controller; backends
# with a time limit of their own stop there), fast sampling included, as in the committed
# results (its own default would be its 5 ms control period), the solver set's
# timed backends in pinned rounds (fresh worker processes each round, the rounds spread
# over each scenario's run), the others two combinations at once, each in its own worker
# process free to use both cores, between the rounds.  A combination over the limit on
# each of its first 30 windows is not solved on the other 270 (--give-up-after 30: its
# rows say so, status skipped): ECOS and QTQP have no time limit of their own and take
# 60-80 ms a window.  A window is solved up to 5 times, until its solves add up to more
# than 2 ms (--repeat-budget 0.002: a solve under 0.4 ms keeps its 5 repeats).
# These are the defaults, --jobs one per available core (2 here).
# The wall time of the committed run is in results/README.md.
bench: $(STAMP)
	$(BIN)/walkqp-bench --scenario nominal --scenario perturbed --scenario variable --scenario variable-perturbed --scenario fast --scenario turning --scenario free-steps --solvers default --time-limit 0.02 --out results

# The two perturbed walks of issue 21 (turning-perturbed, free-steps-perturbed: the
# perturbed scenario's push on a turning walk and on free footsteps) with make bench's
# flags, into the same results/ (the report then covers all nine built-in walks but
# push-strong): kept out of make bench, whose budget is 15 minutes; about 4 minutes.
bench-walks: $(STAMP)
	$(BIN)/walkqp-bench --scenario turning-perturbed --scenario free-steps-perturbed --solvers default --time-limit 0.02 --out results

quick: $(STAMP)
	$(BIN)/walkqp-bench --scenario all --quick --solvers quick --out results-quick

# closed loop: a 1 s limit, as in the committed results/closed-loop (with the 20 ms default,
# backends with a limit of their own would stop there and end their rollouts)
closed-loop: $(STAMP)
	$(BIN)/walkqp-bench --scenario perturbed --mode closed-loop --solvers default --repeat 1 --time-limit 1 --out results/closed-loop

# The horizon study (issue 20, item 5): N = 16..300 samples of 20 ms (0.32 s to 6 s of preview)
# for solvers/scale.toml (walkqp guess and oracle, pyqpmad hot, HPIPM on the sparse form),
# 20 windows each: results/scale/ (scale.csv, scale_fits.csv, scale_crossover.csv, figures).
scale: $(STAMP)
	$(BIN)/walkqp-bench scale --solvers scale --n 16,25,50,75,100,150,200,300 --windows 20 --out results

# The push-recovery sweep (sweeps/push-recovery.toml: 8 directions x 5 magnitudes x 3 gait
# instants, 360 tasks) on a Dask LocalCluster, one single-threaded worker process per core:
# 10-11 CPU-s per cell measured (user + sys of quick runs), so about 11 minutes on 2 free cores.  The dense grid of issue 13
# (8 x 10 x 3, the paper's solver set) is sweeps/push-recovery-dense.toml: about 75 CPU-minutes,
# for a cluster (README, "Sweeps").  Results in results/sweep/push-recovery/.
sweep: $(STAMP)
	$(BIN)/walkqp-bench sweep push-recovery --out results

# Real-time budgets in closed loop: every budget-capable backend x iteration budgets
# 1, 2, 3, 5, 10, unlimited x perturbed, push-strong, variable-perturbed, two processes.
realtime: $(STAMP)
	$(BIN)/walkqp-bench realtime --out results/realtime --jobs 2

test: $(STAMP)
	$(BIN)/python -m pytest

# The numerics tests (solver, hot start, structured/compiled agreement, accuracy) once per
# OpenBLAS kernel this CPU can run (OPENBLAS_CORETYPE; kernels that die with SIGILL are
# skipped, and named): the solver's verdicts must not depend on the BLAS kernel (issue 22).
# Only this target sets OPENBLAS_CORETYPE; `make test` runs under the kernel OpenBLAS picks.
test-kernels: $(STAMP)
	$(BIN)/python tests/kernels.py

lint: $(STAMP)
	$(BIN)/ruff check walkqp tests
	$(BIN)/ruff format --check walkqp tests

clean:
	rm -rf $(VENV) results-quick .pytest_cache build *.egg-info
