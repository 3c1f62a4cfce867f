# Set-up and everyday targets. Every target creates .venv from constraints.txt when it is missing.
VENV    := .venv
PY      := $(VENV)/bin/python
SIMROB  := $(VENV)/bin/simrob
STAMP   := $(VENV)/.installed
SCENARIO ?= trinity
PYTEST_ARGS ?=

CARGO   := $(shell command -v cargo 2>/dev/null || ls $$HOME/.cargo/bin/cargo 2>/dev/null)
RUST_DIR := bus/rust

.PHONY: setup demo test test-fast clean rust rust-test

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -c constraints.txt -e '.[test]'
	touch $(STAMP)

# Byte-code of the project's packages and of the venv's: Python reads .pyc files even with
# PYTHONDONTWRITEBYTECODE set, so the ~8 processes of a run do not each compile the project from
# source. Quick when nothing changed (a stat per file); part of setup, so of every target that runs code.
PACKAGES := bus world layers localizer recorder scenarios maps bench

.PHONY: bytecode
bytecode: $(STAMP)
	$(PY) -m compileall -q -j 0 $(PACKAGES) $$($(PY) -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])') >/dev/null

setup: $(STAMP) bytecode

demo: setup
	$(SIMROB) run $(SCENARIO)

# With cargo: build simrob-node-rs and run the Rust tests first; without it the tests marked `rust` skip.
test: setup $(if $(CARGO),rust-test)
	$(PY) -m pytest -q $(PYTEST_ARGS)

# The Rust participant runtime (bus/rust): simrob-node-rs in bus/rust/target/release, and the tests' forging probe.
rust:
	cd $(RUST_DIR) && $(or $(CARGO),cargo) build --release --locked --bins --examples

rust-test: rust
	cd $(RUST_DIR) && $(CARGO) test --release --locked

# Skips the tests that need Docker or network namespaces, the soak and the emulated arm64 host.
test-fast: setup
	$(PY) -m pytest -q -m "not docker and not netns and not soak and not arm64" $(PYTEST_ARGS)

clean:
	rm -rf $(VENV) runs build *.egg-info

# Container images. No registry is needed: base-image makes simrob-base:bookworm from Debian
# packages (root, debootstrap; skipped when it exists) and image builds simrob:latest on it.
BASE_IMAGE ?= simrob-base:bookworm
IMAGE      ?= simrob:latest

.PHONY: base-image image

base-image:
	BASE_IMAGE=$(BASE_IMAGE) bash docker/build-base.sh

image: base-image
	docker build --build-arg BASE=$(BASE_IMAGE) -t $(IMAGE) .

# Docker compose: `make compose-up` runs SCENARIO (default trinity) with SEED to its end in containers
# and records it in runs/<scenario>-s<seed>/ (an earlier recording there is removed first). With TLS=1
# every link is TLS with mutual authentication: a new CA and certificates for the run in certs/
# (`make certs`), and docker/compose.tls.yml on top of docker-compose.yml.
SEED    ?= 1
TLS     ?=
COMPOSE ?= $(shell docker compose version >/dev/null 2>&1 && echo "docker compose" || echo docker-compose)
COMPOSE_ENV := SCENARIO=$(SCENARIO) SEED=$(SEED) UID=$$(id -u) GID=$$(id -g) $(if $(TLS),TLS_DIR=$(CURDIR)/certs)
COMPOSE_FILES := -f docker-compose.yml $(if $(TLS),-f docker/compose.tls.yml)

.PHONY: secrets certs compose-up compose-down

secrets: setup
	$(PY) docker/make_secrets.py --scenario $(SCENARIO) --out secrets

# The router's certificate names `router`, the host name compose gives it.
certs: setup
	$(SIMROB) certs --scenario $(SCENARIO) --out certs --router-host router

# Role services the scenario has no role for are scaled to 0 (docker/compose_scale.py).
compose-up: secrets $(if $(TLS),certs) image
	scale="$$($(PY) docker/compose_scale.py --scenario $(SCENARIO))" \
	  && mkdir -p runs/$(SCENARIO)-s$(SEED) \
	  && rm -f runs/$(SCENARIO)-s$(SEED)/run*.mcap runs/$(SCENARIO)-s$(SEED)/run.json \
	  && $(COMPOSE_ENV) $(COMPOSE) $(COMPOSE_FILES) up $$scale --abort-on-container-exit --exit-code-from conductor

compose-down:
	$(COMPOSE_ENV) $(COMPOSE) $(COMPOSE_FILES) down -v
