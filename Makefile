# metachron: two commands. `make demo` runs the main job, `make test` the test suite.
# Both create (or reuse) the local virtual environment .venv with pinned dependencies.
# The environment is made with the first Python >= 3.11 among PYTHON_CANDIDATES on the PATH
# (python3.11 first, then python3 if it is new enough); `make PYTHON=/path/to/python` picks one.
PYTHON_CANDIDATES := python3.11 python3 python3.13 python3.12
NEW_ENOUGH := -c 'import sys; sys.exit(sys.version_info < (3, 11))'
ifeq ($(origin PYTHON), undefined)
PYTHON := $(firstword $(foreach p,$(PYTHON_CANDIDATES),$(shell command -v $(p) >/dev/null 2>&1 \
            && $(p) $(NEW_ENOUGH) >/dev/null 2>&1 && echo $(p))))
endif
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= demo-output

.PHONY: demo test test-all lint typecheck check bench docs clean check-python venv

# One line and a non-zero exit when no usable Python is found (checked only when .venv is made).
check-python:
	$(if $(PYTHON),,$(error no Python >= 3.11 on the PATH (tried: $(PYTHON_CANDIDATES)); install one or run make PYTHON=/path/to/python3.11))
	$(if $(shell command -v $(PYTHON) 2>/dev/null),,$(error PYTHON=$(PYTHON) is not on the PATH; install Python >= 3.11 or pass another PYTHON=))
	$(if $(shell $(PYTHON) $(NEW_ENOUGH) >/dev/null 2>&1 && echo ok),,$(error PYTHON=$(PYTHON) is $(wordlist 1,2,$(shell $(PYTHON) --version 2>&1)) but metachron needs Python >= 3.11))
	$(if $(shell $(PYTHON) -c 'import venv; import ensurepip' >/dev/null 2>&1 && echo ok),,$(error PYTHON=$(PYTHON) lacks the venv module (on Debian or Ubuntu: apt install python3-venv)))
	@echo "make: using $(PYTHON) ($$($(PYTHON) --version 2>&1))"

$(STAMP): pyproject.toml requirements.lock | $(if $(wildcard $(BIN)/python),,check-python)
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
