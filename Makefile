# entrain: make setup, make test, then entrain run SCENE (see README.md)
SHELL := /bin/bash
VENV  := .venv
ENTRAIN := $(VENV)/bin/entrain
SCENE ?= fixed-sphere-re20
OUT   ?= runs/$(SCENE)
NP    ?= 1

.PHONY: setup test test-cpp test-python case run demo benchmarks clean help

help:
	@echo "make setup                 install Debian packages, OpenFOAM headers, build the IBM library, create .venv"
	@echo "make test                  C++ unit tests + Python unit, integration and system tests"
	@echo "make case SCENE=.. OUT=..  write the OpenFOAM case of a scene (runs nothing)"
	@echo "make run SCENE=.. [NP=N]   run a scene (output in runs/SCENE)"
	@echo "make demo                  a short fixed-sphere run, drag beside the reference"
	@echo "make benchmarks            validation benchmarks (long; writes benchmarks/results/)"
	@echo "make clean                 remove build/, runs/ and caches (keeps .venv)"

setup:
	@bash scripts/setup.sh

test: test-cpp test-python

test-cpp:
	@$(MAKE) -s -C openfoam_case/src/entrainIBM/tests run BIN=$(CURDIR)/build/bin DATA=$(CURDIR)/tests/data/wire

test-python:
	@$(VENV)/bin/pytest -q

case:
	$(ENTRAIN) case $(SCENE) --out $(OUT)

run:
	$(ENTRAIN) run $(SCENE) --out $(OUT) --np $(NP)

demo:
	$(ENTRAIN) run fixed-sphere-re20 --out runs/demo --overwrite \
	    --set mesh.cells_per_diameter=8 --set run.end_time=0.6

benchmarks:
	$(VENV)/bin/python benchmarks/drag_convergence.py
	$(VENV)/bin/python benchmarks/tencate_settling.py
	$(VENV)/bin/python benchmarks/accuracy.py
	$(VENV)/bin/python benchmarks/solver_settings.py
	$(VENV)/bin/python benchmarks/speed.py

clean:
	rm -rf build runs .pytest_cache
	find . -name __pycache__ -prune -exec rm -rf {} +
