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

# The browser tests (tests/test_browser_pages.py) need Chromium: installed here from the
# distribution's packages when it is missing and apt-get can run as root; otherwise (not root, no
# apt-get, no network) a note, and those tests are skipped with their reason.
test: $(STAMP)
	@command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1 || \
	  { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1 && \
	    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; } \
	    >/dev/null 2>&1; } || \
	  echo "make test: no chromium (installing it needs apt-get as root); browser tests skipped" >&2
	$(PYTHON) -m ruff check .
	$(PYTHON) -m pytest -n 2 --durations=15

lint: $(STAMP)
	$(PYTHON) -m ruff check .
	$(PYTHON) -m ruff format --check .

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(PYTHON) $$b || exit 1; done

clean-venv:
	rm -rf $(VENV)
