# The README's commands are course.py's (`python3 course.py lab`, `... test`; it needs only Python): these
# targets call it, so make and course.py build .venv and run the tests the same way.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
KERNEL := msr-tutorial

# WHEELHOUSE=DIR: install from the wheels in DIR only (made by `make wheelhouse`), no network.
WHEELHOUSE ?=
COURSE := WHEELHOUSE=$(WHEELHOUSE) $(PYTHON) course.py

.PHONY: lab test check doctor exercises strip-notebooks bench bench-ray bench-study bench-live data uav-calibration uav-study lunar-study manifest venv \
	wheelhouse site clean

# .venv from environment.txt, this package (editable), the kernel `msr-tutorial` and JupyterLab's settings
# for it (no news toast, no update check): course.py build_venv.
venv $(STAMP): environment.txt pyproject.toml
	$(COURSE) venv

lab:
	$(COURSE) lab

# The pre-flight checklist: versions, the kernel, data/, the viewer's offline assets, the widgets' front end.
doctor:
	$(COURSE) doctor

# The course as a static website in site/ (Sphinx + MyST-NB, docs/build.py): the committed notebooks with their
# saved outputs (nothing runs), the recordings playing in rerun's web viewer served by the site itself.
# Preview: python -m http.server -d site 8000 --bind 127.0.0.1
site:
	$(COURSE) site

# Unit tests on every core (pytest-xdist; conftest.py says what runs beside what; TEST_JOBS=1: one
# after another) and, beside them in a process of their own, every notebook top to bottom in quick
# mode (nbval, lax: only cells marked NBVAL_CHECK_OUTPUT are compared): tests/run.py says why.
TEST_JOBS ?= auto
test:
	TEST_JOBS=$(TEST_JOBS) $(COURSE) test

# The fast tier, for contributors between commits: no slow, browser, Ray or notebook tests.
check:
	TEST_JOBS=$(TEST_JOBS) $(COURSE) check

# Before committing a notebook: remove the saved widget state and the outputs that only make sense live
# (they point at the last session's ports; msr_tutorial/nbclean.py says what exactly; a test checks).
strip-notebooks: $(STAMP)
	$(PY) -m msr_tutorial.nbclean $(wildcard notebooks/*.ipynb notebooks/*/*.ipynb)

# The exercise cells of every notebook and notebooks/solutions/ are written from msr_tutorial/exercises/
# (one module per notebook; a test checks that the notebooks match it).
exercises: $(STAMP)
	$(PY) -m msr_tutorial.exercises $(wildcard notebooks/[0-9]*.ipynb)

# data/: every file there is made by one of these commands (see README, "How data/ was made"); each then
# writes the SHA-256 of what it made into data/MANIFEST.sha256 (doctor and the notebooks check the files
# against it; `cd data && sha256sum -c MANIFEST.sha256` too).
data: data/recordings/maze_dqn_msr.rrd data/recordings/uav_dqn_msr.rrd data/recordings/lunar_dqn_msr.rrd \
	data/maze_eta_sweep/records.csv uav-calibration uav-study data/uav_study/epsilon_bound.csv lunar-study

MANIFEST := $(PY) -m msr_tutorial.manifest

# Every file's entry written anew from the files as they are (after remaking data/ by other commands than
# these targets; it would list a damaged file as it is: restore those first, `git checkout -- data/...`).
manifest: $(STAMP)
	$(MANIFEST) data

# UAV (§4): the plain-DQN calibration runs the two ε schedules were frozen from (a few minutes each):
# short = the uav preset (ε over 30000 steps), and the long candidates (60000, 90000; study.UAV_SCHEDULES)
UAV_CAL = data/uav_calibration/short/records.csv.gz data/uav_calibration/long_60000/records.csv.gz \
	data/uav_calibration/long_90000/records.csv.gz
uav-calibration: $(UAV_CAL)
data/uav_calibration/short/records.csv.gz: | $(STAMP)
	rm -rf data/uav_calibration/short
	$(PY) -m msr_tutorial train --env uav --algo dqn --seeds 0-9 --episodes 1500 --eval-every 2500 \
		--eval-episodes 50 --no-progress --checkpoint-every 0 --out data/uav_calibration/short
	gzip -n data/uav_calibration/short/records.csv
	$(MANIFEST) data/uav_calibration/short
data/uav_calibration/long_%/records.csv.gz: | $(STAMP)
	rm -rf data/uav_calibration/long_$*
	$(PY) -m msr_tutorial train --env uav --algo dqn --seeds 0-9 --episodes 5000 --eps-decay-steps $* \
		--eval-every 2500 --eval-episodes 50 --no-progress --checkpoint-every 20000 --out data/uav_calibration/long_$*
	gzip -n data/uav_calibration/long_$*/records.csv
	$(MANIFEST) data/uav_calibration/long_$*

# ... and Table 1 under each schedule: DQN, Double, Dueling, each ± MSR (η = 2), 10 seeds, 5000
# episodes, greedy evaluation every 2500 steps, plus the ablation parts <algo>_terminal (resumable;
# parts can run side by side: --parts dqn, double, ...). Each part ends with a greedy evaluation.
uav-study: | $(STAMP)
	$(PY) -m msr_tutorial study uav --schedule short --out data/uav_study --no-progress
	$(PY) -m msr_tutorial study uav --schedule long --out data/uav_study --no-progress
	$(MANIFEST) data/uav_study

# Notebook 04a's ε bound: the short and long schedules' final plain-DQN and Dueling DQN agents (seeds 0-9) at
# fixed ε = 0-0.3 on 100 fresh episodes each (several minutes on 2 cores: the notebook reads this file instead).
data/uav_study/epsilon_bound.csv: | $(STAMP)
	$(PY) -m msr_tutorial epsilon-bound --study data/uav_study
	$(MANIFEST) data/uav_study

# LunarLander (§3.3, Fig. 8-9), at the paper's length: 5000 episodes; part dqn = no MSR, η = 5 and η = 1 on
# seeds 0-9, part eta_sweep = η = 2 and 10 on seeds 0-4; a checkpoint every 250000 steps (an interrupted part
# resumes); the parts (or seed chunks: --seeds 0-4 and 5-9, then --merge-chunks) can run side by side.
# Hours per part on a 2-core machine (README, "How data/ was made").
lunar-study: | $(STAMP)
	$(PY) -m msr_tutorial study lunar --out data/lunar_study --no-progress
	$(MANIFEST) data/lunar_study

# Fig. 3 and Fig. 6: DQN on the maze without MSR and with η = 0.5, 1, 2, 4, 8; 10 seeds; one batch.
data/maze_eta_sweep/records.csv: | $(STAMP)
	rm -rf data/maze_eta_sweep
	$(PY) -m msr_tutorial train --env maze --algo dqn --msr --eta 0.5,1,2,4,8 --baseline --seeds 0-9 \
		--episodes 600 --no-progress --out data/maze_eta_sweep
	$(MANIFEST) data/maze_eta_sweep

data/recordings/maze_dqn_msr.rrd: | $(STAMP)
	mkdir -p data/recordings data/models data/runs
	rm -rf data/runs/maze_dqn_msr
	$(PY) -m msr_tutorial train --env maze --algo dqn --msr --eta 2 --baseline --seeds 0 --episodes 500 \
		--record $@ --record-every 100 --save-model data/models/maze_dqn_msr --out data/runs/maze_dqn_msr
	$(MANIFEST) $@ data/models/maze_dqn_msr data/runs/maze_dqn_msr

# Greedy rollouts of DQN and DQN + MSR (η = 2), seed 0, every 400 of 2000 UAV episodes (uav preset).
data/recordings/uav_dqn_msr.rrd: | $(STAMP)
	mkdir -p data/recordings data/models data/runs
	rm -rf data/runs/uav_dqn_msr data/models/uav_dqn_msr
	$(PY) -m msr_tutorial train --env uav --algo dqn --msr --eta 2 --baseline --seeds 0 --episodes 2000 \
		--record $@ --record-every 400 --save-model data/models/uav_dqn_msr --out data/runs/uav_dqn_msr --no-progress
	$(MANIFEST) $@ data/models/uav_dqn_msr data/runs/uav_dqn_msr

# The same for LunarLander (η = 5; lunar preset), every 1000 of 5000 episodes; frames as JPEG. Seed 3:
# picked after a first 1000-episode study, for a replay that shows a landing; its agents are the
# study's seed-3 agents exactly (a run depends only on its seed). About 55 minutes.
data/recordings/lunar_dqn_msr.rrd: | $(STAMP)
	mkdir -p data/recordings data/models data/runs
	rm -rf data/runs/lunar_dqn_msr data/models/lunar_dqn_msr
	$(PY) -m msr_tutorial train --env lunar --algo dqn --msr --eta 5 --baseline --seeds 3 --episodes 5000 \
		--record $@ --record-every 1000 --save-model data/models/lunar_dqn_msr --out data/runs/lunar_dqn_msr \
		--no-progress
	$(MANIFEST) $@ data/models/lunar_dqn_msr data/runs/lunar_dqn_msr

# Throughput against Stable-Baselines3 (installs the peer into the venv); BENCH_ARGS=--quick for a short run.
bench: $(STAMP)
	$(PY) -m pip install --quiet -r bench/requirements.txt
	$(PY) bench/throughput.py $(BENCH_ARGS)

# One study part (the maze's) with --engine local against --engine ray on this machine's cores.
bench-ray: $(STAMP)
	$(PY) bench/ray_scaling.py

# What a study costs: small UAV and LunarLander studies one part after another, --jobs 2 and on Ray (README).
bench-study: $(STAMP)
	$(PY) bench/study_cost.py

# The notebooks' live training cells and the eta playground in one process against two (jobs=2; README).
bench-live: $(STAMP)
	$(PY) bench/live_cells.py

# For a room without internet: every wheel that environment.txt needs (setuptools, which the editable install
# builds with, is pinned there too) in wheelhouse/ (about 0.7 GB: a USB stick), for this machine or for the
# laptops' platform and Python: make wheelhouse PLATFORM=windows-x86_64 PY_VERSION=3.12 (PLATFORM: linux-x86_64,
# macos-arm64, windows-x86_64; course.py resolves for that platform with uv, then downloads). Then, offline:
# `python3 course.py lab --wheelhouse wheelhouse`. On Linux torch must be the CPU build: pip takes it from where
# `pip install` does (here the local find-links of pip's config); elsewhere give its index:
# make wheelhouse TORCH_INDEX=https://download.pytorch.org/whl/cpu
PLATFORM ?=
PY_VERSION ?=
TORCH_INDEX ?=
wheelhouse:
	$(COURSE) wheelhouse $(if $(PLATFORM),--platform $(PLATFORM)) $(if $(PY_VERSION),--python $(PY_VERSION)) \
		$(if $(TORCH_INDEX),--torch-index $(TORCH_INDEX))

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis site
