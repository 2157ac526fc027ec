# Two commands for a fresh machine: `make demo` and `make test`.
# Both create .venv when it is missing and (re)install the project whenever pyproject.toml
# is newer than the last install.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test lint format bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/coopnav sky

test: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .
	MPLBACKEND=Agg $(PY) -m pytest -q

bench: $(STAMP)
	$(PY) -m tools.bench --json bench.json

lint: $(STAMP)
	$(PY) -m ruff check .

format: $(STAMP)
	$(PY) -m ruff format .

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache
