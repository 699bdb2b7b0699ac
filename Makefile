# Two commands do all the set-up on a fresh machine with Python 3.10+:
#   make run    creates .venv if missing, installs mm_pin with its compiled backend, runs the main job
#   make test   creates .venv if missing, installs mm_pin with its test extra, runs the suite
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?= results

.PHONY: run test lint bench mutate mutate-sample clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[fast]'
	touch $@

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@ $(VENV)/.installed

run: $(VENV)/.installed
	$(BIN)/mm-pin simulate --out $(OUT)

# The closed loop's property tests run a second time on the Pinocchio path (MM_PIN_BACKEND=reference): the
# whole suite runs on the compiled backend where it is available (docs/speed.md), and these prove the
# reference path it is checked against.
CLOSED_LOOP_TESTS = tests/test_simulate.py tests/test_imperfections.py tests/test_general_robots.py \
	tests/test_invariants.py tests/test_observer.py tests/test_control.py

test: $(VENV)/.installed-test
	$(BIN)/python -m pytest
	MM_PIN_BACKEND=reference $(BIN)/python -m pytest -n 2 $(CLOSED_LOOP_TESTS)

$(VENV)/.installed-dev: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@ $(VENV)/.installed $(VENV)/.installed-test

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check mm_pin tests examples benchmarks
	$(BIN)/mypy mm_pin --ignore-missing-imports

bench: $(VENV)/.installed
	$(BIN)/python benchmarks/bench_dynamics.py
	$(BIN)/python benchmarks/bench_control.py

# Mutation testing of every module (not part of `make test`); configured in pyproject.toml [tool.mutmut],
# described in docs/validation.md. The tests run on the Pinocchio path (the mutated code; a test that
# asks for the kernel gets it, built into mutants/kernels, never into the user's cache).
# MUTANTS restricts the run to name patterns,
# e.g. make mutate MUTANTS='"mm_pin.constraints*" "mm_pin.dynamics*"'. Its work folder is mutants/.
# As in CI (.ci/run), the kernel's and the browser's tests must run, not skip: a mutant that makes the
# kernel or the browser look unavailable then fails them instead of passing. On a machine without a C
# compiler, CasADi or Chromium, run with MUTATE_REQUIRE= (those tests then skip for every mutant).
MUTANTS ?=
MUTATE_REQUIRE ?= MM_PIN_REQUIRE_KERNEL=1 MM_PIN_REQUIRE_BROWSER=1
MUTMUT = $(MUTATE_REQUIRE) MM_PIN_BACKEND=reference MM_PIN_KERNEL_CACHE=$(CURDIR)/mutants/kernels $(BIN)/mutmut
mutate: $(VENV)/.installed-dev
	$(MUTMUT) run $(MUTANTS)
	$(BIN)/mutmut results

# The score over all mutants, from a seeded sample of PER_MODULE mutants of each module
# (benchmarks/mutation_score.py, docs/validation.md): a first run generates every mutant and maps the
# tests to the functions they call (it names no mutant, so it ends there, with mutmut's "nothing
# matches"); each function keeps its fastest tests up to BUDGET seconds; the second run checks the
# sample (SEED picks it); the report gives each module's score with its 95 % interval. The kernels' cache starts empty, so
# that the first pass sees the tests that generate and build a kernel.
PER_MODULE ?= 40
BUDGET ?= 15
SEED ?= 0
mutate-sample: $(VENV)/.installed-dev
	rm -rf mutants/mutmut-stats.json mutants/mutmut-stats.full.json mutants/kernels
	$(MUTMUT) run 'mm_pin.no_such_function*' || test -s mutants/mutmut-stats.json
	$(BIN)/python benchmarks/mutation_score.py budget --seconds $(BUDGET)
	$(MUTMUT) run $$($(BIN)/python benchmarks/mutation_score.py sample --per-module $(PER_MODULE) --seed $(SEED))
	$(BIN)/python benchmarks/mutation_score.py report --sample-only --per-module $(PER_MODULE) --seed $(SEED)

clean:
	rm -rf $(VENV) results .pytest_cache
