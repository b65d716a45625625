# The README's two set-up commands. Each creates a virtual environment (.venv by default),
# installs the package from this checkout, and runs its job.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?= results/paper
# pytest-xdist workers for `make test` (each takes whole test files).
TEST_JOBS ?= 2

.PHONY: reproduce test lint docs

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# Install and reproduce the paper's experiments (figures, report.md, claims.json in $(OUT)).
reproduce: $(BIN)/python
	$(BIN)/python -m pip install --quiet .
	$(BIN)/wdcmm-qp reproduce --out $(OUT)

# Install with the test extras and run the default test suite (slow full-length runs excluded).
test: $(BIN)/python
	$(BIN)/python -m pip install --quiet ".[test]"
	$(BIN)/pytest -q -n $(TEST_JOBS) --dist loadfile --durations=15

# Install with the test extras and check the code: ruff (style, imports, common bugs), mypy (types of
# every module, the public API included) and import-linter (the layers and no import cycles,
# docs/architecture.md); settings in pyproject.toml.
lint: $(BIN)/python
	$(BIN)/python -m pip install --quiet ".[test]"
	$(BIN)/ruff check wdcmm_qp tests benchmarks examples
	$(BIN)/mypy
	$(BIN)/lint-imports

# Install with the docs extras and build the documentation site into site/ (mkdocs.yml): the pages
# of docs/, the derivations and the API reference from the docstrings; any warning is an error.
docs: $(BIN)/python
	$(BIN)/python -m pip install --quiet ".[docs]"
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site
