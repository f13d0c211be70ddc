# Two commands do everything on a fresh machine with Python 3.11 (or later) and pip:
#   make reproduce   the main job (figures, tables and report under results/)
#   make test        the whole test suite
# The first Python 3 found that is 3.11 or later makes the venv (PYTHON=... overrides it).
PYTHON ?= $(shell for p in python3.11 python3.12 python3.13 python3.14 python3; do \
	command -v $$p >/dev/null 2>&1 && $$p -c 'import sys; sys.exit(sys.version_info < (3, 11))' \
	2>/dev/null && { echo $$p; break; }; done)
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: test reproduce bench lint clean

$(PY):
	@test -n "$(PYTHON)" || { echo "error: no Python 3.11 or later found (set PYTHON=...)" >&2; exit 2; }
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

# installing also compiles odv's kernels once (numba caches them beside the sources)
$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install --quiet -e ".[test,dev]"
	$(VENV)/bin/odv compile
	touch $(STAMP)

# the suite on every core (at most 4 processes: each loads MuJoCo, numba's cache, a simulator)
test: $(STAMP)
	$(PY) -m pytest -n auto --maxprocesses=4 --dist worksteal

reproduce: $(STAMP)
	$(VENV)/bin/odv reproduce --out results

bench: $(STAMP)
	$(PY) benchmarks/run_all.py

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks examples

clean:
	rm -rf $(VENV) results build src/*.egg-info
