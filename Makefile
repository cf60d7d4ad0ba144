# sh60_rotor developer entry points. `make test` creates .venv on first use.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin

export MPLBACKEND = Agg
export OPENBLAS_NUM_THREADS ?= 1
# pytest-xdist workers, one test file each at a time (module fixtures start their nodes
# once); 0 runs the suite in this process. `make test`: four on a 2-core machine, since the
# node tests spend much of their time waiting on the graph (real-time streams, discovery)
# and two workers left the cores a quarter idle (fresh clone, atlas built in the run: 2
# workers 773 s wall for 1.56 cores, 4 workers 589 s for 1.87). `make test-fast` is
# CPU-bound numerics: two (side by side, 4 workers 133-139 s, 2 workers 117-124 s)
TEST_WORKERS ?= 4
FAST_TEST_WORKERS ?= 2
PYTEST_PARALLEL = -n $(TEST_WORKERS) --dist loadfile

.PHONY: venv demo test test-fast lint types check docs bench colcon-check clean

venv: $(VENV)/.stamp

$(VENV)/.stamp: requirements.txt setup.py
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q -r requirements.txt
	$(BIN)/pip install -q -e .
	touch $@

demo: $(VENV)/.stamp
	$(BIN)/rotor_demo

# the full suite (what CI runs)
test: $(VENV)/.stamp
	$(BIN)/python -m pytest -q $(PYTEST_PARALLEL)

# everyday tier (about 1.2 minutes): no slow physics, no ROS graph
test-fast: $(VENV)/.stamp
	$(BIN)/python -m pytest -q -n $(FAST_TEST_WORKERS) --dist loadfile -m "not slow and not node and not bench"

lint: $(VENV)/.stamp
	$(BIN)/ruff check .

# static types of the ROS-free packages (mypy.ini)
types: $(VENV)/.stamp
	$(BIN)/mypy

check: lint types test

# regenerate docs/parameters.md from the two parameter schemas (a test fails on drift)
docs: $(VENV)/.stamp
	$(BIN)/python -m rotor_hums.param_docs

# this tree's speed figures (rotor_bench), then the speed-measurement tests (marker bench);
# against an old commit: $(BIN)/rotor_benchmark --compare --against COMMIT
bench: $(VENV)/.stamp
	$(BIN)/rotor_benchmark
	$(BIN)/python -m pytest -q -m bench

colcon-check:
	PYTHON=$(PYTHON) bash tools/colcon_check.sh

clean:
	rm -rf $(VENV) .venv-colcon build install log *.egg-info .pytest_cache
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
