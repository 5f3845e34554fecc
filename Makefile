# Two commands from a fresh clone with only Python 3 and make: `make run`, `make test`.
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.installed
TSTAMP  = $(VENV)/.installed-test

.PHONY: run test bench lint clean snapshots

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install --quiet -e .
	touch $@

$(TSTAMP): $(PY) pyproject.toml
	$(PY) -m pip install --quiet -e '.[test]'
	touch $@ $(STAMP)

run: $(STAMP)
	$(VENV)/bin/rover-tui

test: $(TSTAMP)
	$(VENV)/bin/lint-imports --no-cache
	$(PY) -m pytest -q

snapshots: $(TSTAMP)
	$(PY) -m pytest -q tests/ui --snapshot-update

bench: $(TSTAMP)
	for b in bench/*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

lint: $(TSTAMP)
	$(PY) -m pip install --quiet -e '.[test,dev]'
	$(PY) -m ruff check rover_tui tests bench
	$(PY) -m mypy

clean:
	rm -rf $(VENV) build *.egg-info snapshot_report.html
