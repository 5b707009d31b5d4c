# treesway: two commands to remember
#   make demo   set up, then render the paper tree swaying in a fresh breeze (Beaufort 5) to out/treesway.mp4
#   make test   set up, then run lint, type checks and the whole test suite
#   make docs   set up, then build the documentation site (guides and API reference) into site/
# Everything lives in .venv in the repo root; system libraries are checked by scripts/setup-system.sh.

PYTHON ?= python3
# test processes side by side (pytest-xdist; each test file stays in one of them); 0: all in one process
TEST_WORKERS ?= 2
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.treesway-installed

.PHONY: demo test docs setup system lint typecheck pytest bench clean

demo: setup
	$(BIN)/treesway render --wind fresh-breeze -o out/treesway.mp4

test: setup lint typecheck pytest

setup: system $(STAMP)

system:
	@bash scripts/setup-system.sh

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	@if [ -f tools/package.json ] && command -v npm >/dev/null 2>&1; then \
		npm ci --prefix tools --silent --no-audit --no-fund || echo "note: could not install the glTF validator (npm); its test will be skipped"; \
	fi
	@touch $(STAMP)

lint: setup
	$(BIN)/ruff check src tests benchmarks

typecheck: setup
	$(BIN)/mypy

pytest: setup
	$(BIN)/pytest -n $(TEST_WORKERS) --dist loadfile

docs: setup
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site

bench: setup
	$(BIN)/python benchmarks/bench_core.py

clean:
	rm -rf $(VENV) out site .pytest_cache .mypy_cache .ruff_cache
