# Two commands from a fresh clone: `make leaderboard` and `make test`.
# Each creates the virtual environment it needs (.venv) on first use.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: test test-slow leaderboard reference install clean

$(VENV)/.installed: pyproject.toml constraints.txt
	@echo "install: creating $(VENV) and installing assm-gym with its rl and dev extras (pip;"
	@echo "install: about 1-2 min on a fresh clone, most of it the CPU torch wheel) ..."
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --disable-pip-version-check -c constraints.txt -e ".[rl,dev]"
	@echo "install: done"
	touch $@

install: $(VENV)/.installed

test: $(VENV)/.installed
	$(PY) -m pytest -q -n 2

test-slow: $(VENV)/.installed
	$(PY) -m pytest -q -m slow

# writes leaderboard/output/quick/ (untracked) and prints the reproduction verdict
leaderboard: $(VENV)/.installed
	$(VENV)/bin/assm-leaderboard --quick --n-jobs 2

# rewrites the committed reference (leaderboard/reference/full, then quick from the cache);
# a deliberate act after a change of the physics or the models: commit what it writes
reference: $(VENV)/.installed
	$(VENV)/bin/assm-leaderboard --full --n-jobs 2 --update-reference
	$(VENV)/bin/assm-leaderboard --quick --n-jobs 2 --update-reference

clean:
	rm -rf $(VENV) build *.egg-info
