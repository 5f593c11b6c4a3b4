# Two commands on a fresh machine with Python 3.11: `make demo` and `make test`.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
RESULTS := results

.PHONY: demo test suite lint-beside test-fast lint warmup docs bench clean

# uv installs the packages: it downloads and unpacks them in parallel, where pip does one
# at a time (the dev install alone from an empty cache on the loaded 2-core machine, no
# byte-code: 26 s against pip's 130 s, the same 150 packages; the whole install in CI,
# byte-code and PyTorch's pip included, 61 s against 59 s, and 28 s once PyTorch came
# without byte-code); pip puts in uv itself and PyTorch (below).
# --compile-bytecode: pip writes the packages' .pyc at install and uv does not; where
# Python writes none either (PYTHONDONTWRITEBYTECODE, as on the CI machine) every
# process would compile numpy, scipy, numba... from source at each import (the suite
# took 935 s instead of 420)
$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade -c constraints.txt "pip>=24" uv

UV := $(BIN)/uv pip install --quiet --compile-bytecode --python $(BIN)/python -c constraints.txt

# the exact versions the suite ran with (constraints.txt); pyproject.toml holds ranges
$(VENV)/.stamp-run: pyproject.toml constraints.txt | $(BIN)/python
	$(UV) -e .
	touch $@

# the dev tools and the gp extra (PyTorch, for Optuna's GP engine). PyTorch comes through
# pip, which finds the CPU build where the machine's pip configuration keeps it (uv reads
# no pip configuration, and PyPI's torch of that version is a CUDA build of several GB).
# Nothing else needs it or the packages only it needs, so that pip runs beside uv
# (--no-deps: they are listed here, their versions come from constraints.txt). Neither
# can judge the venv while the other writes to it (pip's --no-warn-conflicts); `pip
# check` checks the whole of it after both. --no-compile: the byte-code of PyTorch and
# sympy took 15 of that pip's 21 s, and only the few test processes that try the gp
# engine import them (about 2 s more each where Python writes no byte-code)
GP := torch filelock sympy mpmath networkx setuptools
$(VENV)/.stamp-dev: pyproject.toml constraints.txt | $(BIN)/python
	$(BIN)/pip install --quiet --no-warn-conflicts --no-compile -c constraints.txt --no-deps $(GP) & gp=$$!; \
	$(UV) -e ".[dev]"; dev=$$?; \
	wait $$gp && [ $$dev = 0 ]
	$(BIN)/pip check
	touch $@ $(VENV)/.stamp-run

demo: $(VENV)/.stamp-run
	@echo "the first run of this version on this machine compiles its kernels (about half a minute); later runs load them"
	$(BIN)/gaintune batch studies/examples/quick.yaml --out $(RESULTS)

# every kernel compiled once, in parallel, before the suite needs them (`gaintune warmup`)
warmup: $(VENV)/.stamp-run
	$(BIN)/gaintune warmup --arm

# mkdocs --strict: a broken link, anchor or API reference in the manual fails (site/, git-ignored)
lint: $(VENV)/.stamp-dev
	$(BIN)/ruff check --quiet .
	$(BIN)/ruff format --check --quiet .
	$(BIN)/mypy
	$(BIN)/lint-imports --no-cache --no-logo
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet

# the suite over three processes (pytest-xdist) on the 2-core machine: much of a test's
# time is spent waiting on servers, workers and subprocesses. Measured in one warm tree:
# 454 s with two, 363 s with three, 414 s with four (more tests waiting on each other's
# servers). Even on three the cores are idle about a quarter of the time, which lint
# fills: after the warmup (a process per core) it runs beside the suite at the lowest
# priority (about a minute of CPU, mostly mypy), where beside the warmup it held the
# suite's start back by about 20 s
test: $(VENV)/.stamp-dev
	$(MAKE) --no-print-directory warmup
	$(MAKE) --no-print-directory -j2 suite lint-beside

suite: $(VENV)/.stamp-dev
	$(BIN)/pytest -n 3 --durations=25

lint-beside: $(VENV)/.stamp-dev
	nice -n 19 $(MAKE) --no-print-directory lint

test-fast: $(VENV)/.stamp-dev
	$(BIN)/pytest -n 3 -m "not slow"

# preview the manual at http://127.0.0.1:8000 while editing docs/
docs: $(VENV)/.stamp-dev
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs serve

bench: $(VENV)/.stamp-run
	$(BIN)/python -m benchmarks.sim_throughput
	$(BIN)/python -m benchmarks.time_to_tune

clean:
	rm -rf $(VENV) $(RESULTS) site .pytest_cache .mypy_cache .ruff_cache
