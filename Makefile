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
	$(PY) -m pytest tests proofs_check fpo_ref -m "not slow"

test-slow: $(STAMP)
	$(PY) -m pytest -m slow tests proofs_check

lint: $(STAMP)
	$(VENV)/bin/ruff check .

# The main job: FPO on SafetyHopperVelocity-v1 with the paper's Table 1 settings (10M steps).
# Pass flags through ARGS, e.g. make train ARGS="--total-steps 200000 --algo ppo".
train: $(STAMP)
	$(PY) -m fpo_ref.deep.train $(ARGS)

demo: $(STAMP)
	$(PY) -m fpo_ref.tabular.demo

bench: $(STAMP)
	$(PY) benchmarks/bench_tabular.py
	$(PY) benchmarks/throughput.py

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis build *.egg-info
