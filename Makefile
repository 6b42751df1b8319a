# The README's two commands: `make run` and `make test`. Both bootstrap what they need.
VENV ?= .venv
PY := $(VENV)/bin/python
export MUJOCO_GL ?= egl

.PHONY: run test test-fast test-stress lint bootstrap bench clean

bootstrap:
	@bash scripts/bootstrap.sh

run: bootstrap
	$(VENV)/bin/rswa train --config default

# Two pytest-xdist workers, a test file each at a time (its module-scoped runs stay in one worker):
# the process tests wait on discovery and start-up about half the time, and the second fills it.
XDIST := -n 2 --dist loadfile

test: bootstrap lint
	$(PY) -m pytest tests $(XDIST)

lint: bootstrap
	$(VENV)/bin/ruff check src tests

# The edit loop: what runs in this process in seconds (no DDS, no child processes, no long training).
test-fast: bootstrap lint
	$(PY) -m pytest tests -m "not process and not slow"

# The tests that start processes, as make test runs them, beside a busy loop on every core: a loaded
# machine, where races show.
test-stress: bootstrap lint
	$(PY) -m pytest tests -m process --cpu-hog $(XDIST)

bench: bootstrap
	$(VENV)/bin/rswa bench learner --json

clean:
	rm -rf build ros2_ws/build ros2_ws/install ros2_ws/log
