# The README's two commands: `make fly` and `make test`. Both bootstrap first (idempotent).
SHELL := /bin/bash
RUN_DIR ?= runs/$(shell date +%Y%m%d-%H%M%S)
SCENARIO ?= config/paper_cyclic.yaml

.PHONY: bootstrap fly test bench clean

bootstrap:
	@bash scripts/bootstrap.sh

fly: bootstrap
	@.venv/bin/formation fly $(SCENARIO) --out $(RUN_DIR)

test: bootstrap
	@bash scripts/in_workspace.sh python -m pytest tests -q $(PYTEST_ARGS)

bench: bootstrap
	@bash scripts/in_workspace.sh python bench/run_all.py

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log .bootstrap-logs
