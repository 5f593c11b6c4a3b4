# Two commands on a fresh machine with Python 3.11: `make demo` and `make test`.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
RESULTS := results

.PHONY: demo test test-fast lint warmup docs bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade "pip>=24"

# the exact versions the suite ran with (constraints.txt); pyproject.toml holds ranges
$(VENV)/.stamp-run: pyproject.toml constraints.txt | $(BIN)/python
	$(BIN)/pip install --quiet -c constraints.txt -e .
	touch $@

$(VENV)/.stamp-dev: pyproject.toml constraints.txt | $(BIN)/python
	$(BIN)/pip install --quiet -c constraints.txt -e ".[dev]"
	touch $@ $(VENV)/.stamp-run

demo: $(VENV)/.stamp-run
	@echo "the first run of this version on this machine compiles its kernels (about half a minute); later runs load them"
	$(BIN)/gaintune batch studies/examples/quick.yaml --out $(RESULTS)

# every kernel compiled once, in parallel, before the suite needs them (`gaintune warmup`)
warmup: $(VENV)/.stamp-run
	$(BIN)/gaintune warmup --arm

# mkdocs --strict: a broken link, anchor or API reference in the manual fails (site/, git-ignored)
lint: $(VENV)/.stamp-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/lint-imports --no-cache
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet

# the suite over two processes (pytest-xdist): most of its time is spent waiting on
# servers, workers and subprocesses, and the 2-core CI machine was half idle
# lint (one core, mostly mypy) and the warmup (a process per core) side by side: about
# 50 s and 20 s from a fresh clone, 55 s together
test: $(VENV)/.stamp-dev
	$(MAKE) --no-print-directory -j2 lint warmup
	$(BIN)/pytest -n 2 --durations=25

test-fast: $(VENV)/.stamp-dev
	$(BIN)/pytest -n 2 -m "not slow"

# preview the manual at http://127.0.0.1:8000 while editing docs/
docs: $(VENV)/.stamp-dev
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs serve

bench: $(VENV)/.stamp-run
	$(BIN)/python -m benchmarks.sim_throughput
	$(BIN)/python -m benchmarks.time_to_tune

clean:
	rm -rf $(VENV) $(RESULTS) site .pytest_cache .mypy_cache .ruff_cache
