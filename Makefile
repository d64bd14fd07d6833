# Two commands from a fresh clone: `make leaderboard` and `make test`.
# Each creates the virtual environment it needs (.venv) on first use.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: test test-slow leaderboard install clean

$(VENV)/.installed: pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q -c constraints.txt -e ".[rl,dev]"
	touch $@

install: $(VENV)/.installed

test: $(VENV)/.installed
	$(PY) -m pytest -q -n 2

test-slow: $(VENV)/.installed
	$(PY) -m pytest -q -m slow

leaderboard: $(VENV)/.installed
	$(VENV)/bin/assm-leaderboard --quick --n-jobs 2

clean:
	rm -rf $(VENV) build *.egg-info
