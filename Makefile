# One entry point for set-up, tests and the main job. Every target creates .venv/ when missing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
STAMP := $(VENV)/.installed

.PHONY: setup test test-slow lint train demo bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install --upgrade pip
	$(PIP) install -c constraints.txt -e '.[test]'
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest tests proofs_check fpo_ref

test-slow: $(STAMP)
	$(PY) -m pytest -m slow tests proofs_check

lint: $(STAMP)
	$(VENV)/bin/ruff check .

# The main job: the deep FPO agent once it lands; until then the exact tabular demo.
train: $(STAMP)
	$(PY) -m fpo_ref.tabular.demo

demo: $(STAMP)
	$(PY) -m fpo_ref.tabular.demo

bench: $(STAMP)
	$(PY) benchmarks/bench_tabular.py

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis build *.egg-info
