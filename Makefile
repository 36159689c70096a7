# `make demo`: set up .venv and run the default sweep (table + heatmap under reports/sweeps/quick).
# `make test`: set up .venv and run the test suite.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test report bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[test,bench]"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/jaxquad sweep sweeps/quick.toml --force

test: $(STAMP)
	$(PY) -m pytest

report: $(STAMP)
	$(VENV)/bin/jaxquad report paper

bench: $(STAMP)
	$(PY) benchmarks/throughput.py

clean:
	rm -rf $(VENV)
