# Every target creates the virtual environment it needs: nothing has to be installed by hand.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
BASE := $(VENV)/.installed
DOCS := $(VENV)/.installed-docs
TESTS := $(VENV)/.installed-test

.PHONY: install test lint docs docs-check demo benchmark clean

# The library and the zoo (mpe2 for its tasks): no test tools, no JAX.
$(BASE): setup.cfg pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	# The CPU wheel first: a bare torch requirement would pull a multi-GB CUDA build.
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e ".[mpe]"
	touch $(BASE)

$(DOCS): $(BASE)
	$(PY) -m pip install --quiet -e ".[mpe,docs]"
	touch $(DOCS)

$(TESTS): $(BASE)
	$(PY) -m pip install --quiet -e ".[mpe,test]"
	touch $(TESTS)

install: $(BASE)

test: $(TESTS)
	$(PY) -m pytest -q -n auto --dist loadgroup

lint: $(TESTS)
	$(PY) -m ruff check sb3_fdmarl zoo tests benchmarks docs
	$(PY) -m ruff format --check sb3_fdmarl zoo tests benchmarks docs
	$(PY) -m mypy sb3_fdmarl

# The documentation site, warnings as errors; docs-check opens its pages in headless Chromium.
docs: $(DOCS)
	$(PY) -m sphinx -W --keep-going -q -b html docs docs/_build/html

docs-check: docs
	$(PY) docs/tools/check_site.py docs/_build/html

demo: $(BASE)
	$(PY) -m zoo.demo

benchmark: $(BASE)
	$(PY) -m benchmarks.runners.grid_meet

clean:
	rm -rf $(VENV) .pytest_cache logs docs/_build
