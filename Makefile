# The commands a new user needs (see README):
#   make quickstart   set up (if needed), then few-shot imitation with a committed checkpoint (~5 min)
#   make pipeline     set up (if needed), then export -> lerobot-train dcrl -> lerobot-dcrl-rl -> lerobot-eval (smoke scale)
#   make test         set up (if needed), lint, and run the fast tests (no process started; the quick loop)
#   make test-all     set up (if needed), lint, and run every test (the slow end-to-end ones too; CI runs this)
VENV ?= .venv
BIN := $(VENV)/bin
export HF_HUB_OFFLINE := 1

.PHONY: setup quickstart pipeline test test-all lint format benchmark

setup:
	bash scripts/setup.sh

quickstart: setup
	bash scripts/quickstart.sh

pipeline: setup
	bash scripts/pipeline.sh

lint: setup
	$(BIN)/ruff format --check .
	$(BIN)/ruff check .

# -n auto: one pytest worker per core (pytest-xdist); --dist loadgroup keeps the tests sharing the smoke
# experiments' fixture on one worker (@pytest.mark.xdist_group("experiments"))
test: lint
	$(BIN)/pytest -q -n auto --dist loadgroup -m "not slow" --durations=15

test-all: lint
	$(BIN)/pytest -q -n auto --dist loadgroup --durations=15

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
	$(BIN)/python benchmarks/eval_batch.py
