# walkqp: every target sets itself up on a fresh machine.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MPLBACKEND := Agg

.PHONY: bench test lint quick closed-loop scale sweep realtime clean

$(STAMP): pyproject.toml native/qpoases_shim/src/qpoases_shim.cpp
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[solvers,test]'
	bash native/qpoases_shim/install.sh $(BIN)/python
	touch $(STAMP)

# walkqp-bench exits 1 when some backend failed some window (a recorded row, expected
# e.g. for first-order solvers at 1e-9 tolerances): the job itself succeeded.
OK1 = || [ $$? -eq 1 ]

# The full run: the five paper scenarios, each solve limited to 20 ms (the control
# period of the constant and variable schemes: a slower solve is of no use to this
# controller; backends with a time limit of their own stop there), the solver set's
# timed backends in pinned rounds (fresh worker processes each round, the rounds spread
# over each scenario's run), the others two combinations at once, each in its own worker
# process free to use both cores, between the rounds.  A combination over the limit on
# each of its first 30 windows is not solved on the other 270 (--give-up-after 30: its
# rows say so, status skipped): ECOS and QTQP have no time limit of their own and take
# 60-80 ms a window.  A window is solved up to 5 times, until its solves add up to more
# than 5 ms (--repeat-budget 0.005: a solve under 1.25 ms keeps its 5 repeats).
# The wall time of the committed run is in results/README.md.
bench: $(STAMP)
	$(BIN)/walkqp-bench --scenario nominal --scenario perturbed --scenario variable --scenario variable-perturbed --scenario fast --solvers default --time-limit 0.02 --give-up-after 30 --repeat-budget 0.005 --jobs 2 --out results $(OK1)

quick: $(STAMP)
	$(BIN)/walkqp-bench --scenario all --quick --solvers quick --out results-quick $(OK1)

closed-loop: $(STAMP)
	$(BIN)/walkqp-bench --scenario perturbed --mode closed-loop --solvers default --repeat 1 --out results/closed-loop $(OK1)

# The horizon study (issue 20, item 5): N = 16..300 samples of 20 ms (0.32 s to 6 s of preview)
# for solvers/scale.toml (walkqp guess and oracle, pyqpmad hot, HPIPM on the sparse form),
# 20 windows each: results/scale/ (scale.csv, scale_fits.csv, scale_crossover.csv, figures).
scale: $(STAMP)
	$(BIN)/walkqp-bench scale --solvers scale --n 16,25,50,75,100,150,200,300 --windows 20 --out results $(OK1)

# The push-recovery sweep (sweeps/push-recovery.toml: 8 directions x 5 magnitudes x 3 gait
# instants, 360 tasks) on a Dask LocalCluster, one single-threaded worker process per core:
# 10-11 CPU-s per cell measured (user + sys of quick runs), so about 11 minutes on 2 free cores.  The dense grid of issue 13
# (8 x 10 x 3, the paper's solver set) is sweeps/push-recovery-dense.toml: about 75 CPU-minutes,
# for a cluster (README, "Sweeps").  Results in results/sweep/push-recovery/.
sweep: $(STAMP)
	$(BIN)/walkqp-bench sweep push-recovery --out results $(OK1)

# Real-time budgets in closed loop: every budget-capable backend x iteration budgets
# 1, 2, 3, 5, 10, unlimited x perturbed, push-strong, variable-perturbed, two processes.
realtime: $(STAMP)
	$(BIN)/walkqp-bench realtime --out results/realtime --jobs 2

test: $(STAMP)
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check walkqp tests
	$(BIN)/ruff format --check walkqp tests

clean:
	rm -rf $(VENV) results-quick .pytest_cache build *.egg-info
