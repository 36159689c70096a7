# `make demo`: set up .venv and run the default sweep (table + heatmap under demo/quick, an
# ignored folder: the committed reports/sweeps/quick stays as it is).
# `make test`: set up .venv and run the test suite.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test lint docs examples report studies bench bench-crazyflow clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[test,bench,dask,docs]"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/jaxquad sweep sweeps/quick.toml --out demo/quick --force

# two worker processes, one test file each at a time (module fixtures stay together)
test: $(STAMP)
	$(PY) -m pytest -n 2 --dist loadfile

# ruff (configured in pyproject.toml): lint and formatting check
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

# the documentation site, built into site/ (git-ignored); --strict: a broken link, a missing
# figure or an API reference that does not resolve fails the build
DOCS_STAMP := $(VENV)/.installed-docs
$(DOCS_STAMP): $(STAMP)
	$(PY) -m pip install -q -e ".[docs]"
	touch $@

docs: $(DOCS_STAMP)
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --site-dir site

# the examples under examples/ (jupytext percent-format scripts), run as scripts: small
# sizes into runs/examples (CI). The site's rendered output is the full size:
#   make examples EXAMPLES_SMALL=0 EXAMPLES_OUT=docs/examples/output
EXAMPLES := robustness_heatmap tune_and_fly gradient_check
EXAMPLES_SMALL ?= 1
EXAMPLES_OUT ?= runs/examples
examples: $(STAMP)
	mkdir -p $(EXAMPLES_OUT)
	for e in $(EXAMPLES); do \
	  JAXQUAD_EXAMPLE_SMALL=$(EXAMPLES_SMALL) JAXQUAD_EXAMPLE_OUT=$(EXAMPLES_OUT) MPLBACKEND=Agg \
	    $(PY) examples/$$e.py > $(EXAMPLES_OUT)/$$e.txt || { cat $(EXAMPLES_OUT)/$$e.txt; exit 1; }; \
	  echo "examples/$$e.py:"; cat $(EXAMPLES_OUT)/$$e.txt; \
	done

report: $(STAMP)
	$(VENV)/bin/jaxquad report paper

# every committed study under reports/, regenerated from its spec (about an hour on 2 cores);
# the tunings before the realism report, which flies reports/tuning/tune_equivalent/gains.toml
JQ := $(VENV)/bin/jaxquad
studies: $(STAMP)
	$(JQ) sweep sweeps/quick.toml --out reports/sweeps/quick --force --no-progress
	$(JQ) sweep sweeps/mass_drag_mc.toml --out reports/sweeps/mass_drag_mc --force --no-progress
	$(JQ) sweep sweeps/mass_drag_sobol.toml --out reports/sweeps/mass_drag_sobol --force --no-progress
	$(JQ) tune sweeps/tune_equivalent.toml --out reports/tuning/tune_equivalent --force
	$(JQ) tune sweeps/tune_paper.toml --out reports/tuning/tune_paper --force
	$(JQ) tune sweeps/tune_minmax.toml --out reports/tuning/tune_minmax --force
	$(JQ) tune sweeps/tune_hold_wind.toml --out reports/tuning/tune_hold_wind --force
	$(JQ) tune sweeps/tune_smc_sat.toml --out reports/tuning/tune_smc_sat --force
	$(JQ) falsify sweeps/falsify_equivalent.toml --out reports/falsify/falsify_equivalent --force
	$(JQ) falsify sweeps/falsify_paper.toml --out reports/falsify/falsify_paper --force
	$(JQ) compare sweeps/compare_controllers.toml --out reports/compare --force
	$(JQ) report realism --out reports/realism --force

bench: $(STAMP)
	$(PY) benchmarks/throughput.py

# crazyflow (MuJoCo/MJX, gymnasium) in its own venv, jax pinned to the project's version:
# the reference row of benchmarks/throughput.py --impl crazyflow
CF_VENV := .venv-crazyflow
$(CF_VENV)/.installed:
	$(PYTHON) -m venv $(CF_VENV)
	$(CF_VENV)/bin/python -m pip install -q "crazyflow==0.4.0" "jax==0.10.1" "jaxlib==0.10.1"
	touch $@

# builds the venv only; `make bench` then includes the crazyflow rows
bench-crazyflow: $(CF_VENV)/.installed

clean:
	rm -rf $(VENV) $(CF_VENV)
