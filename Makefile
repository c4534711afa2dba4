# Two commands do everything on a fresh machine: `make test` and `make sitl`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DIALECT := $(VENV)/.dialect-installed
export NUMBA_CACHE_DIR := $(CURDIR)/build/numba-cache
export MPLBACKEND := Agg

.PHONY: test lint sitl install clean bytecode kernels

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

# our dialect as pymavlink's `dragon` dialect, so the stock tools (mavlogdump.py --dialect dragon, MAVProxy,
# MAVLINK_DIALECT=dragon) decode DRAGON_* messages; again whenever the committed module changes
$(DIALECT): $(STAMP) params/mavlink/dragon.py
	$(PY) -m tools.gen_dialect --install
	touch $(DIALECT)

install: $(STAMP) $(DIALECT)

# Bytecode written once up front: every SITL run starts three Python processes, and with PYTHONDONTWRITEBYTECODE
# set (as on these machines) each would otherwise compile the 20k-line dialect module again (~0.5 s apiece).
bytecode: $(STAMP) $(DIALECT)
	$(PY) -m compileall -q params flightstack hal sim_bridge tools > /dev/null

# The numba kernels compiled ahead, on every CPU (tools/kernels.py, the list in tools/kernel_manifest.txt): a fresh
# clone otherwise compiled them one after another on first use, ~200 s on one core of a 2-core VM, ~115 s on both
kernels: bytecode
	$(PY) -m tools.kernels precompile

test: kernels
	$(PY) -m pytest -q --durations=30

# ruff (pinned in the test extra; rules in pyproject.toml): pyflakes, pycodestyle errors, import order, docstrings
lint: $(STAMP)
	$(VENV)/bin/ruff check .

sitl: kernels
	$(VENV)/bin/dragon sitl --scenario transform --report build/sitl_report.json --log build/sitl.tlog

clean:
	rm -rf build $(VENV)
