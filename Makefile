# The two commands a user needs (README): `make reproduce` and `make test`.
# Both build .venv on first use from requirements.lock: the exact versions the suite passed
# with (docs/environment.md says how it is refreshed). pyproject.toml keeps the ranges a
# `pip install biobalance` accepts; `make test-latest` and `make test-lowest` test both ends.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
LOCK   := requirements.lock
EXTRAS := all,docs,test
# uv resolves the lock and the range-end environments and installs them; it lives in a
# virtual environment of its own, pinned here so that a resolution is repeatable.
UV_VERSION := 0.13.15
TOOLS  := .tools
UV     := $(TOOLS)/bin/uv
export UV_PYTHON_DOWNLOADS := never
# A plain `make` builds .venv (README): without this the first rule, $(UV), would be the goal.
.DEFAULT_GOAL := install

.PHONY: install test check lint reproduce bench mutate docs lock test-latest test-lowest clean

$(UV):
	test -x $(TOOLS)/bin/python || $(PYTHON) -m venv $(TOOLS)
	$(TOOLS)/bin/python -m pip install --quiet uv==$(UV_VERSION)

# The locked set exactly (uv pip sync removes what the lock does not list), then the package
# itself, editable, with no dependency of its own resolution. Compiled to bytecode at install,
# as pip does and uv does not by default: where PYTHONDONTWRITEBYTECODE is set (container
# images often set it) every process would otherwise compile scipy, cma, matplotlib, ... from
# source again, about half the CPU time of a short CLI command, and the suite runs ~200.
$(STAMP): pyproject.toml $(LOCK) | $(UV)
	$(UV) venv --quiet --allow-existing --python $(PYTHON) $(VENV)
	$(UV) pip sync --quiet --compile-bytecode --python $(BIN)/python $(LOCK)
	$(UV) pip install --quiet --python $(BIN)/python --no-deps -e .
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(MAKE) --no-print-directory check BIN=$(BIN)

# The suite on the environment in $(BIN) (make test, test-latest, test-lowest): on two
# processes, each test file on one of them; then the realtime tests (a runner and an emulator
# keeping wall-clock deadlines over a pseudo-terminal) alone, with the cores to themselves.
check:
	$(BIN)/ruff check src tests benchmarks studies
	$(BIN)/lint-imports
	$(BIN)/python -m compileall -q -j 0 src  # the package's own bytecode, for the same reason
	$(BIN)/python -m pytest -q -n 2 --dist loadfile -m "not realtime"
	$(BIN)/python -m pytest -q -m realtime

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks studies
	$(BIN)/ruff format --check src tests benchmarks studies

reproduce: $(STAMP)
	$(BIN)/biobalance reproduce --out results/paper

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_trial.py

# Mutation testing (mutmut; what it mutates and with which tests: setup.cfg): small bugs put
# into the safety, control and verdict code one at a time, each run against the tests that call
# it; then the kill rate per module, the run's wall time and the survivors not listed as
# equivalent (tests/mutation/equivalent.toml, docs/testing.md); nonzero exit when the score is
# below 95 %, a survivor is not listed or a mutant was not run. About half an hour on a 2-core
# machine (docs/testing.md); niced, as it keeps both cores busy.
mutate: $(STAMP)
	rm -rf mutants && mkdir mutants && date +%s > mutants/started
	nice -n 15 $(BIN)/mutmut run --max-children 2 > mutants/run.log 2>&1 || { tail -40 mutants/run.log; exit 1; }
	date +%s > mutants/finished
	$(BIN)/python tests/mutation/kill_rate.py

# The docs site (Sphinx, docs/conf.py) into site/html/, from a fresh read of every page (-E):
# every warning is an error (-W), all of them reported in one run (--keep-going); the tutorial
# notebook is executed (docs/docs-build.md). The build's own files stay in site/ too: its
# doctrees, and the notebook's outputs, which myst-nb keeps beside the output folder. On all
# cores (-j auto): the other pages are read while the notebook's kernel runs.
docs: $(STAMP)
	$(BIN)/sphinx-build -E -W --keep-going -q -j auto -b html -d site/doctrees docs site/html

# Resolve the newest versions the ranges allow today, for every platform and Python the
# package supports, into the lock (then run `make test` before committing it). --upgrade:
# without it uv keeps every version the lock already pins, and the lock never moves.
lock: | $(UV)
	$(UV) pip compile --quiet --upgrade --universal --all-extras --python-version 3.11 \
		--custom-compile-command "make lock" pyproject.toml -o $(LOCK)

# The suite on the newest versions the ranges allow (not the lock), in a fresh environment.
test-latest: | $(UV)
	rm -rf .venv-latest
	$(UV) venv --quiet --python $(PYTHON) .venv-latest
	$(UV) pip install --quiet --compile-bytecode --python .venv-latest/bin/python --upgrade -e '.[$(EXTRAS)]'
	$(MAKE) --no-print-directory check BIN=.venv-latest/bin

# The suite on the lowest versions the ranges allow for the direct dependencies.
test-lowest: | $(UV)
	rm -rf .venv-lowest
	$(UV) venv --quiet --python $(PYTHON) .venv-lowest
	$(UV) pip compile --quiet --resolution lowest-direct --all-extras \
		--python .venv-lowest/bin/python pyproject.toml -o .venv-lowest/requirements.txt
	$(UV) pip sync --quiet --compile-bytecode --python .venv-lowest/bin/python .venv-lowest/requirements.txt
	$(UV) pip install --quiet --python .venv-lowest/bin/python --no-deps -e .
	$(MAKE) --no-print-directory check BIN=.venv-lowest/bin

clean:
	rm -rf $(VENV) .venv-latest .venv-lowest $(TOOLS) results build site mutants src/*.egg-info
