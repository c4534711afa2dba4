# Two commands do everything on a fresh machine: `make test` and `make sitl`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
export NUMBA_CACHE_DIR := $(CURDIR)/build/numba-cache
export MPLBACKEND := Agg

.PHONY: test sitl install clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

sitl: $(STAMP)
	$(VENV)/bin/dragon sitl --scenario transform --report build/sitl_report.json --log build/sitl.tlog

clean:
	rm -rf build $(VENV)
