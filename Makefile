# Two entry points: `make serve` runs the service, `make test` runs every check.
# Both create the virtual environment in .venv on first use (from the package registries).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: serve test lint typecheck unit image postgres-image docker-test

# `make serve` needs the package and its runtime dependencies only; the test tools (pytest,
# ruff, mypy, stubs, hadolint, playwright) come with the first check target, as the test extra.
$(BIN)/sigmaq: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e .
	touch $@

$(BIN)/pytest: $(BIN)/sigmaq
	$(BIN)/pip install --quiet -e '.[test]'
	touch $@

serve: $(BIN)/sigmaq
	$(BIN)/sigmaq serve

lint: $(BIN)/pytest
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/hadolint docker/Dockerfile docker/postgres/Dockerfile

typecheck: $(BIN)/pytest
	$(BIN)/mypy

unit: $(BIN)/pytest
	$(BIN)/pytest -n 2 --dist loadfile -q --ignore=tests/docker

# The image, the air-gapped way (docker/build.sh: a debootstrapped base, a wheelhouse built by
# the venv's Python, which has pip and the base's minor version on Debian 12).
image: $(BIN)/sigmaq
	PY=$(CURDIR)/$(BIN)/python docker/build.sh

# The PostgreSQL image of docker/compose.cluster.yaml: Debian's postgresql package on a
# debootstrapped base, the same air-gapped way (no Python needed on the host).
postgres-image:
	docker/build.sh --postgres

# The Docker tests run in their own pytest process, not under xdist: they are one image build
# (minutes, mostly waiting on the engine) followed by a few containers, so a second worker
# would only compete with the build for the 2 cores. Skipped without an engine, except in CI.
docker-test: $(BIN)/pytest
	PY=$(CURDIR)/$(BIN)/python $(BIN)/pytest tests/docker -q

test: lint typecheck unit docker-test
