# humanoid-lla — two commands:
#   make run    set-up + the whole pipeline (dvc repro) on the embedded synthetic data
#   make test   set-up + every test
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
export PATH := $(abspath $(VENV))/bin:$(PATH)
# Offline robot models: the shared menagerie folder when present (mujoco-menagerie downloads
# the models on an online machine when MENAGERIE_ROOT is unset).
SHARED ?= $(abspath ../shared)
ifneq ($(wildcard $(SHARED)/menagerie),)
export MENAGERIE_ROOT ?= $(SHARED)/menagerie
endif
export LLA_SHARED_ROOT ?= $(SHARED)
export MUJOCO_GL ?= egl

.PHONY: setup run test lint clean help

help:
	@echo "make run    - set up .venv and run every stage (dvc repro) on the default data"
	@echo "make test   - set up .venv and run every test"
	@echo "make lint   - ruff check"

$(VENV)/.installed: pyproject.toml requirements.lock
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# CPU torch from local disk first, so nothing resolves a CUDA build.
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -c requirements.lock -e ".[dev]"
	touch $@

setup: $(VENV)/.installed

run: setup
	dvc repro
	@echo "done: see reports/ and data/ (dvc repro again is a no-op)"

test: setup
	$(PY) -m pytest -q -p no:cacheprovider

lint: setup
	$(VENV)/bin/ruff check lla_tasks tests flows

clean:
	rm -rf data models reports/*.json
