# potentia: `make demo` and `make test` work on a fresh clone with Python >= 3.11 and make.
# Installing (the stamp below) also compiles the built-in scenes' kernels into Numba's cache
# (python -m potentia.warmup), so that a first run loads them instead of compiling.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: test demo bench fuzz kills lint format clean docs

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "potentia needs Python >= 3.11; set PYTHON=python3.11")'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	$(BIN)/python -m potentia.warmup
	@touch $(STAMP)

# The suite over every core (pytest-xdist; make test PYTEST_WORKERS=0 runs it in one process).
PYTEST_WORKERS ?= auto
test: $(STAMP)
	$(BIN)/python -m pytest -n $(PYTEST_WORKERS) --dist loadgroup

demo: $(STAMP)
	$(BIN)/potentia run hair --out out --force

# A long fuzzing run (make test runs a bounded one): POTENTIA_FUZZ_FACTOR=N scales it further.
fuzz: $(STAMP)
	POTENTIA_FUZZ=long $(BIN)/python -m pytest tests/fuzz -q

# A long SIGKILL campaign: KILLS=N random kills (SEED=S), then a kill at every run of every line of a
# periodic frame's write. make test kills 18 times at random, 3 times at chosen lines, and at each line's
# first and last run in a periodic frame. Every command gets KILL_TIMEOUT seconds; one that outlives
# them is killed and counted as a hang, a failure.
KILLS ?= 200
SEED ?= 1
KILL_TIMEOUT ?= 60
kills: $(STAMP)
	$(BIN)/python benchmarks/kills.py --kills $(KILLS) --seed $(SEED) --timeout $(KILL_TIMEOUT)
	POTENTIA_KILL_LINES=all $(BIN)/python -m pytest -q -n $(PYTEST_WORKERS) tests/io/test_h5md_images.py -k killed_in_a_frame

# The documentation site, into docs/_build/html, with warnings as errors; the gallery's examples run
# (DOCS_GALLERY=cached reruns only the examples changed since the last build).
DOCS_GALLERY ?= full
DOCS_STAMP := $(VENV)/.docs-stamp
$(DOCS_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[docs]'
	@touch $(DOCS_STAMP)
docs: $(DOCS_STAMP)
	POTENTIA_DOCS_GALLERY=$(DOCS_GALLERY) MPLBACKEND=Agg $(BIN)/python -m sphinx -W --keep-going -b html docs docs/_build/html

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[bench]'
	$(BIN)/python benchmarks/bench.py

lint: $(STAMP)
	$(BIN)/ruff check src tests
	$(BIN)/ruff format --check src tests

format: $(STAMP)
	$(BIN)/ruff format src tests
	$(BIN)/ruff check --fix src tests

clean:
	rm -rf $(VENV) out .pytest_cache docs/_build docs/auto_examples docs/api/generated
