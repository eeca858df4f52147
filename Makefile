# Two entry points for a new user on a fresh machine:
#   make reproduce   set up .venv, run the paper's studies (figures, tables -> output/)
#   make test        set up .venv, lint, run the test suite
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
OUT ?= output

.PHONY: setup reproduce test lint benchmark docs clean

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

# Rewrites the generated tables of README.md and docs/*.md from the studies'
# outputs in $(OUT) and copies their figures to docs/figures (what is missing is
# kept and reported).
docs: setup
	$(BIN)/python -m studies.docs --out $(OUT)

clean:
	rm -rf $(VENV) $(OUT)
