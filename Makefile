PYTHON ?= python3
VENV := .venv
PIP := $(VENV)/bin/pip
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test bench clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip
	$(PIP) install --quiet -c constraints.txt -e ".[dev,render]"
	touch $(STAMP)

# A random team on c3 (last frame and episode GIF), then a short real MOI-IM training (a few minutes):
# runs/demo/moiim holds its metrics, Pareto front, lineage and training.png. Re-running continues or re-plots.
demo: $(STAMP)
	$(PY) -m mining_env.demo --out runs/demo
	$(PY) -m moiim train --preset demo --seed 0 --out runs/demo/moiim --resume

test: $(STAMP)
	$(PY) -m pytest -q -n 2

bench: $(STAMP)
	$(PY) benchmarks/reference_env.py
	$(PY) benchmarks/engine.py
	$(PY) benchmarks/training.py
	$(PY) benchmarks/training_baselines.py

clean:
	rm -rf $(VENV) runs
