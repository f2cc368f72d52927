# Two commands do all the set-up on a fresh machine with only Python:
#   make demo   trains CT-DDPG on a small task and writes a model and a learning curve
#   make test   runs the static checks and the test suite
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test lint pytest check-wheel benchmark notebooks clean

$(STAMP): setup.cfg pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# The CPU build of torch first: the package's torch range admits it, so nothing bigger is fetched
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e ".[tests]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m sb3_ct.experiments.demo --output-dir demo_output

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy sb3_ct benchmarks

pytest: $(STAMP)
	$(BIN)/python -m pytest -n 2 --dist loadfile --durations=15 -q tests

# a fresh venv with the built wheel (not -e): the console scripts run from outside the checkout
check-wheel: $(STAMP)
	PYTHON=$(BIN)/python .ci/check_wheel

test: lint pytest check-wheel

benchmark: $(STAMP)
	$(BIN)/python benchmarks/throughput.py

notebooks: $(STAMP)
	$(BIN)/python benchmarks/execute_notebooks.py

clean:
	rm -rf $(VENV) demo_output .pytest_cache .mypy_cache .ruff_cache
