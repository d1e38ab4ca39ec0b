# One-command setup: every target creates/updates .venv (Python 3.11) first; idempotent.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.stamp-install

.PHONY: all venv test lint demo bench report report-pool report-outcomes colcon clean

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

# docs/report/ (Table I, Fig. 4-6, claims) from the committed sweep tables in docs/sweep_fast, the fast recipe's
# sweep (scripts/sweep.sh); Fig. 5-6 re-run its chosen models, found by sha256 among the bundled files and the export
report: $(STAMP)
	$(BIN)/python -m l2b_nav report --paper docs/sweep_fast --out docs/report

# docs/report_pool/: the same from the pooled recipe's sweep (docs/results.md section P)
report-pool: $(STAMP)
	$(BIN)/python -m l2b_nav report --paper docs/sweep_pool --out docs/report_pool

# docs/report_outcomes/: the same from the sweep of the bundled recipe since docs/results.md section Y
# (scripts/sweep_outcomes.sh: beep_outcomes and compliance_prior 0.5, L2B-SARL only)
report-outcomes: $(STAMP)
	$(BIN)/python -m l2b_nav report --paper docs/sweep_outcomes --out docs/report_outcomes

colcon: $(STAMP)
	. $(BIN)/activate && colcon build --base-paths . --build-base build --install-base install

clean:
	rm -rf build install log .pytest_cache
