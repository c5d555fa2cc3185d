# Every target creates the virtual environment it needs: nothing has to be installed by hand.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install test lint demo benchmark clean

$(STAMP): setup.cfg pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	# The CPU wheel first: a bare torch requirement would pull a multi-GB CUDA build.
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e ".[test]"
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

lint: $(STAMP)
	$(PY) -m ruff check sb3_fdmarl zoo tests benchmarks
	$(PY) -m ruff format --check sb3_fdmarl zoo tests benchmarks
	$(PY) -m mypy sb3_fdmarl

demo: $(STAMP)
	$(PY) -m zoo.demo

benchmark: $(STAMP)
	$(PY) benchmarks/grid_meet.py

clean:
	rm -rf $(VENV) .pytest_cache logs
