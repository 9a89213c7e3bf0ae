# Two entry points: `make serve` runs the service, `make test` runs every check.
# Both create the virtual environment in .venv on first use (from the package registries).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: serve test lint typecheck unit

$(BIN)/sigmaq: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $@

serve: $(BIN)/sigmaq
	$(BIN)/sigmaq serve

lint: $(BIN)/sigmaq
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/hadolint docker/Dockerfile

typecheck: $(BIN)/sigmaq
	$(BIN)/mypy

unit: $(BIN)/sigmaq
	$(BIN)/pytest -n 2 --dist loadfile -q

test: lint typecheck unit
