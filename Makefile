# Two entry points for a new user on a fresh machine:
#   make reproduce   set up .venv, run the paper's studies (figures, tables -> output/)
#   make test        set up .venv, lint, run the whole test suite on every core
#   make test-fast   the same without the tests marked slow
#   make wheel-check build the wheel, install it in a fresh venv, import and run it
# The studies beyond `make reproduce` run on every core (python -m studies.<study>
# --workers N for fewer) and resume where they stopped:
#   make convergence  numerical convergence (OUT/convergence)
#   make settling     the settling-time sweep (OUT/settling_time)
#   make monte-carlo  1000 runs of the Monte Carlo study (OUT/monte_carlo)
#   make past-condition  30 drawn disturbances past the observer's condition
#                     against brute force (OUT/past_condition)
#   make actuator-comparison  (30), the bounded robust controller and the
#                     sampled sliding mode on the same 1000 Monte Carlo rows
#                     (OUT/actuator_comparison)
#   make region-of-attraction  the bounded law's region of attraction with a
#                     constant level, computed and simulated (OUT/region_of_attraction)
#   make spatial-limits  (30), the bounded robust controller and the sampled
#                     sliding mode on the spatial benchmark behind torque and
#                     rate limits, 60 s (OUT/tables/spatial_limits.md)
#   make benchmark    the benchmark (OUT/benchmark)
#   make docs         the pages' generated tables and figures from OUT
#   make bit-identity BASE=REV  REV's runs against this tree's, bit for bit
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
OUT ?= output
# pytest-xdist workers: one per core unless told (make test JOBS=1). loadgroup:
# the tests that share an expensive module fixture (xdist_group) run on one
# worker, which computes it once.
JOBS ?= auto
PYTEST := MPLBACKEND=Agg $(BIN)/python -m pytest -n $(JOBS) --dist loadgroup

.PHONY: setup reproduce test test-fast wheel-check lint benchmark convergence \
	settling monte-carlo past-condition actuator-comparison region-of-attraction \
	spatial-limits docs bit-identity clean

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip
	$(BIN)/pip install -e '.[test]'
	touch $@

setup: $(BIN)/.installed

reproduce: setup
	$(BIN)/python -m studies --out $(OUT)

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint
	$(PYTEST)

test-fast: lint
	$(PYTEST) -m "not slow"

# Builds the wheel from this tree and checks it in a fresh venv outside the tree
# (tests/wheel_check.py).
wheel-check: setup
	$(BIN)/python tests/wheel_check.py

benchmark: setup
	$(BIN)/python -m studies.benchmark --out $(OUT)/benchmark

convergence: setup
	$(BIN)/python -m studies.convergence --out $(OUT)

settling: setup
	$(BIN)/python -m studies.settling_time --out $(OUT)

monte-carlo: setup
	$(BIN)/python -m studies.monte_carlo --runs 1000 --seed 1 --out $(OUT)

past-condition: setup
	$(BIN)/python -m studies.past_condition --out $(OUT)

actuator-comparison: setup
	$(BIN)/python -m studies.actuator_comparison --out $(OUT)

region-of-attraction: setup
	$(BIN)/python -m studies.region_of_attraction --out $(OUT)

spatial-limits: setup
	$(BIN)/python -m studies.spatial_limits --duration 60 --out $(OUT)

# Rewrites the generated tables of README.md and docs/*.md from the studies'
# outputs in $(OUT) and copies their figures to docs/figures (what is missing is
# kept and reported).
docs: setup
	$(BIN)/python -m studies.docs --out $(OUT)

clean:
	rm -rf $(VENV) $(OUT)

bit-identity: setup
	@test -n "$(BASE)" || { echo "usage: make bit-identity BASE=REV"; exit 2; }
	MPLBACKEND=Agg $(BIN)/python tests/bit_identity.py --base $(BASE)
