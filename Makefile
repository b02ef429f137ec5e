# ftedge: FocusTrack from PyTorch checkpoint to edge graphs.
#   make            set up, then run the whole pipeline on built-in defaults
#   make test       set up, then run every test
# See README.md for the variables (PRESET, CKPT, OUT, ...).

SHELL := /bin/bash
.DEFAULT_GOAL := all

VENV    := .venv
PY      := $(VENV)/bin/python

# Export inputs. PRESET is read from CKPT when not given; with neither, the default compact
# model (untrained) is exported. OUT defaults to artifacts/<preset>.
PRESET ?=
CKPT   ?=
OUT    ?=
EXPORT_ARGS ?=
MODEL_DIR = $(or $(OUT),$(if $(PRESET),artifacts/$(PRESET)))

.PHONY: all setup export verify bench test clean

all: export

setup:
	@scripts/setup.sh

export: setup
	$(PY) -m ftedge.export $(if $(PRESET),--preset $(PRESET)) $(if $(CKPT),--ckpt $(CKPT)) $(if $(OUT),--out $(OUT)) $(EXPORT_ARGS)

verify: setup
	$(PY) -m ftedge.verify $(MODEL_DIR)

bench: setup
	$(PY) benchmarks/bench_export.py $(BENCH_ARGS)

test: setup
	$(PY) -m pytest -q $(PYTEST_ARGS)

clean:
	rm -rf artifacts results .pytest_cache
