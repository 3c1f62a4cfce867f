# Set-up and everyday targets. Every target creates .venv from constraints.txt when it is missing.
VENV    := .venv
PY      := $(VENV)/bin/python
SIMROB  := $(VENV)/bin/simrob
STAMP   := $(VENV)/.installed
SCENARIO ?= trinity
PYTEST_ARGS ?=

.PHONY: setup demo test test-fast clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -c constraints.txt -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

demo: setup
	$(SIMROB) run $(SCENARIO)

test: setup
	$(PY) -m pytest -q $(PYTEST_ARGS)

# Skips the tests that need Docker or network namespaces.
test-fast: setup
	$(PY) -m pytest -q -m "not docker and not netns" $(PYTEST_ARGS)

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
