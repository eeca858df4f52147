# Two entry points for a new user on a fresh machine:
#   make reproduce   set up .venv, run the paper's studies (figures, tables -> output/)
#   make test        set up .venv, lint, run the test suite
# The studies beyond `make reproduce` run on every core (python -m studies.<study>
# --workers N for fewer) and resume where they stopped:
#   make convergence  numerical convergence (OUT/convergence)
#   make settling     the settling-time sweep (OUT/settling_time)
#   make monte-carlo  1000 runs of the Monte Carlo study (OUT/monte_carlo)
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
OUT ?= output

.PHONY: setup reproduce test lint benchmark convergence settling monte-carlo \
	readme-figures clean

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
	MPLBACKEND=Agg $(BIN)/python -m pytest

benchmark: setup
	$(BIN)/python -m studies.benchmark --out $(OUT)/benchmark

convergence: setup
	$(BIN)/python -m studies.convergence --out $(OUT)

settling: setup
	$(BIN)/python -m studies.settling_time --out $(OUT)

monte-carlo: setup
	$(BIN)/python -m studies.monte_carlo --runs 1000 --seed 1 --out $(OUT)

# Copies the PNG figures of the last `make reproduce` to docs/figures, which the
# README shows.
readme-figures:
	mkdir -p docs/figures
	cp $(OUT)/figures/*.png $(OUT)/convergence/figures/convergence.png docs/figures/

clean:
	rm -rf $(VENV) $(OUT)
