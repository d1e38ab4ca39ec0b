# One-command setup: every target creates/updates .venv (Python 3.11) first; idempotent.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.stamp-install

.PHONY: all venv test lint demo bench report colcon clean

all: test

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

# torch is installed first and pinned, so nothing later pulls a CUDA build.
$(STAMP): $(BIN)/python requirements.txt setup.py
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -r requirements.txt
	$(BIN)/pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

venv: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check l2b_nav test

test: lint
	$(BIN)/python -m pytest -q --durations=15 test

demo: $(STAMP)
	$(BIN)/python -m l2b_nav demo

bench: $(STAMP)
	$(BIN)/python -m l2b_nav bench sim
	$(BIN)/python -m l2b_nav bench planner

# docs/report/ (Table I, Fig. 4-6, claims) of the shipped recipe: its sweep's committed tables in
# docs/sweep_outcomes (L2B-SARL, beep_outcomes and compliance_prior 0.5, 4 beta x 4 seeds) and, for the SARL
# column, the bundled SARL model's test table docs/eval/sarl.json; Fig. 5-6 re-run the bundled models, found
# by the sha256 their tables name
report: $(STAMP)
	$(BIN)/python -m l2b_nav report --paper docs/sweep_outcomes docs/eval/sarl.json --out docs/report

colcon: $(STAMP)
	. $(BIN)/activate && colcon build --base-paths . --build-base build --install-base install

clean:
	rm -rf build install log .pytest_cache
