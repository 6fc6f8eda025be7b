# Two commands set up a fresh machine and do the work (see README.md):
#   make demo   - the whole CLAW pipeline on the embedded default (no downloads)
#   make test   - the test suite
# Both run .ci/bootstrap first (finds Python >= 3.12, creates .venv, installs; a no-op once done).
export MUJOCO_GL ?= egl
export HF_HUB_OFFLINE ?= 1
DEMO_ARGS ?=
# Test files run in PYTEST_WORKERS pytest-xdist processes, one file to a worker (its module fixtures
# built once); conftest gives each one OpenMP thread. 2 fits a 2-core machine; PYTEST_WORKERS=0 runs serially.
PYTEST_WORKERS ?= 2

.PHONY: setup demo test lint results bench
setup:
	@bash .ci/bootstrap

demo: setup
	.venv/bin/claw-demo $(DEMO_ARGS)

test: setup
	.venv/bin/python -m pytest -q --durations=15 -n $(PYTEST_WORKERS) --dist loadfile

# docs/results.md from the report files in docs/results/ (stdlib only; --check: exit 1 if stale).
results:
	python3 tools/results_page.py

lint: setup
	.venv/bin/ruff check .

bench: setup
	for f in bench/bench_*.py; do .venv/bin/python $$f || exit 1; done
