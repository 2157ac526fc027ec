# Two commands for a fresh machine: `make demo` and `make test` (`make test-fast` for the
# inner loop: no integration or slow tests).
# Both create .venv when it is missing and (re)install the project whenever pyproject.toml
# is newer than the last install.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test test-fast style lint format bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)

# The filter drops one notice only: setuptools' "Editable installation." InformationOnly,
# printed by every editable install that maps a package folder (tools/ -> coopnav_tools); it
# warns of folders named like a package shadowing it, which cannot happen here.
$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet --upgrade pip
	PYTHONWARNINGS="ignore:Editable installation." $(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# The companion against the simulator for about a minute: the building's challenged sky,
# the UGV driving (strategy feasible), the error and the augmented PDOP falling; the
# dashboard on a terminal, progress lines without one (CI).  Defaults: coopnav demo --help.
demo: $(STAMP)
	$(VENV)/bin/coopnav demo

test: style
	MPLBACKEND=Agg $(PY) -m pytest -q -n 2

test-fast: style
	MPLBACKEND=Agg $(PY) -m pytest -q -m "not slow and not integration"

style: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

bench: $(STAMP)
	$(PY) -m coopnav_tools.bench --json bench.json

lint: $(STAMP)
	$(PY) -m ruff check .

format: $(STAMP)
	$(PY) -m ruff format .

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache
