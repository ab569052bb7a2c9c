# One entry point for set-up, tests and the main job. Every target creates .venv/ when missing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
STAMP := $(VENV)/.installed
# PyTorch's CPU wheel index: torch (pinned in constraints.txt) is installed from it when it answers, so
# that pip takes the CPU build instead of PyPI's CUDA build and its GBs of nvidia-* packages; when it does
# not answer (or TORCH_INDEX_URL is empty) torch comes from pip's usual sources (PIP_INDEX_URL,
# PIP_FIND_LINKS, pip.conf) and tools/torch_index.py says so in one line.
TORCH_INDEX_URL ?= https://download.pytorch.org/whl/cpu

.PHONY: setup test test-slow test-sg-physics lint train demo bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml constraints.txt tools/torch_index.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install --upgrade pip
	TORCH_INDEX_URL='$(TORCH_INDEX_URL)' $(PY) tools/torch_index.py > $(VENV)/torch-index.args
	$(PIP) install -c constraints.txt $$(cat $(VENV)/torch-index.args) torch
	$(PIP) install -c constraints.txt -e '.[test]'
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest tests proofs_check fpo_ref -m "not slow"

test-slow: $(STAMP)
	$(PY) -m pytest -m slow tests proofs_check

# The fidelity tests under Safety-Gymnasium 1.0.0's own engine (MuJoCo 2.3.3, NumPy 1.x), where they must be
# bit-identical (docs/environments.md). Its own venv, under the ignored build/: the sg-physics extra conflicts
# with the base mujoco>=3.1 pin, so the package goes in with --no-deps beside the extra, gymnasium[mujoco] and
# the test tools.
VENV_SG := build/venv-sg
PY_SG := $(VENV_SG)/bin/python
STAMP_SG := $(VENV_SG)/.installed

$(STAMP_SG): pyproject.toml
	test -x $(PY_SG) || $(PYTHON) -m venv $(VENV_SG)
	$(PY_SG) -c "import tomllib; p = tomllib.load(open('pyproject.toml', 'rb'))['project']; \
	extras = p['optional-dependencies']; \
	print(*extras['sg-physics'], *[d for d in p['dependencies'] if d.startswith('gymnasium')], \
	*[d for d in extras['test'] if not d.startswith('ruff')], sep='\n')" > $(VENV_SG)/requirements.txt
	$(PY_SG) -m pip install -r $(VENV_SG)/requirements.txt
	$(PY_SG) -m pip install --no-deps -e .
	touch $(STAMP_SG)

test-sg-physics: $(STAMP_SG)
	FPO_REQUIRE_SG_PHYSICS=1 $(PY_SG) -m pytest -p no:cacheprovider -q tests/deep/test_sg_fidelity_velocity.py \
	    tests/deep/test_sg_fidelity_navigation.py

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
