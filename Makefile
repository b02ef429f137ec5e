# ftedge: FocusTrack from PyTorch checkpoint to edge graphs.
#   make            set up, then run the whole pipeline on built-in defaults: export the
#                   default model, calibrate, quantize, track the demo sequence fp32 and int8,
#                   then the fp32 vs int8 report on a small subset (results/compare-small/)
#   make test       set up, then run every test
# See README.md for the variables (PRESET, CKPT, OUT, ...).

SHELL := /bin/bash
.DEFAULT_GOAL := all

VENV    := .venv
PY      := $(VENV)/bin/python

# Export inputs. PRESET is read from CKPT when not given; with neither, the trained default
# compact model (models/vitn_synthetic.pt) is exported. OUT defaults to artifacts/<preset>, and for
# any other CKPT to artifacts/<preset>-<checkpoint name> (ftedge.export --print-out names it), so
# exporting a fine-tuned model never replaces the default export.
PRESET ?=
CKPT   ?=
OUT    ?=
EXPORT_ARGS ?=
PRINT_OUT = $(PY) -m ftedge.export --print-out --ckpt '$(CKPT)' $(if $(PRESET),--preset $(PRESET))
CKPT_OUT := $(if $(and $(CKPT),$(if $(OUT),,yes),$(wildcard $(PY))),$(shell $(PRINT_OUT) 2>/dev/null))
MODEL_DIR = $(or $(OUT),$(CKPT_OUT),$(if $(PRESET),$(if $(CKPT),,artifacts/$(PRESET))))

# CKPT whose folder make could not name before setup (or a checkpoint the export will refuse):
# the steps ask ftedge.export when they run.
MODEL_ARG = $(if $(MODEL_DIR),--model $(MODEL_DIR),$(if $(CKPT),--model "$$($(PRINT_OUT))"))

.PHONY: all setup export verify calib quantize demo compare int8-accuracy data ablation train bench runtime test clean

# `make` ends with the fp32 vs int8 report through the C runtime on a small subset (4 test
# sequences cut to 60 frames, one per size class: tiny FM, small TC, medium SV, large OC+SV; vitb
# only if artifacts/vitb exists): results/compare-small/report.md
COMPARE_SMALL_ARGS ?= --sequences test_0000,test_0004,test_0013,test_0007 --frames 60 --vitb-frames 60 \
                      --out results/compare-small
all: demo
	$(PY) -m ftedge.compare $(MODEL_ARG) $(COMPARE_SMALL_ARGS)

# export -> calib -> quantize as files: a step runs only when its inputs (the checkpoint, the
# graphs before it, its own code) are newer than its output, so `make compare` after `make`
# goes straight to the comparison (make -B redoes everything). With CKPT but neither PRESET
# nor OUT, or with EXPORT_ARGS, CALIB_ARGS or QUANT_ARGS, every step runs each time (make
# cannot know the export folder, or the arguments change the output).
DEFAULT_CKPT := models/vitn_synthetic.pt
EXPORT_DIR   = $(or $(MODEL_DIR),$(if $(CKPT),,artifacts/vitn))
PRESET_NAME  = $(or $(PRESET),$(if $(CKPT),,vitn))
STEP_FILES   = $(if $(and $(EXPORT_DIR),$(PRESET_NAME)),$(if $(EXPORT_ARGS)$(CALIB_ARGS)$(QUANT_ARGS),,yes))
CALIB_SET    = calib/sets/$(if $(CKPT_OUT),$(notdir $(CKPT_OUT)),$(PRESET_NAME))-val
EXPORT_CMD   = $(PY) -m ftedge.export $(if $(PRESET),--preset $(PRESET)) $(if $(CKPT),--ckpt $(CKPT)) \
               $(if $(or $(OUT),$(CKPT_OUT)),--out $(or $(OUT),$(CKPT_OUT))) $(EXPORT_ARGS)
EXPORT_DEPS  = $(or $(CKPT),$(if $(filter-out vitn,$(PRESET)),,$(wildcard $(DEFAULT_CKPT)))) \
               $(wildcard export/ftedge/export/*.py export/ftedge/model/*.py export/ftedge/manifest.py \
                          export/ftedge/tracker/redetect.py export/ftedge/tracker/sra.py)  # their defaults go into the manifest
CALIB_DEPS   = $(wildcard export/ftedge/calib/*.py export/ftedge/tracker/*.py export/ftedge/synth/*.py)
QUANT_DEPS   = $(wildcard export/ftedge/quantize/*.py export/ftedge/calib/reader.py)

# One set of step rules. With STEP_FILES each step's target is its output file; without it the
# targets are phony stand-ins, so every step runs each time, as the arguments may change the output.
EXPORT_FILE  = $(if $(STEP_FILES),$(EXPORT_DIR)/sra.fp32.onnx,export-step)
CALIB_FILE   = $(if $(STEP_FILES),$(CALIB_SET)/samples.npz,calib-step)
QUANT_FILE   = $(if $(STEP_FILES),$(EXPORT_DIR)/sra.int8.onnx,quantize-step)
STEP_MODEL   = $(if $(STEP_FILES),--model $(EXPORT_DIR),$(MODEL_ARG))
STEP_CALIB   = $(if $(or $(STEP_FILES),$(CKPT_OUT)),$(CALIB_SET))
.PHONY: export-step calib-step quantize-step

export: $(EXPORT_FILE)
calib: $(CALIB_FILE)
quantize: $(QUANT_FILE)

$(EXPORT_FILE): $(if $(STEP_FILES),$(EXPORT_DEPS)) | setup
	$(EXPORT_CMD)

# Calibration crops replayed by the fp32 tracker on the synthetic val split.
$(CALIB_FILE): $(EXPORT_FILE) $(if $(STEP_FILES),$(CALIB_DEPS)) | setup
	$(PY) -m ftedge.calib.collect $(STEP_MODEL) $(if $(STEP_CALIB),--out $(STEP_CALIB)) $(CALIB_ARGS)

# int8 SRA and ATM graphs beside the fp32 ones, with quantization_report.md.
$(QUANT_FILE): $(EXPORT_FILE) $(CALIB_FILE) $(if $(STEP_FILES),$(QUANT_DEPS)) | setup
	$(PY) -m ftedge.quantize $(STEP_MODEL) $(if $(STEP_CALIB),--calib $(STEP_CALIB)) $(QUANT_ARGS)

# Track the synthetic demo sequence with the fp32 and the int8 graphs and score both: with the
# Python reference tracker, then with the C runtime fed through the simulated camera.
demo: quantize runtime
	$(PY) -m ftedge.eval.track --split demo $(MODEL_ARG) --out results/demo/fp32
	$(PY) -m ftedge.eval.track --split demo $(MODEL_ARG) --precision int8 --out results/demo/int8
	$(PY) -m ftedge.run_runtime --split demo $(MODEL_ARG) --camera --out results/demo/runtime-fp32
	$(PY) -m ftedge.run_runtime --split demo $(MODEL_ARG) --camera --precision int8 --out results/demo/runtime-int8
	$(PY) -m ftedge.eval.evaluate --split demo results/demo/fp32 results/demo/int8 results/demo/runtime-fp32 \
	    results/demo/runtime-int8 --baseline fp32 --out results/demo
	$(PY) -m ftedge.eval.render results/demo/fp32 --split demo $(or $(MODEL_ARG),--model artifacts/vitn) \
	    --out results/demo/render

# fp32 vs int8 through the C runtime, one run on this machine: accuracy (camera mode) and latency
# (camera and file mode) on the 24 test sequences for SRA only, SRA+ATM and ATM auto at three
# measured budgets, vitb latency if artifacts/vitb exists (VITB=1 makes it first):
# results/compare/report.md. COMPARE_ARGS: e.g. "--limit 4 --frames 60", "--configs 'fp32-*'",
# "--data DIR", "--no-vitb" (see python -m ftedge.compare --help).
compare: quantize runtime $(if $(VITB),vitb)
	$(PY) -m ftedge.compare $(MODEL_ARG) $(COMPARE_ARGS)

# The paper-size vitb with random weights and int8 graphs, for compare's latency runs only: a
# small calibration (2 val sequences, 64 samples) and 2 sensitivity trials (a few minutes).
# An official checkpoint goes through `make quantize CKPT=... PRESET=vitb` instead.
VITB_DIR   := artifacts/vitb
VITB_CALIB := calib/sets/vitb-timing
.PHONY: vitb
ifeq ($(STEP_FILES)$(EXPORT_DIR),yes$(VITB_DIR))
vitb: quantize  # PRESET=vitb: the export above is this one
else
vitb: $(VITB_DIR)/sra.int8.onnx

$(VITB_DIR)/sra.fp32.onnx: | setup
	$(PY) -m ftedge.export --preset vitb --out $(VITB_DIR) --no-reference  # timing only: 0.5 GB, not 1.4

$(VITB_CALIB)/samples.npz: $(VITB_DIR)/sra.fp32.onnx | setup
	$(PY) -m ftedge.calib.collect --model $(VITB_DIR) --split val --limit 2 --count 64 --out $(VITB_CALIB)

$(VITB_DIR)/sra.int8.onnx: $(VITB_DIR)/sra.fp32.onnx $(VITB_CALIB)/samples.npz | setup
	$(PY) -m ftedge.quantize --model $(VITB_DIR) --calib $(VITB_CALIB) --trials 2
endif

# The issue-4 accuracy check: the test split tracked with fp32 and int8 in paired replicas (the
# split as it is, then with seeded sensor noise), mean differences with 95 % intervals:
# results/int8_accuracy/report.md (10 replicas: about 33 minutes here). INT8_ACCURACY_ARGS: e.g.
# "--replicas 5", "--atm off", "--data DIR" (see python -m ftedge.studies.int8_accuracy --help).
int8-accuracy: quantize
	$(PY) -m ftedge.studies.int8_accuracy $(MODEL_ARG) $(INT8_ACCURACY_ARGS)

# The fixed synthetic test split on disk (AntiUAV410 layout), for other tools and the runtime.
data: setup
	$(PY) -m ftedge.synth --split test --out data/synthetic $(SYNTH_ARGS)

# The paper's ablation on the test split (a few minutes): results/ablation/report.md. With
# ABLATION_ARGS="--configs fixed_factor_6 sra_atm sra_atm_off --replicas 5 --fps-sequences 0" it adds
# SRA + ATM minus each configuration over paired noisy replicas, with 95 % intervals (~30 min here).
ablation: setup
	$(PY) -m ftedge.studies.ablation $(MODEL_ARG) $(ABLATION_ARGS)

# Train the compact default model on the CPU (about an hour): models/vitn_synthetic.pt, which
# the repository ships: it is replaced only with TRAIN_ARGS="... --force" (or pass "--final PATH").
# With --data the result is named after it: models/<preset>_<data>.pt (docs/training.md).
# TRAIN_ARGS: e.g. "--phase 2 --init CKPT", "--data /data/AntiUAV410/train",
# "--teacher CKPT". NPROC=N: N processes through torchrun (one per GPU; gloo ranks on a CPU).
train: setup
	$(if $(NPROC),$(PY) -m torch.distributed.run --standalone --nproc_per_node $(NPROC),$(PY)) -m ftedge.train $(TRAIN_ARGS)

setup:
	@scripts/setup.sh

# The C runtime: build/runtime/ftedge-runtime (SANITIZE=1: build/runtime-asan/, ASan + UBSan).
# ORT_ROOT=/path/to/onnxruntime (include/ + lib/) picks another ONNX Runtime.
# ARCH=aarch64: cross-built for the 64-bit Arm boards into build/runtime-aarch64/ (the cross
# set-up, scripts/setup_cross.sh, runs first); unset: this machine's architecture.
CROSS_ARCH = $(filter-out $(shell uname -m),$(filter aarch64 arm64,$(ARCH)))

runtime: setup $(if $(CROSS_ARCH),setup-cross)
	$(MAKE) -C runtime tests $(if $(SANITIZE),SANITIZE=$(SANITIZE)) $(if $(ORT_ROOT),ORT_ROOT=$(ORT_ROOT)) \
	    $(if $(ARCH),ARCH=$(ARCH))

.PHONY: runtime-aarch64 setup-cross bundle deploy

runtime-aarch64:
	$(MAKE) runtime ARCH=aarch64

# Cross toolchain, qemu-user, the aarch64 ONNX Runtime and the arm64 json-c/inih (idempotent).
setup-cross: setup
	@scripts/setup_cross.sh

# Board bundle: build/bundle/ftedge-<BOARD>_<version>_<debarch>.deb and .tar.gz (see
# README, "Run on a board"). BOARD: firmware_cfg/boards/<BOARD>.ini; CAMERA: a
# firmware_cfg/cameras/ profile (default: the board's); MODEL_DIR: the export (default
# artifacts/vitn); PRECISION: fp32 | int8 | auto (default: the board profile's [model] precision).
BUNDLE_ARGS = --board $(BOARD) $(if $(CAMERA),--camera $(CAMERA)) $(if $(MODEL_DIR),--model $(MODEL_DIR)) \
              $(if $(PRECISION),--precision $(PRECISION)) $(if $(BUNDLE_VERSION),--version $(BUNDLE_VERSION)) \
              $(if $(BUNDLE_DIR),--out $(BUNDLE_DIR))

bundle: setup
	@test -n "$(BOARD)" || { echo "make bundle: set BOARD= (one of: $(basename $(notdir $(wildcard firmware_cfg/boards/*.board))))" >&2; exit 2; }
	$(PY) scripts/bundle.py $(BUNDLE_ARGS)

# Install the bundle: DESTDIR=/some/dir make deploy BOARD=... (unpack + install.sh into the
# folder), or make deploy BOARD=... HOST=user@board (scp the .deb, sudo apt install it there;
# DRY_RUN=1 prints the commands only).
deploy: bundle
	$(if $(BUNDLE_DIR),BUNDLE_DIR=$(BUNDLE_DIR)) scripts/deploy.sh $(BOARD) $(HOST)

verify: setup
	$(PY) -m ftedge.export.verify $(or $(MODEL_DIR),$(if $(CKPT),"$$($(PRINT_OUT))"))

bench: setup
	$(PY) benchmarks/bench_export.py $(BENCH_ARGS)

# -rsx: every skip and expected failure is listed with its reason at the end of the run; a skip
# whose reason is not in tests/allowed_skips.txt fails the run (docs/setup.md, "Skipped tests").
test: setup
	$(PY) -m pytest -q -rsx $(PYTEST_ARGS)

# The live view's picture in docs/live-view.md: the browser test's checked screenshot, written
# to docs/images/live-view.png only here (make test keeps it in a temporary folder).
.PHONY: live-view-picture
live-view-picture: setup
	FTEDGE_LIVE_VIEW_PICTURE=$(CURDIR)/docs/images/live-view.png $(PY) -m pytest -q \
	    tests/test_runtime_http.py -k test_browser_sees_the_view

# Reliability (issue 17, docs/reliability.md): libFuzzer harnesses for FUZZ_SECONDS each (a
# short run of them is part of `make test`), and the soak run through the simulated camera.
FUZZ_SECONDS ?= 60
SOAK_FRAMES  ?= 100000
.PHONY: fuzz soak
fuzz: setup
	$(MAKE) -C runtime fuzz FUZZ_SECONDS=$(FUZZ_SECONDS)

soak: setup
	@test -f artifacts/micro/manifest.json || $(PY) -m ftedge.export --preset micro --out artifacts/micro
	$(PY) scripts/soak.py --frames $(SOAK_FRAMES) --model artifacts/micro --out build/soak

clean:
	rm -rf artifacts results data build .pytest_cache
