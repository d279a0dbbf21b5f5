# Every target bootstraps .venv on a fresh machine that has only Python 3.11+ and make.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test check bench clean warm

$(STAMP): pyproject.toml
	@echo "make: installing antfleet and its dependencies into $(VENV) (a few minutes the first time)"
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# The planner's numba kernels compile once into the cache (about a minute on 2 cores),
# so no demo, fleet or test waits for them; a warm cache makes this a second's check.
warm: $(STAMP)
	$(BIN)/antfleet warmup

demo: warm
	$(BIN)/antfleet demo --out demo-out

test: warm
	$(BIN)/python -m pytest -q

check: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy

bench: warm
	$(BIN)/python -m pip install --quiet -e '.[dev,bench]'
	$(BIN)/python -m benchmarks.run_all

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .mypy_cache .ruff_cache
