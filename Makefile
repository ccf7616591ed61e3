# The README's two commands: `make fly` and `make test`. Both bootstrap first (idempotent).
SHELL := /bin/bash
# RUN_DIR: where `make fly` writes its run (default: a new runs/<date-time>, never an old run)
RUN_DIR ?=
SCENARIO ?= config/paper_cyclic.yaml

.PHONY: bootstrap fly lint test test-fast fuzz bench clean

bootstrap:
	@bash scripts/bootstrap.sh

fly: bootstrap
	@.venv/bin/formation fly $(SCENARIO) $(if $(RUN_DIR),--out $(RUN_DIR))

PACKAGES := formation_core formation_ros formation_log formation_tools formation_sim formation_agent formation_leader

lint: bootstrap
	@bash scripts/in_workspace.sh ruff check src tests bench scripts
	@bash scripts/in_workspace.sh mypy $(addprefix -p ,$(PACKAGES))

# every test, in three passes: the ones that start no process spread over the cores (as
# test-fast); the flights two at a time (each has its own ROS domains, run directory and
# processes, and a lockstep flight's result does not depend on the machine's load); then
# the `solo` flights one at a time (their claims depend on the wall clock's pace or on
# machine-wide state: tests/conftest.py). Tests that share a module's fixture (one flight
# or one long run for several tests) get one xdist_group from conftest, so it runs once.
# Every pass runs, and the target fails if any failed. Each flight pass lists its slowest
# tests (where the suite's wall time goes).
test: lint
	@status=0; \
	bash scripts/in_workspace.sh python -m pytest tests -q -m 'not flight' -n auto --dist loadgroup $(PYTEST_ARGS) || status=$$?; \
	bash scripts/in_workspace.sh python -m pytest tests -q -m 'flight and not solo' -n 2 --dist loadgroup --durations=15 $(PYTEST_ARGS) || status=$$?; \
	bash scripts/in_workspace.sh python -m pytest tests -q -m solo --durations=10 $(PYTEST_ARGS) || status=$$?; \
	exit $$status

# what a developer runs while editing: every test that starts no process (no `flight` mark),
# spread over the cores (they share nothing: no process, no ROS domain, no shared memory)
test-fast: lint
	@bash scripts/in_workspace.sh python -m pytest tests -q -m 'not flight' -n auto --dist loadgroup $(PYTEST_ARGS)

# the scenario fuzzer exploring new cases (make test draws the same ones every run)
fuzz: bootstrap
	@HYPOTHESIS_PROFILE=explore bash scripts/in_workspace.sh python -m pytest tests/test_scenario_fuzz.py -q $(PYTEST_ARGS)

# torch and RotorPy's batched extras for bench/bench_rotorpy.py only (make test never needs them)
bench: bootstrap
	@.venv/bin/python -m pip install --disable-pip-version-check -q -r bench/requirements-batched.txt
	@bash scripts/in_workspace.sh python bench/run_all.py

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log .bootstrap-logs
