# The two commands a newcomer needs: `make run` and `make test`.
PYTHON ?= $(shell command -v python3.11 2>/dev/null || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
export ERRAND_DATABASE_URL ?= sqlite+aiosqlite:///var/errand.db

# What `make test` runs: everything but the long simulations and the PostgreSQL pass,
# which .ci/run runs separately (the PostgreSQL pass needs TEST_POSTGRES_URL).
TEST_MARKERS ?= not slow and not postgres

.PHONY: run test test-postgres test-slow lint format bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

# Reinstall only when the project's metadata changes, so re-runs are fast.
$(VENV)/.run-installed: pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q -e .
	@touch $@

$(VENV)/.dev-installed: pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q -e '.[dev]'
	@touch $@ $(VENV)/.run-installed

run: $(VENV)/.run-installed
	$(BIN)/alembic upgrade head
	$(BIN)/errand serve

# The browser tests run in a pytest process of their own: Playwright's synchronous API
# keeps an event loop running in the main thread, which the asyncio tests cannot share.
test: $(VENV)/.dev-installed
	@scripts/ensure-chromium.sh
	$(BIN)/pytest -m "($(TEST_MARKERS)) and not browser"
	$(BIN)/pytest -m "($(TEST_MARKERS)) and browser" tests/browser

test-postgres: $(VENV)/.dev-installed
	$(BIN)/pytest -m postgres

test-slow: $(VENV)/.dev-installed
	$(BIN)/pytest -m "slow and not postgres"

lint: $(VENV)/.dev-installed
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/lint-imports

format: $(VENV)/.dev-installed
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

# One JSON document with every bench's figures on stdout (progress on stderr); quick
# arguments by default, `make bench BENCH_ARGS=--full` for the figures of the docs.
bench: $(VENV)/.dev-installed
	@scripts/ensure-chromium.sh >&2
	@$(BIN)/python bench/collect.py $(BENCH_ARGS)

clean:
	rm -rf $(VENV) var .pytest_cache .mypy_cache .ruff_cache
