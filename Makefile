# The commands a new user needs (see README):
#   make quickstart   set up (if needed), then few-shot imitation with a committed checkpoint (minutes: README)
#   make pipeline     set up (if needed), then export -> lerobot-train dcrl -> lerobot-dcrl-rl -> lerobot-eval (smoke scale)
#   make test         set up (if needed), lint, and run the fast tests (no command-line tool started; the quick loop)
#   make test-all     set up (if needed), lint, and run every test (the slow end-to-end ones too; CI runs this)
#   make test-lerobot-0.6   the second supported LeRobot (0.6.1): its own cached venv, the fast tests and the
#                     end-to-end lerobot-train -> lerobot-eval and lerobot-dcrl-rl smoke tests (CI runs it too)
VENV ?= .venv
BIN := $(VENV)/bin
export HF_HUB_OFFLINE := 1

.PHONY: setup quickstart pipeline test test-all test-lerobot-0.6 lint format benchmark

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

# LeRobot 0.6.1 beside the default stack (0.7.1): a second venv under constraints-lerobot-0.6.txt, reused while
# the pins are unchanged
VENV06 := .venv-lerobot-0.6
SMOKE06 := tests/test_cli_end_to_end.py::test_lerobot_train_then_lerobot_eval \
	tests/test_rl.py::test_rl_from_a_lerobot_train_checkpoint_to_lerobot_eval \
	tests/test_rl.py::test_tracking_logs_every_update_at_its_frame_count_and_a_resume_continues_the_run
test-lerobot-0.6:
	VENV=$(VENV06) CONSTRAINTS=constraints-lerobot-0.6.txt bash scripts/setup.sh
	$(VENV06)/bin/pytest -q -n auto --dist loadgroup -m "not slow" --durations=5
	$(VENV06)/bin/pytest -q -n auto $(SMOKE06)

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
