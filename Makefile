# task-compiler: make compile (default task, no external data) | make test | make bench
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-$(shell cksum pyproject.toml | cut -d' ' -f1)
TASK   ?= crackerbox-lift
ROBOT  ?=
ARGS   ?=

.PHONY: setup compile compile-embedded test bench clean

setup: $(STAMP)

# idempotent: reinstalls only when pyproject.toml changes
$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	@rm -f $(VENV)/.installed-*
	@touch $(STAMP)

compile: setup
	$(BIN)/task-compiler compile $(TASK) $(if $(ROBOT),--robot $(ROBOT)) $(ARGS)

compile-embedded: setup
	@for f in raw_data/tasks/*.toml; do $(BIN)/task-compiler compile $$f || exit 1; done

test: setup
	$(BIN)/python -m pytest -q

bench: setup
	$(BIN)/python bench/bench_cache.py
	$(BIN)/python bench/bench_mass.py

clean:
	find compiled_tasks -mindepth 1 -maxdepth 1 ! -name README.md -exec rm -rf {} +
	rm -rf .pytest_cache build dist *.egg-info
	find task_compiler tests bench tools -name __pycache__ -exec rm -rf {} +
