PYTHON ?= python3
VENV := .venv
PIP := $(VENV)/bin/pip
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test bench figures paper clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip
	$(PIP) install --quiet -c constraints.txt -e ".[dev,render,ray,marl]"
	touch $(STAMP)

# A random team on c3 (last frame and episode GIF), then a short real MOI-IM training (a few minutes):
# runs/demo/moiim holds its metrics, Pareto front, lineage and training.png. Re-running continues or re-plots.
demo: $(STAMP)
	$(PY) -m mining_env.demo --out runs/demo
	$(PY) -m moiim train --preset demo --seed 0 --out runs/demo/moiim --resume

test: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist loadgroup

bench: $(STAMP)
	$(PY) benchmarks/reference_env.py
	$(PY) benchmarks/engine.py
	$(PY) benchmarks/training.py
	$(PY) benchmarks/training_baselines.py
	$(PY) benchmarks/sweep_scaling.py
	$(PY) benchmarks/marl.py

# The paper's figures and the leaderboard page, redrawn from the stored results (leaderboard/results) in seconds.
figures: $(STAMP)
	$(PY) -m leaderboard figures
	$(PY) -m leaderboard build --readme README.md

# Every run behind the stored results, then their scores, figures and page: about 37 CPU-hours for the evolutionary
# rows and 57 more for the deep MARL rows (README, "The leaderboard"), halved by the default two workers. Add RAY=auto
# for a Ray cluster.
WORKERS ?= 2
SWEEP = $(PY) -m leaderboard sweep --workers $(WORKERS) $(if $(RAY),--ray $(RAY))
C3 = moiim moiim-tuned nsga2 spea2 moaim mrl ippo mappo random-search
C4 = moiim moiim-uniform moiim-uniform-pf moiim-chebyshev moiim-tuned
paper: $(STAMP)
	$(SWEEP) --presets c3 c3-wholemap --learners $(C3) --seeds 0 1 2 3 4 --frames 1.5e6
	$(SWEEP) --presets c3 c3-wholemap --learners moaim --seeds 0 1 --frames 7e6 --root runs/long
	$(SWEEP) --presets c4 --learners $(C4) random-search --seeds 0 1 2 3 4 --frames 1.5e6
	$(SWEEP) --presets c4-wholemap --learners $(C4) nsga2 spea2 moaim mrl ippo mappo random-search --seeds 0 1 2 3 4 --frames 1.5e6
	$(SWEEP) --presets c1 c1-wholemap c2 c2-wholemap c4 --learners ippo mappo --seeds 0 1 2 3 4 --frames 1.5e6
	$(SWEEP) --presets c1-wholemap c2-wholemap --learners moiim moiim-tuned random-search --seeds 0 1 2 3 4 --frames 1.5e6
	$(SWEEP) --presets c1 c2 --learners moiim moiim-tuned random-search --seeds 0 1 2 3 4 --frames 1.5e6
	$(SWEEP) --presets c2 c2-wholemap c3 c3-wholemap c4 c4-wholemap --learners ippo-curriculum --seeds 0 1 2 3 4 --frames 3e6
	$(SWEEP) --presets c3-wholemap --learners ippo-curriculum-entropy0 ippo-curriculum-entropy1e-4 --seeds 0 1 2 3 4 --frames 3e6
	$(SWEEP) --presets c2-wholemap c4-wholemap --learners ippo-curriculum-entropy1e-4 --seeds 0 1 2 3 4 --frames 3e6
	$(SWEEP) --presets c2 c2-wholemap --learners ippo-ladder-entropy1e-4 --seeds 0 1 2 3 4 --frames 3e6
	$(SWEEP) --presets c3 c3-wholemap --learners ippo-ladder-entropy1e-4 --seeds 0 1 2 3 4 --frames 4.5e6
	$(SWEEP) --presets c4 c4-wholemap --learners ippo-ladder-entropy1e-4 --seeds 0 1 2 3 4 --frames 6e6
	$(SWEEP) --presets c3 c3-wholemap --learners ippo mappo --seeds 0 1 --frames 1e7 --root runs/long10
	$(SWEEP) --presets c1-wholemap --learners ippo --seeds 0 1 2 3 4 --frames 1e7 --root runs/long10
	$(SWEEP) --presets c1-wholemap --learners ippo --seeds 0 1 2 3 4 --frames 1.5e6 --root runs/wm10
	$(SWEEP) --presets c2-wholemap --learners ippo-curriculum --seeds 0 1 2 3 4 --frames 1e7 --root runs/wm10
	$(SWEEP) --presets c3-wholemap --learners ippo-curriculum ippo-curriculum-entropy0 ippo-curriculum-entropy1e-4 --seeds 0 1 --frames 1e7 --root runs/wm10
	$(SWEEP) --presets c2-wholemap c4-wholemap --learners ippo-curriculum-entropy1e-4 --seeds 0 1 2 3 4 --frames 1e7 --root runs/wm10
	$(SWEEP) --presets c3 c4 --learners moiim-tuned --seeds 0 1 2 3 4 --frames 3e6 --root runs/long3
	$(PY) -m leaderboard score runs/sweep
	$(PY) -m leaderboard score runs/long --label 7M
	$(PY) -m leaderboard score runs/long10 --label 10M
	$(PY) -m leaderboard score runs/wm10 --label 10M --learners ippo-curriculum ippo-curriculum-entropy0 ippo-curriculum-entropy1e-4
	$(PY) -m leaderboard score runs/long3 --label 3M
	$(MAKE) figures
clean:
	rm -rf $(VENV) runs
