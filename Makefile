# metachron: two commands. `make demo` runs the main job, `make test` the test suite.
# Both create (or reuse) the local virtual environment .venv with pinned dependencies.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= demo-output

.PHONY: demo test test-all lint typecheck check bench docs clean

$(STAMP): pyproject.toml requirements.lock
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c requirements.lock -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/metachron demo --out $(OUT)

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/python -m pytest -m "not slow"

test-all: $(STAMP)
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check .

typecheck: $(STAMP)
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_schemes.py

docs: $(STAMP)
	$(BIN)/mkdocs build --strict --site-dir site

clean:
	rm -rf $(VENV) site demo-output

# The installable package: sdist + wheel in dist/, and the check that the wheel installs into
# a fresh virtual environment outside the checkout and runs there (.ci/wheel-check).
.PHONY: wheel wheel-check
wheel: $(STAMP)
	$(BIN)/python -m build --outdir dist

wheel-check: $(STAMP)
	bash .ci/wheel-check $(BIN)/python
