# Set-up and entry points. `make demo` and `make test` create the virtual environment on first
# use: the CPU build of torch first (pinned, so that pip does not pull a CUDA build), then this
# package with its development extras and the learners' extra (torch, already satisfied by the
# pin). The Drake core alone needs neither: pip install -e .
VENV ?= .venv
PYTHON := $(VENV)/bin/python
STAMP := $(VENV)/.installed
TORCH_CPU_PIN ?= torch==2.13.0

.PHONY: demo test lint bench clean-venv

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PYTHON) -m pip install --quiet --disable-pip-version-check "$(TORCH_CPU_PIN)"
	$(PYTHON) -m pip install --quiet --disable-pip-version-check -e ".[dev,learning]"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/drake-grasp demo --out demo_output

test: $(STAMP)
	$(PYTHON) -m ruff check .
	$(PYTHON) -m pytest -n 2 --durations=15

lint: $(STAMP)
	$(PYTHON) -m ruff check .
	$(PYTHON) -m ruff format --check .

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(PYTHON) $$b || exit 1; done

clean-venv:
	rm -rf $(VENV)
