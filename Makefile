# mppi-accel: every target bootstraps its own virtual environment (.venv) from pyproject.toml.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
PYTEST_ARGS ?=

.PHONY: test demo verilog synth bench soak sweep iverilog clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet -e .
	touch $@

# Icarus Verilog comes from Debian's package; installed here when missing and we are root (with
# ccache, optional, which lets Verilator builds share the C++ they have in common).
iverilog:
	@command -v iverilog >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing Icarus Verilog (Debian package iverilog) and ccache"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq iverilog ccache; \
	  else \
	    echo "Icarus Verilog (iverilog) is missing: install it with 'sudo apt-get install iverilog'" >&2; exit 1; \
	  fi; }

## test: the whole bit-exact suite, on Verilator and Icarus
test: $(STAMP) iverilog
	$(BIN)/python -m pytest -n 2 --dist loadgroup $(PYTEST_ARGS) tests

## demo: the main job: MPPI flies the obstacle scenario with its rollouts on the Verilator-simulated RTL
demo: $(STAMP) iverilog
	$(BIN)/mppi-accel run obstacle --engine verilator --out build/demo

# Array shape for make verilog / make synth (defaults: one pipeline over the paper's horizon of 25).
PIPELINES    ?= 1
HORIZON      ?= 25
STAGE_SIZE   ?= 1
MAX_ROLLOUTS ?= 256
SHAPE := --pipelines $(PIPELINES) --horizon $(HORIZON) --stage-size $(STAGE_SIZE) --max-rollouts $(MAX_ROLLOUTS)

## verilog: write the RTL into build/verilog/ and lint it with verilator --lint-only -Wall
verilog: $(STAMP)
	$(BIN)/mppi-accel verilog --out build/verilog $(SHAPE) --lint

## synth: Yosys estimates for the shape above, the per-core table, the Table I comparison and sweep
synth: $(STAMP)
	$(BIN)/mppi-accel synth $(SHAPE)
	$(BIN)/mppi-accel synth-cores
	$(BIN)/python bench/synth_table.py

## bench: array throughput for the paper's Table I shapes (cycles, build time, simulation speed)
bench: $(STAMP)
	$(BIN)/python bench/array_bench.py

## soak: >= 10 million random pairs per float op on Verilator (not part of make test)
soak: $(STAMP)
	$(BIN)/python bench/soak_fp.py

## sweep: the Monte-Carlo campaign (docs/figures/sweep.sh; SEEDS=20 VSEEDS=3 WORKERS=1 by default, resumable)
sweep: $(STAMP) iverilog
	BIN=$(BIN) sh docs/figures/sweep.sh

clean:
	rm -rf build
