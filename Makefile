# Two commands do all the set-up on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test lint bench soak clean venv bytecode

venv: $(STAMP)

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "flock-mav needs Python >= 3.11, found " + sys.version)'
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

# Every agent and simulator is its own process: cached bytecode spares each one compiling the
# 1.8 MB generated dialect (PYTHONDONTWRITEBYTECODE, if set, stops Python from caching it itself).
bytecode: $(STAMP)
	@$(BIN)/python -m compileall -q flock_mav sim_vehicle

demo: bytecode
	$(BIN)/flock-mav demo

lint: $(STAMP)
	$(BIN)/ruff check .

test: bytecode lint
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup

# Every benchmark but the hour-long soak (`make soak`); benchmarks/_*.py are their shared helpers.
bench: bytecode
	@for b in benchmarks/[!_]*.py; do [ $$b = benchmarks/soak.py ] && continue; echo "== $$b"; $(BIN)/python $$b || exit 1; done

soak: bytecode
	$(BIN)/python benchmarks/soak.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache
