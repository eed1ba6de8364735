# Two commands set up everything on a fresh clone: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DEMO_OUT ?= demo_out

.PHONY: demo test test-all install clean bench bench-compare

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test,cluster]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/jturbo info
	$(VENV)/bin/jturbo plot --out $(DEMO_OUT)/gt35v_map.png --force
	@echo "wrote $(DEMO_OUT)/gt35v_map.png"
	$(VENV)/bin/jturbo compare --out $(DEMO_OUT)/compare-$$(date +%Y%m%d-%H%M%S)

test: $(STAMP)
	$(VENV)/bin/lint-imports
	$(PY) -m pytest -n 2 --dist loadfile -q -m "not manual"

test-all: $(STAMP)
	$(PY) -m pytest -n 2 --dist loadfile -q

bench: $(STAMP)
	$(PY) benchmarks/batch_fit.py

bench-compare: $(STAMP)
	$(PY) benchmarks/compare.py

clean:
	rm -rf $(VENV) $(DEMO_OUT) .pytest_cache

# data/ is a checksummed copy of ../shared/data (tools/sync_data.py; `--check` verifies without copying)
.PHONY: sync-data
sync-data:
	$(PYTHON) tools/sync_data.py
	$(PYTHON) tools/sync_data.py --check
