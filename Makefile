# The two commands a new user needs (see README):
#   make quickstart   set up (if needed), then export -> lerobot-train dcrl -> lerobot-eval (smoke scale)
#   make test         set up (if needed), lint, and run the test suite
VENV ?= .venv
BIN := $(VENV)/bin
export HF_HUB_OFFLINE := 1

.PHONY: setup quickstart test lint format benchmark

setup:
	bash scripts/setup.sh

quickstart: setup
	bash scripts/quickstart.sh

lint: setup
	$(BIN)/ruff format --check .
	$(BIN)/ruff check .

test: lint
	$(BIN)/pytest -q

format: setup
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

benchmark: setup
	$(BIN)/python benchmarks/export_speed.py
	$(BIN)/python benchmarks/axial_attention.py
	$(BIN)/python benchmarks/select_action_latency.py
	$(BIN)/python benchmarks/bc_throughput.py
	$(BIN)/python benchmarks/maze_speed.py
	$(BIN)/python benchmarks/rl_throughput.py
