# The README's two commands: `make leaderboard` (install + main job) and `make test` (install + tests).
# The Python: PYTHON if given; else an active virtual environment's; else make's own .venv, made once
# from python3 (>= 3.10; CI tests 3.11) with --system-site-packages, reusing what the machine has.
TORCH_CPU ?= torch==2.13.0
ifndef PYTHON
  ifdef VIRTUAL_ENV
    PYTHON := $(VIRTUAL_ENV)/bin/python
  else
    PYTHON := .venv/bin/python
  endif
endif
# Installed once per pyproject.toml and interpreter (a stamp, redone when pyproject.toml is newer).
empty :=
space := $(empty) $(empty)
ifeq ($(strip $(PYTHON)),)
  $(error PYTHON is empty: give an interpreter, or leave it unset for the venv's)
endif
# This folder's .venv, however PYTHON names it (.venv/bin/python, ./.venv/bin/python3.11, its absolute path).
VENV := $(if $(filter $(CURDIR)/.venv/bin/python%,$(abspath $(PYTHON))),.venv/bin/python,)
# The stamp lives in the interpreter's virtual environment (so a recreated one installs again), else
# under .make/; its name is a checksum of this checkout's path and PYTHON's text (one install per both).
SUM := $(shell printf '%s %s' '$(CURDIR)' '$(PYTHON)' | cksum | cut -d' ' -f1)
ENV_DIR := $(patsubst %/bin/,%,$(dir $(PYTHON)))
ifneq ($(VENV),)
  STAMP := .venv/.ubvms-gym-installed-$(SUM)
else ifneq ($(and $(wildcard $(ENV_DIR)/pyvenv.cfg),$(findstring $(space),$(PYTHON))),)
  STAMP := .make/installed-$(SUM)
else ifneq ($(wildcard $(ENV_DIR)/pyvenv.cfg),)
  STAMP := $(ENV_DIR)/.ubvms-gym-installed-$(SUM)
else
  STAMP := .make/installed-$(SUM)
endif

# `make check`: the edit-test loop (no install): ruff, then every test not marked slow, on all cores.
.PHONY: install check test leaderboard cross-cpu demo reproduce track-figure reach-figure benchmark headroom lint mypy

install: $(STAMP)

# The set-up says what it does in one line each; pip speaks only on errors (-qq).
.venv/bin/python:
	@echo "make: creating .venv from python3 (with the system's site packages)"
	@python3 -c 'import sys; sys.exit(0 if sys.version_info >= (3, 10) else f"python3 is {sys.version.split()[0]}: need >= 3.10")'
	@python3 -m venv --system-site-packages .venv

# CPU torch first: a looser requirement resolved before torch exists may pull a multi-GB CUDA build.
PIP_QUIET := -qq --disable-pip-version-check --root-user-action=ignore
$(STAMP): pyproject.toml | $(VENV)
	@echo "make: installing ubvms-gym and its extras into $(PYTHON) (once per pyproject.toml)"
	@"$(PYTHON)" -m pip install $(PIP_QUIET) "$(TORCH_CPU)"
	@"$(PYTHON)" -m pip install $(PIP_QUIET) -e ".[agents,sweep,test,render,zoo]"
	@mkdir -p "$(dir $(STAMP))" && touch "$(STAMP)"

# The kernel's builds compile once, before the tests (otherwise each pytest worker compiles its own).
# The 15 slowest tests are listed at the end, so a suite that grows toward CI's budget shows where.
test: install lint
	"$(PYTHON)" -m ubvms_gym.compile
	"$(PYTHON)" -m pytest -q -n auto --durations=15

demo: install
	"$(PYTHON)" -m ubvms_gym.demo

# The default track, then the flipper track (flipper mode, flapping), where the flipper-mode agents
# run, then the track task (UBVMS-Track-v0, trajectory tracking) and the intervention task
# (UBVMS-Intervention-v0, station keeping while the arm reaches) on their test suites.
# Each run's summary names its task, track and suite (the commands are not echoed: a first run
# prints under 40 lines in all, set-up included).
leaderboard: install
	@"$(PYTHON)" leaderboard.py --suite test --seeds 10 --out results
	@"$(PYTHON)" leaderboard.py --action-mode flipper --thrust-model flapping --suite test --seeds 10
	@"$(PYTHON)" leaderboard.py --task track --seeds 10
	@"$(PYTHON)" leaderboard.py --task intervention --seeds 10

# The leaderboard commands above as on an AVX2 CPU without AVX-512 and on one without AVX2 (emulated:
# docs/leaderboard.md, "Rounding"), against the committed files; writes nothing tracked, ~15-25 min.
cross-cpu: install
	"$(PYTHON)" -m ubvms_bench.tools.cross_cpu

reproduce: install
	"$(PYTHON)" -m baselines.reproduce --out docs/reproduction

# The tracking task's figure: DOBC against ANTSMC on the 2 m circle under a current (docs/tracking/).
track-figure: install
	"$(PYTHON)" -m ubvms_bench.tools.track_figure

# The intervention task's figure: ANTSMC, DOBC and DOBC with arm feedforward through reaches with a payload (docs/manipulator/).
reach-figure: install
	"$(PYTHON)" -m ubvms_bench.tools.reach_figure

# The oracle's head-room over the best classical entrant (docs/leaderboard.md); reads results/, ~40 min.
headroom: install
	"$(PYTHON)" -m ubvms_bench.headroom --results results --seeds 0 1 2 3 4 --maxiter 200 --out docs/headroom

benchmark: install
	"$(PYTHON)" benchmarks/throughput.py --json docs/throughput.json

lint: install
	"$(PYTHON)" -m ruff check .
	"$(PYTHON)" -m ruff format --check .
	"$(PYTHON)" -m mypy

check:
	"$(PYTHON)" -m ruff check .
	"$(PYTHON)" -m ruff format --check .
	"$(PYTHON)" -m mypy
	"$(PYTHON)" -m pytest -q -m "not slow" -n auto
