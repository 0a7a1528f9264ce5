# Two commands do all the set-up: `make demo` and `make test`.
# Both create .venv in the checkout and install what is missing.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.objnav-installed
TORCH_SPEC ?= torch==2.13.0
# Test processes (pytest-xdist): one per core; `make test TEST_WORKERS=0` runs in this one.
TEST_WORKERS ?= auto

.PHONY: demo test install bench readme clean

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q "$(TORCH_SPEC)"
	$(PY) -m pip install -q -e ".[dev,ray]"  # ray: tests/test_ray.py runs in CI too
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/objnav demo

# The layers contract first (pyproject.toml, [tool.importlinter]): a stage never imports a later one.
test: $(STAMP)
	$(VENV)/bin/lint-imports --no-logo
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder

bench: $(STAMP)
	$(PY) benchmarks/sim_speed.py

# The README's tables that are copies of results/ files (<!-- include ... --> blocks):
# rewrite them after a table is regenerated; tests/test_includes.py fails while they differ.
readme: $(STAMP)
	$(PY) -m objnav.experiments.includes README.md

clean:
	rm -rf $(VENV) build src/*.egg-info
