# Two commands set up everything on a fresh clone: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DEMO_OUT ?= demo_out

.PHONY: demo test test-all install clean bench bench-compare docs docs-build

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test,cluster,docs]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/jturbo info
	$(VENV)/bin/jturbo plot --out $(DEMO_OUT)/gt35v_map.png --force
	@echo "wrote $(DEMO_OUT)/gt35v_map.png"
	$(VENV)/bin/jturbo compare --out $(DEMO_OUT)/compare-$$(date +%Y%m%d-%H%M%S)

# pytest first: the notebook tests save the executed notebooks that the docs build shows (docs/development.md)
test: $(STAMP)
	$(VENV)/bin/lint-imports
	$(PY) -m pytest -n 2 --dist loadfile -q -m "not manual"
	$(VENV)/bin/mkdocs build --strict

# the site: executes a notebook only when build/notebooks/ has no copy of its committed version
docs: $(STAMP)
	$(VENV)/bin/mkdocs serve

docs-build: $(STAMP)
	$(VENV)/bin/mkdocs build --strict

test-all: $(STAMP)
	$(PY) -m pytest -n 2 --dist loadfile -q

bench: $(STAMP)
	$(PY) benchmarks/batch_fit.py

bench-compare: $(STAMP)
	$(PY) benchmarks/compare.py

clean:
	rm -rf $(VENV) $(DEMO_OUT) .pytest_cache build/site build/notebooks build/mkdocs-jupyter

# data/ is a checksummed copy of ../shared/data (tools/sync_data.py; `--check` verifies without copying)
.PHONY: sync-data
sync-data:
	$(PYTHON) tools/sync_data.py
	$(PYTHON) tools/sync_data.py --check
