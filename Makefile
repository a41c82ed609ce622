# Two commands work on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
PYTEST_WORKERS ?= 2

.PHONY: venv demo test test-fast bench lint typecheck campus clean browser

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/signloc demo --out out/demo

# The NavGraphApp browser tests drive Debian's Chromium (Playwright's own browsers are never
# downloaded); on a fresh machine (root) it is installed from apt.
CHROMIUM ?= /usr/bin/chromium
browser:
	@if [ ! -x $(CHROMIUM) ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver; \
	  else \
	    echo "the browser tests need Debian's chromium: sudo apt-get install chromium chromium-driver" >&2; exit 1; \
	  fi; \
	fi

test: $(STAMP) browser
	$(PY) -m pytest -q -n $(PYTEST_WORKERS) --durations=10

# The quick loop while developing: everything but the tests marked slow (real plans, real
# photos, the browser, the service, bags, held-out runs), under a minute on 2 cores.
test-fast: $(STAMP)
	$(PY) -m pytest -q -n $(PYTEST_WORKERS) -m "not slow"

bench: $(STAMP)
	$(PY) -m benchmarks --out bench-out

lint: $(STAMP) typecheck
	$(VENV)/bin/ruff check .

# mypy over signloc and the plugins (config in pyproject [tool.mypy]); the link lets mypy see
# plugins/ under its installed name signloc_plugins.
typecheck: $(STAMP)
	@mkdir -p build/mypy && ln -sfn ../../plugins build/mypy/signloc_plugins
	$(VENV)/bin/mypy

# Rebuild the bundled campus graph from the reference pickle (reproducible conversion).
campus: $(STAMP)
	$(VENV)/bin/signloc graph convert ../shared/data/campus/NUS_navgraph.pickle signloc/data/campus.json.gz --crs EPSG:32648

clean:
	rm -rf $(VENV) out bench-out .pytest_cache .mypy_cache build/mypy
